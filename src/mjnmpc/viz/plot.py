"""The paper's figures as PNGs, from a run's ``log.npz`` (a leaf: nothing in the loop imports it).

The figures fit the scene of the run, not only the paper's:

* the 2-D views are chosen from the path's own plane (`choose_views`: a plane fitted to the
  desired path by SVD; the in-plane view, and the edge-on view that shows how far the obstacles
  stand off the plane);
* every obstacle geom of the run's plant (spheres, boxes, meshes: `obstacle_solids`, read from
  the ``plant.mjb.gz`` saved with the run) is drawn, in 3-D as a surface and in 2-D as the
  outline of its projection;
* 3-D axes have equal scale on x, y and z;
* the postures are drawn with the run's own arm (the logged capsule axes, at their radius),
  coloured by time;
* the weights plot is written only when the weights vary (a fuzzy controller), and the figures
  skipped are named with the reason (`Figures.skipped`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjnmpc.errors import ConfigError
from mjnmpc.robot.params import FUZZY_BOUNDARY as BOUNDARY  # [m] Section V
from mjnmpc.runlog.read import load_log
from mjnmpc.viz.solids import Solid, draw_solid_2d, draw_solid_3d, obstacle_solids, solid_points
from mjnmpc.viz.views import View, choose_views, path_points

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "plot_log",
    "Figures",
    "path_figure",
    "postures_figure",
    "tracking_error_figure",
    "time_series_figure",
    "weights_figure",
    "clearance_figure",
    "joint_labels",
    "weights_skip_reason",
    "BOUNDARY",
    "N_POSTURES",
    "TIME_SERIES",
]

Log = Mapping[str, np.ndarray]

JOINTS = ("turret (1)", "shoulder (2)", "elbow (3)", "wrist (4)")  # logs without joint names
N_POSTURES = 15  # postures drawn along the run
MIN_EXTENT = 0.3  # no axis spans less than this share of the largest (a flat path stays legible)
OBSTACLE_COLOUR = "C3"
# (log key, quantity, unit, file) of the per-joint time series
TIME_SERIES = (
    ("q", "joint position", "rad", "joint_positions.png"),
    ("qd", "joint velocity", "rad/s", "joint_velocities.png"),
    ("voltages", "motor voltage", "V", "voltages.png"),
)


class Figures(list):
    """The figures written (a list of their paths) and those skipped: ``skipped[name] = why``."""

    def __init__(self, paths: Iterable[Path] = (), skipped: Mapping[str, str] | None = None):
        super().__init__(paths)
        self.skipped: dict[str, str] = dict(skipped or {})


def joint_labels(log: Log) -> list[str]:
    """The joints' legend labels: the log's joint names without ``_joint``, numbered from 1
    (logs without names: the paper arm's joints)."""
    n = log["q"].shape[1]
    if "joint_names" in log and len(log["joint_names"]) == n:
        names = [str(s) for s in log["joint_names"].tolist()]
        return [
            f"{s.removesuffix('_joint').replace('_', ' ')} ({i + 1})" for i, s in enumerate(names)
        ]
    return list(JOINTS[:n]) + [f"joint {i + 1}" for i in range(len(JOINTS), n)]


def _postures(log) -> np.ndarray:
    """(samples, K, 2, 3) capsule axes per control sample: logged by the loop; logs written
    before robots were pluggable are the paper arm's, recomputed from q."""
    if "capsules" in log:
        return log["capsules"]
    from mjnmpc.robot.geometry import joint_points_np
    from mjnmpc.robot.params import PAPER_ARM

    pts = joint_points_np(PAPER_ARM, log["q"])
    return np.stack([pts[:, :-1], pts[:, 1:]], axis=2)


def _capsule_radii(log, k: int) -> np.ndarray:
    r = np.asarray(log.get("capsule_radii", np.zeros(0)), float).ravel()
    return r if len(r) == k else np.full(k, 0.03)


def _padded_box(points, dim: int, pad: float):
    """(centre, half sizes) of the finite ``points``' bounding box, padded by ``pad`` of its
    largest side, no side below MIN_EXTENT of the largest; None without finite points."""
    p = np.asarray(points, float).reshape(-1, dim)
    p = p[np.all(np.isfinite(p), axis=1)]
    if not len(p):
        return None
    lo, hi = p.min(0), p.max(0)
    span = max(float((hi - lo).max()), 1e-3)
    return (lo + hi) / 2, np.maximum((hi - lo) / 2 + pad * span, MIN_EXTENT / 2 * span)


def _set_equal_3d(ax, points) -> None:
    """Equal scale on the three axes: limits the data's bounding box (padded), box aspect its
    ranges (a flat path stays legible: no range below MIN_EXTENT of the largest). The ticks are
    `_tidy_3d`'s."""
    box = _padded_box(points, 3, 0.04)
    if box is None:
        return
    mid, half = box
    ax.set_xlim(mid[0] - half[0], mid[0] + half[0])
    ax.set_ylim(mid[1] - half[1], mid[1] + half[1])
    ax.set_zlim(mid[2] - half[2], mid[2] + half[2])
    ax.set_box_aspect(tuple(2 * half), zoom=0.85)  # room for the z label


def _tidy_3d(ax) -> None:
    from matplotlib.ticker import MaxNLocator

    ranges = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
    for axis, name, r in zip((ax.xaxis, ax.yaxis, ax.zaxis), "xyz", ranges / ranges.max()):
        axis.set_major_locator(MaxNLocator(max(2, round(3 * r))))  # short axes: fewer ticks
        axis.set_label_text(f"{name} [m]")
    ax.tick_params(labelsize=8)


def _pad_2d(ax, points2d) -> None:
    from matplotlib.ticker import MaxNLocator

    box = _padded_box(points2d, 2, 0.05)
    if box is None:
        return
    mid, half = box
    ax.set_xlim(mid[0] - half[0], mid[0] + half[0])
    ax.set_ylim(mid[1] - half[1], mid[1] + half[1])
    for axis, r in zip((ax.xaxis, ax.yaxis), half / half.max()):  # a narrow axis: fewer ticks
        axis.set_major_locator(MaxNLocator(max(2, round(6 * r))))


def _moving_tracks(solids, t_end: float):
    return [
        (s, np.stack([s.centre, s.centre + s.velocity * t_end]))
        for s in solids
        if np.any(s.velocity)
    ]


# -- the figures -----------------------------------------------------------------------------------


def _view_panel(
    fig: Figure,
    k: int,
    view: View,
    log: Log,
    solids: Sequence[Solid],
    pts: np.ndarray,
    *,
    lw: float,
    solids_first: bool,
) -> Axes:
    """Panel ``k + 2`` of a workspace figure: the desired and actual paths and the obstacles'
    outlines in ``view``, padded around ``pts`` (N, 3) [m], equal aspect."""
    a = fig.add_subplot(1, 3, k + 2)
    if solids_first:
        for s in solids:
            draw_solid_2d(a, s, view)
    a.plot(*view.project(log["ref_fine"]).T, "k--", lw=1, label="desired")
    a.plot(*view.project(log["ee_fine"]).T, "C0", lw=lw, label="actual")
    if not solids_first:
        for s in solids:
            draw_solid_2d(a, s, view)
    _pad_2d(a, view.project(pts))
    a.set_xlabel(view.labels[0])
    a.set_ylabel(view.labels[1])
    a.set_title(view.title, fontsize=9)
    a.set_aspect("equal")
    a.grid(alpha=0.3)
    return a


def _workspace_figure(width: float, height: float) -> Figure:
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(width, height), layout="constrained")
    engine = fig.get_layout_engine()
    if engine is not None:  # the 3-D z label lies outside its axes' box
        engine.set(wspace=0.06)  # type: ignore[call-arg]
    return fig


def path_figure(log: Log, solids: Sequence[Solid], views: Sequence[View]) -> Figure:
    """Desired vs actual tool path (Figs. 3, 8, 14): 3-D, in the path's plane, edge-on."""
    ee, ref = log["ee_fine"], log["ref_fine"]
    t_end = float(log["t_fine"][-1]) if len(log["t_fine"]) else 0.0
    tracks = _moving_tracks(solids, t_end)
    fig = _workspace_figure(13, 4.4)
    ax: Any = fig.add_subplot(1, 3, 1, projection="3d")
    ax.plot(*ref.T, "k--", lw=1, label="desired")
    ax.plot(*ee.T, "C0", lw=1.5, label="actual")
    for s in solids:
        draw_solid_3d(ax, s)
    for _, tr in tracks:
        ax.plot(*tr.T, ":", color=OBSTACLE_COLOUR, lw=1)
    pts = np.vstack([ref, ee] + [solid_points(s) for s in solids])
    _set_equal_3d(ax, pts)
    _tidy_3d(ax)
    ax.legend(loc="upper left", fontsize=8)
    for k, view in enumerate(views):
        a = _view_panel(fig, k, view, log, solids, pts, lw=1.5, solids_first=False)
        for _, tr in tracks:
            a.plot(*view.project(tr).T, ":", color=OBSTACLE_COLOUR, lw=1)
    return fig


def _link_widths(ax: Axes, radii: np.ndarray, view_span: float | None = None) -> np.ndarray:
    """Line widths [pt] that draw capsules of ``radii`` [m] at the axes' scale (2-D axes with
    equal aspect exactly; 3-D approximately, from the axes' width and the largest range)."""
    fig = ax.figure
    if view_span is None:
        ax.apply_aspect()
        (x0, _), (x1, _) = ax.transData.transform([[0.0, 0.0], [1.0, 0.0]])
        px_per_m = abs(x1 - x0)
    else:
        px_per_m = 0.8 * ax.get_window_extent().width / view_span
    return np.maximum(2 * np.asarray(radii) * px_per_m * 72.0 / fig.dpi, 0.8)


def _posture_segments(log: Log) -> tuple[np.ndarray, np.ndarray, Any, Any]:
    """The drawn postures' capsule axes (S, 2, 3) [m] and radii (S,) [m], and the colour map
    and its normalisation (by time [s])."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    caps = _postures(log)
    t = np.asarray(log["t"], float)
    idx = np.unique(np.linspace(0, len(caps) - 1, min(len(caps), N_POSTURES)).round().astype(int))
    idx = idx[idx >= 0]
    norm = Normalize(float(t[0]) if len(t) else 0.0, float(t[-1]) if len(t) > 1 else 1.0)
    radii = _capsule_radii(log, caps.shape[1] if caps.ndim == 4 else 0)
    segs = caps[idx].reshape(-1, 2, 3) if len(idx) else np.zeros((0, 2, 3))
    return segs, np.tile(radii, len(idx)), plt.get_cmap("viridis"), (norm, t[idx], caps.shape[1])


def _add_links(axes, views, segs, colours, seg_r, span: float) -> None:
    """Each link twice: its capsule (true width, faint: postures overlap) and its axis."""
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    for a, view in zip(axes, (None,) + tuple(views)):
        for width, alpha in (
            (_link_widths(a, seg_r, span if view is None else None), 0.1),
            (1.4, 0.95),
        ):
            kw = dict(colors=colours, alpha=alpha, capstyle="round", linewidths=width)
            if view is None:
                lc: Any = Line3DCollection(segs, **kw)
                a.add_collection3d(lc)
            else:
                lc = LineCollection(view.project(segs), **kw)
                a.add_collection(lc)
            lc.set_gid("postures")


def postures_figure(log: Log, solids: Sequence[Solid], views: Sequence[View]) -> Figure:
    """The arm's postures along the run (Figs. 7, 16), coloured by time, with the run's own
    capsules (their axes at their radius): 3-D and the two views."""
    from matplotlib.cm import ScalarMappable

    segs, seg_r, cmap, (norm, t_drawn, n_caps) = _posture_segments(log)
    colours = np.repeat(cmap(norm(t_drawn)), n_caps, axis=0) if len(t_drawn) else np.zeros((0, 4))
    ref, ee = log["ref_fine"], log["ee_fine"]
    fig = _workspace_figure(14, 4.6)
    ax: Any = fig.add_subplot(1, 3, 1, projection="3d")
    for s in solids:
        draw_solid_3d(ax, s)
    ax.plot(*ref.T, "k--", lw=1)
    ax.plot(*ee.T, "C0", lw=1)
    pts = np.vstack([ref, ee, segs.reshape(-1, 3)] + [solid_points(s) for s in solids])
    _set_equal_3d(ax, pts)
    _tidy_3d(ax)
    axes = [ax] + [
        _view_panel(fig, k, view, log, solids, pts, lw=1, solids_first=True)
        for k, view in enumerate(views)
    ]
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes, label="t [s]", shrink=0.8, pad=0.02)
    # the link widths need the final layout: lay out first, then add the links
    fig.draw_without_rendering()
    span = float(np.ptp(pts, axis=0).max()) if len(pts) else 1.0
    _add_links(axes, views, segs, colours, seg_r, span)
    return fig


def _shade(ax: Axes, t: np.ndarray, where: np.ndarray, colour: str, alpha: float, label: str):
    ax.fill_between(
        t,
        0,
        1,
        where=where,
        transform=ax.get_xaxis_transform(),
        color=colour,
        alpha=alpha,
        lw=0,
        step="mid",
        label=label,
    )


def tracking_error_figure(log: Log) -> Figure:
    """|tool - desired| [mm] over time; shaded where a link is within the 0.2 m boundary of an
    obstacle (and, darker, in contact)."""
    import matplotlib.pyplot as plt

    tf = np.asarray(log["t_fine"], float)
    err = np.linalg.norm(log["ee_fine"] - log["ref_fine"], axis=1) * 1e3
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(tf, err, "C0", lw=1.2, label="tracking error")
    if len(err):
        rms = float(np.sqrt(np.mean(err**2)))
        ax.axhline(rms, color="C0", ls=":", lw=1, label=f"rms {rms:.1f} mm")
    clear = np.asarray(log.get("clearance_fine", np.full(len(tf), np.inf)), float)
    if len(clear) == len(tf) and np.isfinite(clear).any():
        if (clear < BOUNDARY).any():
            within = f"a link within {BOUNDARY:g} m of an obstacle"
            _shade(ax, tf, clear < BOUNDARY, "C1", 0.2, within)
        if (clear <= 0).any():
            _shade(ax, tf, clear <= 0, "C3", 0.35, "contact")
    top = float(np.nanmax(err)) if len(err) and np.isfinite(err).any() else 1.0
    ax.set_ylim(0, 1.4 * max(top, 1e-3))  # headroom for the legend
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tracking error [mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return fig


def time_series_figure(log: Log, key: str) -> Figure:
    """One curve per joint of ``log[key]`` over the control samples' times (``key`` one of
    TIME_SERIES: ``q`` [rad], ``qd`` [rad/s], ``voltages`` [V]), the legend outside the axes on
    the right (it covers no curve)."""
    import matplotlib.pyplot as plt

    name, unit = next((n, u) for k, n, u, _ in TIME_SERIES if k == key)
    labels = joint_labels(log)
    fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
    for j, label in enumerate(labels):
        ax.plot(log["t"], log[key][:, j], label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{name} [{unit}]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return fig


def weights_skip_reason(log: Log) -> str | None:
    """Why the weights plot says nothing (None if it does): no weights logged, or constant ones
    (a fixed-weight controller)."""
    qr = {}
    for key in ("Q", "R"):
        w = np.asarray(log.get(key, np.zeros((0, 0))), float)
        qr[key] = w[np.isfinite(w)]
    if not any(len(w) for w in qr.values()):
        return "the controller logs no weights"
    varies = [
        len(w) and float(np.ptp(w)) > 1e-9 * max(1.0, float(np.abs(w).max())) for w in qr.values()
    ]
    if any(varies):
        return None
    const = ", ".join(f"{k} = {w[0]:g}" for k, w in qr.items() if len(w))
    return f"the weights are constant ({const})"


def weights_figure(log: Log) -> Figure:
    """Q and R over time (Fig. 17): the first prediction step, and the range over the horizon."""
    import matplotlib.pyplot as plt

    t = log["t"]
    fig, axs = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    for a, key in zip(axs, ("Q", "R")):
        w = log[key]
        a.plot(t, w[:, 0], label=f"{key} at j = 1")
        a.fill_between(t, np.nanmin(w, 1), np.nanmax(w, 1), alpha=0.3, label="range over horizon")
        a.set_ylabel(key)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    axs[-1].set_xlabel("t [s]")
    return fig


def clearance_figure(log: Log) -> Figure:
    """The least link-obstacle clearance [mm] (with the 0.2 m fuzzy boundary) and the solve
    time [ms] over time."""
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    if "clearance_fine" in log and np.isfinite(log["clearance_fine"]).any():
        axs[0].plot(log["t_fine"], log["clearance_fine"] * 1e3)
        axs[0].axhline(
            BOUNDARY * 1e3, color="k", ls=":", lw=1, label=f"{BOUNDARY:g} m fuzzy boundary"
        )
        axs[0].legend(fontsize=8)
    axs[0].set_ylabel("clearance [mm]")
    axs[0].grid(alpha=0.3)
    axs[1].plot(log["t"], log["solve_time"] * 1e3)
    axs[1].set_ylabel("solve time [ms]")
    axs[1].set_xlabel("t [s]")
    axs[1].grid(alpha=0.3)
    return fig


def _saver(out: Path, figures: Figures):
    """``save(fig, name, tight)``: writes ``out/name`` and closes the figure; a full or
    read-only disk is one `OutputError` line naming what was written."""
    import matplotlib.pyplot as plt

    def save(fig: Figure, name: str, tight: bool = True) -> None:
        p = out / name
        if tight:
            fig.tight_layout()
        try:
            fig.savefig(p, dpi=110)
        except OSError as exc:  # a full or read-only disk: the figures so far are kept
            from mjnmpc.errors import OutputError

            raise OutputError(
                "--out",
                str(out),
                f"a location that takes the figures (writing "
                f"{name} failed: {exc.strerror or type(exc).__name__}; written: "
                f"{', '.join(f.name for f in figures) or 'nothing'})",
            ) from None
        finally:
            plt.close(fig)
        figures.append(p)

    return save


def plot_log(log_dir: str | Path, out_dir: str | Path | None = None) -> Figures:
    """Write the figures of a run into ``out_dir`` (default ``log_dir``).

    Returns the paths written (a list), with ``.skipped`` naming each figure left out and why
    (``weights.png`` for a controller whose weights do not vary).
    """
    import matplotlib

    matplotlib.use("Agg")

    log = load_log(log_dir)
    if len(log["t"]) == 0 or len(log["t_fine"]) == 0:
        raise ConfigError("LOG_DIR", str(log_dir), "a run log with at least one sample")
    out = Path(out_dir or log_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = Figures()
    save = _saver(out, figures)

    solids = obstacle_solids(log_dir, log)
    views = choose_views(path_points(log))
    save(path_figure(log, solids, views), "path.png", tight=False)
    save(tracking_error_figure(log), "tracking_error.png")
    for key, _, _, fname in TIME_SERIES:  # laid out with the legend outside: no tight_layout
        save(time_series_figure(log, key), fname, tight=False)
    # laid out with its colorbar (and the link widths drawn at that scale): no tight_layout
    save(postures_figure(log, solids, views), "postures.png", tight=False)
    why = weights_skip_reason(log)
    if why is None:
        save(weights_figure(log), "weights.png")
    else:
        figures.skipped["weights.png"] = why
    save(clearance_figure(log), "clearance_solve_time.png")
    return figures
