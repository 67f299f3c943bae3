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

from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjnmpc.errors import ConfigError
from mjnmpc.robot.params import FUZZY_BOUNDARY as BOUNDARY  # [m] Section V
from mjnmpc.runlog.read import load_log, plant_model

__all__ = [
    "plot_log",
    "choose_views",
    "path_points",
    "obstacle_solids",
    "View",
    "Solid",
    "Figures",
    "path_figure",
    "postures_figure",
    "tracking_error_figure",
    "weights_skip_reason",
    "BOUNDARY",
]

JOINTS = ("turret (1)", "shoulder (2)", "elbow (3)", "wrist (4)")  # logs without joint names
SNAP_DEG = 10.0  # a fitted direction within this angle of a coordinate axis is that axis
N_POSTURES = 15  # postures drawn along the run
MIN_EXTENT = 0.3  # no axis spans less than this share of the largest (a flat path stays legible)
OBSTACLE_COLOUR = "C3"
AXES = np.eye(3)


class View(NamedTuple):
    """A 2-D projection of the workspace.

    Attributes:
        name: ``"in-plane"`` (the path's own plane) or ``"edge-on"``.
        axes: (2, 3) orthonormal directions drawn horizontally and vertically.
        labels: The axis labels, e.g. ``("x [m]", "y [m]")``.
    """

    name: str
    axes: np.ndarray
    labels: tuple[str, str]

    def project(self, points) -> np.ndarray:
        """(..., 3) points [m] -> (..., 2) coordinates in this view [m]."""
        return np.asarray(points, dtype=float) @ self.axes.T

    @property
    def title(self) -> str:
        names = [lab.split(" [")[0] for lab in self.labels]
        pair = "–".join(names) if all(len(n) == 1 for n in names) else ""
        return f"{self.name} ({pair})" if pair else self.name


class Solid(NamedTuple):
    """An obstacle geom in world coordinates, as drawn.

    Attributes:
        name: The geom's name (``obstacle_0``, ``obstacle_shape_1``, ...).
        kind: ``sphere``, ``box``, ``mesh`` or another MuJoCo primitive's name.
        centre: (3,) [m] the geom's position.
        radius: [m] a sphere's radius (nan for other kinds).
        vertices: (N, 3) [m] the surface's vertices (empty for a sphere).
        faces: (F, 3) vertex indices of its triangles (empty for a sphere).
        velocity: (3,) [m/s] a moving sphere's velocity (zeros otherwise).
    """

    name: str
    kind: str
    centre: np.ndarray
    radius: float
    vertices: np.ndarray
    faces: np.ndarray
    velocity: np.ndarray

    def outline(self, view: View) -> np.ndarray:
        """The (M, 2) polygon of this solid's projection in ``view`` (its convex hull)."""
        from scipy.spatial import ConvexHull

        if self.kind == "sphere":
            a = np.linspace(0, 2 * np.pi, 64, endpoint=False)
            return view.project(self.centre) + self.radius * np.stack([np.cos(a), np.sin(a)], 1)
        p = view.project(self.vertices)
        try:
            return p[ConvexHull(p).vertices]
        except Exception:  # a flat or degenerate shape seen edge-on: its extreme points
            return p[[np.argmin(p[:, 0]), np.argmax(p[:, 0])]]


class Figures(list):
    """The figures written (a list of their paths) and those skipped: ``skipped[name] = why``."""

    def __init__(self, paths=(), skipped=None) -> None:
        super().__init__(paths)
        self.skipped: dict[str, str] = dict(skipped or {})


def _joint_labels(log) -> list[str]:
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


# -- views -----------------------------------------------------------------------------------------


def _snap(v: np.ndarray) -> tuple[np.ndarray, int | None]:
    """``v`` as a coordinate axis if within SNAP_DEG of one (and which), else itself, signed so
    that its largest component is positive."""
    i = int(np.argmax(np.abs(v)))
    if abs(v[i]) >= np.cos(np.radians(SNAP_DEG)):
        return AXES[i].copy(), i
    return v * np.sign(v[i]), None


def _label(v: np.ndarray, i: int | None) -> str:
    if i is not None:
        return f"{'xyz'[i]} [m]"
    return f"({v[0]:+.2f}, {v[1]:+.2f}, {v[2]:+.2f}) · p [m]"


def choose_views(path) -> tuple[View, View]:
    """The two 2-D views of a path (N, 3) [m]: in its plane, and edge-on. (`plot_log` passes
    the desired path with its waypoints, `path_points`, so a short run along one side of a
    rectangle still finds the rectangle's plane.)

    A plane is fitted to the path by SVD (its normal: the direction of least spread). A fitted
    direction within 10° of a coordinate axis is snapped to it, so the views of the usual
    axis-aligned paths are coordinate planes with labelled axes. The in-plane view spans the
    two directions of most spread (an x–y path is seen from above; a straight line in the
    vertical plane through it); the edge-on view spans the normal and one in-plane direction,
    with z vertical where it can be (a vertical plane is then seen from the side, a horizontal
    one along its longer side).
    """
    p = np.asarray(path, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    spread = p - p.mean(0) if len(p) else np.zeros((1, 3))
    if len(p) < 2 or np.abs(spread).max() < 1e-9:  # a point: the paper's y–z and x–z
        vt = AXES[[1, 2, 0]]
    else:
        _, sv, vt = np.linalg.svd(spread, full_matrices=True)
        if sv[1] <= 1e-3 * sv[0]:  # a straight line: the vertical plane through it (a side
            # view); for a vertical line, the plane through it and x
            u1 = vt[0]
            up = AXES[2] if abs(u1[2]) < np.cos(np.radians(SNAP_DEG)) else AXES[0]
            u2 = up - (up @ u1) * u1
            u2 /= np.linalg.norm(u2)
            vt = np.stack([u1, u2, np.cross(u1, u2)])
    normal, k_n = _snap(vt[2])
    if k_n is not None:  # an axis-aligned plane: the two other coordinate axes, in x, y, z order
        plane = [i for i in range(3) if i != k_n]
        in_plane = View("in-plane", AXES[plane], tuple(_label(AXES[i], i) for i in plane))
        extent = np.ptp(p, axis=0) if len(p) else np.zeros(3)
        # edge-on: the normal and an in-plane axis along which the path extends (not a line's
        # cross direction): the one that puts z vertical, else the longer one
        flat = extent < 1e-3 * max(float(extent.max()), 1e-12)
        cands = sorted(plane, key=lambda i: (bool(flat[i]), 2 not in (i, k_n), -extent[i], i))
        pair = sorted((cands[0], k_n))
        edge = View("edge-on", AXES[pair], tuple(_label(AXES[i], i) for i in pair))
        return in_plane, edge
    (u1, k1), (u2, k2) = _snap(vt[0]), _snap(vt[1])
    if k1 is None or k2 is None or k1 == k2:  # keep the fitted, orthonormal directions
        u1, k1 = vt[0] * np.sign(vt[0][np.argmax(np.abs(vt[0]))]), None
        u2 = np.cross(normal, u1)
        k2 = None
    if abs(u1[2]) > abs(u2[2]):  # the more vertical direction drawn vertically
        (u1, k1), (u2, k2) = (u2, k2), (u1, k1)
    in_plane = View("in-plane", np.stack([u1, u2]), (_label(u1, k1), _label(u2, k2)))
    edge = View("edge-on", np.stack([u1, normal]), (_label(u1, k1), _label(normal, None)))
    return in_plane, edge


def path_points(log) -> np.ndarray:
    """The points a run's path plane is fitted to: the desired path as run, and its waypoints."""
    wp = np.asarray(log.get("waypoints", np.zeros((0, 3))), float)
    wp = wp.reshape(-1, 3) if wp.size % 3 == 0 else np.zeros((0, 3))
    return np.vstack([np.asarray(log["ref_fine"], float).reshape(-1, 3), wp])


# -- obstacles -------------------------------------------------------------------------------------


def _box_mesh(centre, rot, half) -> tuple[np.ndarray, np.ndarray]:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    verts = centre + (signs * half) @ rot.T
    faces = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ]
    )
    return verts, faces


def _primitive_points(gtype: int, size: np.ndarray) -> np.ndarray:
    """Surface points of a convex MuJoCo primitive in its own frame (for other geom types)."""
    from mjnmpc._mujoco import mujoco

    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24, endpoint=False), np.linspace(0, np.pi, 13))
    ball = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], -1).reshape(-1, 3)
    ring = np.stack([np.cos(u[0]), np.sin(u[0]), np.zeros_like(u[0])], -1)
    G = mujoco.mjtGeom
    if gtype == G.mjGEOM_ELLIPSOID:
        return ball * size[:3]
    if gtype == G.mjGEOM_CYLINDER:
        r, h = size[0], size[1]
        return np.vstack([ring * r + [0, 0, h], ring * r - [0, 0, h]])
    if gtype == G.mjGEOM_CAPSULE:
        r, h = size[0], size[1]
        return np.vstack([ball * r + [0, 0, h], ball * r - [0, 0, h]])
    return np.zeros((0, 3))


def _solids_from_model(model, log) -> list[Solid]:
    from scipy.spatial import ConvexHull

    from mjnmpc._mujoco import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    G = mujoco.mjtGeom
    centres = np.asarray(log.get("obstacle_centres", np.zeros((0, 3))), float).reshape(-1, 3)
    vels = np.asarray(log.get("obstacle_velocities", np.zeros_like(centres)), float).reshape(-1, 3)
    solids = []
    for g in range(model.ngeom):
        name = model.geom(g).name
        if not name.startswith("obstacle"):
            continue
        gtype, size = int(model.geom_type[g]), model.geom_size[g]
        pos, rot = data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy()
        empty, nofaces = np.zeros((0, 3)), np.zeros((0, 3), int)
        vel = np.zeros(3)
        if name.startswith("obstacle_") and name[9:].isdigit() and int(name[9:]) < len(centres):
            i = int(name[9:])  # a logged sphere: its logged centre at t = 0 and its velocity
            pos, vel = centres[i], vels[i]
        if gtype == G.mjGEOM_SPHERE:
            solids.append(Solid(name, "sphere", pos, float(size[0]), empty, nofaces, vel))
            continue
        if gtype == G.mjGEOM_BOX:
            verts, faces = _box_mesh(pos, rot, size)
            kind = "box"
        elif gtype == G.mjGEOM_MESH:
            mid = int(model.geom_dataid[g])
            a, n = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
            verts = pos + model.mesh_vert[a : a + n] @ rot.T
            faces = model.mesh_face[fa : fa + fn].astype(int)
            kind = "mesh"
        else:
            pts = _primitive_points(gtype, size)
            if not len(pts):  # a plane or height field named obstacle*: nothing to outline
                continue
            verts = pos + pts @ rot.T
            faces = ConvexHull(verts).simplices
            kind = G(gtype).name.removeprefix("mjGEOM_").lower()
        solids.append(Solid(name, kind, pos, float("nan"), verts, faces, vel))
    return solids


def obstacle_solids(log_dir: str | Path, log: dict | None = None) -> list[Solid]:
    """Every obstacle geom of a run, in world coordinates at t = 0.

    From the plant model saved with the run (``plant.mjb.gz``): its geoms named ``obstacle*``
    (spheres, boxes, meshes, other primitives). A log without it (or from another MuJoCo
    version) gives the logged spheres and, for its shapes, the planner's sphere covers.
    """
    log_dir = Path(log_dir)
    log = load_log(log_dir) if log is None else log
    if (log_dir / "plant.mjb.gz").is_file():
        import warnings

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model = plant_model(log_dir, log)
        if not any(issubclass(w.category, RuntimeWarning) for w in caught):
            return _solids_from_model(model, log)
    empty, nofaces = np.zeros((0, 3)), np.zeros((0, 3), int)
    c = np.asarray(log.get("obstacle_centres", np.zeros((0, 3))), float).reshape(-1, 3)
    v = np.asarray(log.get("obstacle_velocities", np.zeros_like(c)), float).reshape(-1, 3)
    r = np.asarray(log.get("obstacle_radii", np.zeros(0)), float).ravel()
    solids = [
        Solid(f"obstacle_{i}", "sphere", c[i], float(r[i]), empty, nofaces, v[i])
        for i in range(len(r))
    ]
    cc = np.asarray(log.get("cover_centres", np.zeros((0, 3))), float).reshape(-1, 3)
    cr = np.asarray(log.get("cover_radii", np.zeros(0)), float).ravel()
    solids += [
        Solid(f"obstacle_cover_{i}", "sphere", cc[i], float(cr[i]), empty, nofaces, np.zeros(3))
        for i in range(len(cr))
    ]
    return solids


def _solid_points(s: Solid) -> np.ndarray:
    if s.kind == "sphere":
        return s.centre + s.radius * np.vstack([AXES, -AXES])
    return s.vertices


def _draw_solid_3d(ax, s: Solid, **kw):
    gid = f"obstacle:{s.name}"
    if s.kind == "sphere":
        u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
        c, r = s.centre, s.radius
        art = ax.plot_surface(
            c[0] + r * np.cos(u) * np.sin(v),
            c[1] + r * np.sin(u) * np.sin(v),
            c[2] + r * np.cos(v),
            color=OBSTACLE_COLOUR,
            alpha=0.5,
            lw=0,
            **kw,
        )
    else:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        art = Poly3DCollection(
            s.vertices[s.faces],
            facecolor=OBSTACLE_COLOUR,
            alpha=0.45,
            edgecolor="darkred",
            linewidths=0.2,
            **kw,
        )
        ax.add_collection3d(art)
    art.set_gid(gid)
    return art


def _draw_solid_2d(ax, s: Solid, view: View):
    import matplotlib.pyplot as plt

    patch = plt.Polygon(
        s.outline(view),
        closed=True,
        facecolor=OBSTACLE_COLOUR,
        alpha=0.4,
        edgecolor="darkred",
        lw=0.6,
    )
    patch.set_gid(f"obstacle:{s.name}")
    ax.add_patch(patch)
    return patch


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


def path_figure(log, solids, views):
    """Desired vs actual tool path (Figs. 3, 8, 14): 3-D, in the path's plane, edge-on."""
    import matplotlib.pyplot as plt

    ee, ref = log["ee_fine"], log["ref_fine"]
    t_end = float(log["t_fine"][-1]) if len(log["t_fine"]) else 0.0
    tracks = _moving_tracks(solids, t_end)
    fig = plt.figure(figsize=(13, 4.4), layout="constrained")
    fig.get_layout_engine().set(wspace=0.06)  # the 3-D z label lies outside its axes' box
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    ax.plot(*ref.T, "k--", lw=1, label="desired")
    ax.plot(*ee.T, "C0", lw=1.5, label="actual")
    for s in solids:
        _draw_solid_3d(ax, s)
    for _, tr in tracks:
        ax.plot(*tr.T, ":", color=OBSTACLE_COLOUR, lw=1)
    pts = [ref, ee] + [_solid_points(s) for s in solids]
    _set_equal_3d(ax, np.vstack(pts))
    _tidy_3d(ax)
    ax.legend(loc="upper left", fontsize=8)
    for k, view in enumerate(views):
        a = fig.add_subplot(1, 3, k + 2)
        a.plot(*view.project(ref).T, "k--", lw=1, label="desired")
        a.plot(*view.project(ee).T, "C0", lw=1.5, label="actual")
        for s in solids:
            _draw_solid_2d(a, s, view)
        for _, tr in tracks:
            a.plot(*view.project(tr).T, ":", color=OBSTACLE_COLOUR, lw=1)
        _pad_2d(a, np.vstack([view.project(p) for p in pts]))
        a.set_xlabel(view.labels[0]), a.set_ylabel(view.labels[1])
        a.set_title(view.title, fontsize=9)
        a.set_aspect("equal")
        a.grid(alpha=0.3)
    return fig


def _link_widths(ax, radii, view_span=None) -> np.ndarray:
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


def postures_figure(log, solids, views):
    """The arm's postures along the run (Figs. 7, 16), coloured by time, with the run's own
    capsules (their axes at their radius): 3-D and the two views."""
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    caps = _postures(log)
    t = np.asarray(log["t"], float)
    idx = np.unique(np.linspace(0, len(caps) - 1, min(len(caps), N_POSTURES)).round().astype(int))
    idx = idx[idx >= 0]
    norm = Normalize(float(t[0]) if len(t) else 0.0, float(t[-1]) if len(t) > 1 else 1.0)
    cmap = plt.get_cmap("viridis")
    radii = _capsule_radii(log, caps.shape[1] if caps.ndim == 4 else 0)
    segs = caps[idx].reshape(-1, 2, 3) if len(idx) else np.zeros((0, 2, 3))
    colours = np.repeat(cmap(norm(t[idx])), caps.shape[1], axis=0) if len(idx) else np.zeros((0, 4))
    seg_r = np.tile(radii, len(idx))
    ref, ee = log["ref_fine"], log["ee_fine"]

    fig = plt.figure(figsize=(14, 4.6), layout="constrained")
    fig.get_layout_engine().set(wspace=0.06)  # the 3-D z label lies outside its axes' box
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    for s in solids:
        _draw_solid_3d(ax, s)
    ax.plot(*ref.T, "k--", lw=1)
    ax.plot(*ee.T, "C0", lw=1)
    pts = np.vstack([ref, ee, segs.reshape(-1, 3)] + [_solid_points(s) for s in solids])
    _set_equal_3d(ax, pts)
    _tidy_3d(ax)
    axes = [ax]
    for k, view in enumerate(views):
        a = fig.add_subplot(1, 3, k + 2)
        for s in solids:
            _draw_solid_2d(a, s, view)
        a.plot(*view.project(ref).T, "k--", lw=1)
        a.plot(*view.project(ee).T, "C0", lw=1)
        _pad_2d(a, view.project(pts))
        a.set_aspect("equal")
        a.set_xlabel(view.labels[0]), a.set_ylabel(view.labels[1])
        a.set_title(view.title, fontsize=9)
        a.grid(alpha=0.3)
        axes.append(a)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes, label="t [s]", shrink=0.8, pad=0.02)
    # the link widths need the final layout: lay out first, then add the links
    fig.draw_without_rendering()
    span = float(np.ptp(pts, axis=0).max()) if len(pts) else 1.0
    for a, view in zip(axes, (None,) + tuple(views)):
        # each link twice: its capsule (true width, faint: postures overlap) and its axis
        for width, alpha in (
            (_link_widths(a, seg_r, span if view is None else None), 0.1),
            (1.4, 0.95),
        ):
            if view is None:
                lc = Line3DCollection(
                    segs, colors=colours, alpha=alpha, capstyle="round", linewidths=width
                )
                a.add_collection3d(lc)
            else:
                lc = LineCollection(
                    view.project(segs),
                    colors=colours,
                    alpha=alpha,
                    capstyle="round",
                    linewidths=width,
                )
                a.add_collection(lc)
            lc.set_gid("postures")
    return fig


def tracking_error_figure(log):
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
        tx = ax.get_xaxis_transform()
        near = clear < BOUNDARY
        if near.any():
            ax.fill_between(
                tf,
                0,
                1,
                where=near,
                transform=tx,
                color="C1",
                alpha=0.2,
                lw=0,
                step="mid",
                label=f"a link within {BOUNDARY:g} m of an obstacle",
            )
        if (clear <= 0).any():
            ax.fill_between(
                tf,
                0,
                1,
                where=clear <= 0,
                transform=tx,
                color="C3",
                alpha=0.35,
                lw=0,
                step="mid",
                label="contact",
            )
    top = float(np.nanmax(err)) if len(err) and np.isfinite(err).any() else 1.0
    ax.set_ylim(0, 1.4 * max(top, 1e-3))  # headroom for the legend
    ax.set_xlabel("t [s]"), ax.set_ylabel("tracking error [mm]"), ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return fig


def weights_skip_reason(log) -> str | None:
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


def weights_figure(log):
    """Q and R over time (Fig. 17): the first prediction step, and the range over the horizon."""
    import matplotlib.pyplot as plt

    t = log["t"]
    fig, axs = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    for a, key in zip(axs, ("Q", "R")):
        w = log[key]
        a.plot(t, w[:, 0], label=f"{key} at j = 1")
        a.fill_between(t, np.nanmin(w, 1), np.nanmax(w, 1), alpha=0.3, label="range over horizon")
        a.set_ylabel(key), a.grid(alpha=0.3), a.legend(fontsize=8)
    axs[-1].set_xlabel("t [s]")
    return fig


def plot_log(log_dir: str | Path, out_dir: str | Path | None = None) -> Figures:
    """Write the figures of a run into ``out_dir`` (default ``log_dir``).

    Returns the paths written (a list), with ``.skipped`` naming each figure left out and why
    (``weights.png`` for a controller whose weights do not vary).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = load_log(log_dir)
    if len(log["t"]) == 0 or len(log["t_fine"]) == 0:
        raise ConfigError("LOG_DIR", str(log_dir), "a run log with at least one sample")
    out = Path(out_dir or log_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = Figures()

    def save(fig, name, tight=True):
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

    solids = obstacle_solids(log_dir, log)
    views = choose_views(path_points(log))
    save(path_figure(log, solids, views), "path.png", tight=False)
    save(tracking_error_figure(log), "tracking_error.png")

    t = log["t"]
    labels = _joint_labels(log)
    for key, name, unit, fname in (
        ("q", "joint position", "rad", "joint_positions.png"),
        ("qd", "joint velocity", "rad/s", "joint_velocities.png"),
        ("voltages", "motor voltage", "V", "voltages.png"),
    ):
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for j, label in enumerate(labels):
            ax.plot(t, log[key][:, j], label=label)
        ax.set_xlabel("t [s]"), ax.set_ylabel(f"{name} [{unit}]"), ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=2 if len(labels) > 4 else 1)
        save(fig, fname)

    # laid out with its colorbar (and the link widths drawn at that scale): no tight_layout
    save(postures_figure(log, solids, views), "postures.png", tight=False)

    why = weights_skip_reason(log)
    if why is None:
        save(weights_figure(log), "weights.png")
    else:
        figures.skipped["weights.png"] = why

    fig, axs = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    if "clearance_fine" in log and np.isfinite(log["clearance_fine"]).any():
        axs[0].plot(log["t_fine"], log["clearance_fine"] * 1e3)
        axs[0].axhline(
            BOUNDARY * 1e3, color="k", ls=":", lw=1, label=f"{BOUNDARY:g} m fuzzy boundary"
        )
        axs[0].legend(fontsize=8)
    axs[0].set_ylabel("clearance [mm]"), axs[0].grid(alpha=0.3)
    axs[1].plot(t, log["solve_time"] * 1e3)
    axs[1].set_ylabel("solve time [ms]"), axs[1].set_xlabel("t [s]"), axs[1].grid(alpha=0.3)
    save(fig, "clearance_solve_time.png")
    return figures
