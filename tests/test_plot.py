"""Figures that fit the scene: views from the path's plane, every obstacle geom drawn, equal 3-D
scale, the tracking error over time, postures by time with the run's arm, weights only when they
vary. Properties of the figures, not their pixels."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from mjnmpc import viz
from mjnmpc.runlog.read import load_log, plant_model
from mjnmpc.runlog.write import write_outputs
from mjnmpc.scenario.load import load_scenario
from mjnmpc.sim.loop import simulate
from mjnmpc.viz import plot


def _run(tmp_path_factory, name, *sets):
    out = tmp_path_factory.mktemp(name)
    write_outputs(simulate(load_scenario(name, ["duration=3.0", *sets])), out)
    return out


@pytest.fixture(scope="module")
def arm7(tmp_path_factory):
    """3 s of arm7-workcell: the 7-DOF arm, a rectangle in the x-y plane, two spheres."""
    return _run(tmp_path_factory, "arm7-workcell")


@pytest.fixture(scope="module")
def workcell(tmp_path_factory):
    """3 s of workcell: the paper arm, a y-z rectangle, a box and an STL mesh."""
    return _run(tmp_path_factory, "workcell")


def _extent(view, pts):
    return np.ptp(view.project(pts), axis=0).prod()


def _obstacle_gids(ax):
    arts = list(ax.patches) + list(ax.collections)
    return sorted(a.get_gid() for a in arts if (a.get_gid() or "").startswith("obstacle:"))


def test_views_of_an_xy_path(arm7):
    """The arm7-workcell path (x-y plane) is seen from above in the first view, where its extent
    is the largest of the three coordinate planes, and edge-on (with z) in the second."""
    ref = viz.path_points(load_log(arm7))  # 3 s run along one side: the corners count
    in_plane, edge = viz.choose_views(ref)
    assert in_plane.labels == ("x [m]", "y [m]")
    assert "z [m]" in edge.labels
    planes = [np.eye(3)[list(p)] for p in ((0, 1), (0, 2), (1, 2))]
    areas = [np.ptp(ref @ a.T, axis=0).prod() for a in planes]
    assert _extent(in_plane, ref) == pytest.approx(max(areas))
    assert np.ptp(edge.project(ref)[:, 1]) < 1e-6  # edge-on: the plane is a line


@pytest.mark.parametrize("plane,normal", [("xy", 2), ("yz", 0), ("xz", 1)])
def test_views_of_axis_aligned_rectangles(plane, normal):
    """A rectangle in a coordinate plane: in-plane view spans that plane, the edge-on view holds
    the normal, and z is drawn vertically whenever a view contains it."""
    c = np.array([[0, 0], [0.4, 0], [0.4, 0.3], [0, 0.3], [0, 0]])
    ref = np.zeros((5, 3))
    ref[:, ["xyz".index(a) for a in plane]] = c
    ref[:, normal] = 0.35
    in_plane, edge = viz.choose_views(ref)
    assert {lab[0] for lab in in_plane.labels} == set(plane)
    assert "xyz"[normal] in {lab[0] for lab in edge.labels}
    for v in (in_plane, edge):
        if "z [m]" in v.labels:
            assert v.labels[1] == "z [m]"


def test_views_of_a_straight_line():
    """A straight horizontal line is seen in the vertical plane through it, and from above."""
    ref = np.c_[np.linspace(0.3, 0.5, 20), np.full(20, 0.1), np.full(20, 0.35)]
    in_plane, edge = viz.choose_views(ref)
    assert in_plane.labels == ("x [m]", "z [m]") and edge.labels == ("x [m]", "y [m]")


def test_views_of_a_tilted_circle():
    """A circle in a tilted plane: the in-plane view is that plane (projection keeps the full
    extent, the normal is orthogonal to both axes), and the edge-on view flattens it."""
    a = np.linspace(0, 2 * np.pi, 200)
    n = np.array([1.0, 1.0, 1.0]) / np.sqrt(3)
    u = np.array([1.0, -1.0, 0.0]) / np.sqrt(2)
    w = np.cross(n, u)
    ref = 0.5 + 0.1 * (np.outer(np.cos(a), u) + np.outer(np.sin(a), w))
    in_plane, edge = viz.choose_views(ref)
    np.testing.assert_allclose(in_plane.axes @ in_plane.axes.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(in_plane.axes @ n, 0, atol=1e-9)
    assert np.ptp(in_plane.project(ref), axis=0) == pytest.approx([0.2, 0.2], rel=1e-3)
    assert np.ptp(edge.project(ref)[:, 1]) < 1e-9


def test_every_obstacle_geom_is_drawn(workcell, arm7):
    """Each obstacle geom of the saved plant (workcell: a box and a mesh; arm7: two spheres)
    appears once in each panel of the path and posture figures, as its own shape."""
    for run, kinds in ((workcell, {"box", "mesh"}), (arm7, {"sphere"})):
        log = load_log(run)
        model = plant_model(run, log)
        names = sorted(
            model.geom(i).name
            for i in range(model.ngeom)
            if model.geom(i).name.startswith("obstacle")
        )
        solids = viz.obstacle_solids(run, log)
        assert sorted(s.name for s in solids) == names and {s.kind for s in solids} == kinds
        views = viz.choose_views(viz.path_points(log))
        for make in (plot.path_figure, plot.postures_figure):
            fig = make(log, solids, views)
            panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
            assert len(panels) == 3
            for ax in panels:
                assert _obstacle_gids(ax) == [f"obstacle:{n}" for n in names], make.__name__
            plt.close(fig)


def test_shapes_are_drawn_where_they_are(workcell):
    """The box's and mesh's outlines hold the projection of their centres; the box's extent is
    that of its rotated half sizes."""
    log = load_log(workcell)
    solids = {s.kind: s for s in viz.obstacle_solids(workcell, log)}
    from matplotlib.path import Path as MplPath

    for view in viz.choose_views(viz.path_points(log)):
        for s in solids.values():
            assert MplPath(s.outline(view)).contains_point(view.project(s.centre))
    box = solids["box"]
    from mjnmpc.scenario.load import load_scenario

    pos = next(o["pos"] for o in load_scenario("workcell").raw["obstacles"] if "box" in o)
    np.testing.assert_allclose(box.vertices.mean(0), pos, atol=1e-9)  # the scenario's box
    d = 0.035 * np.sqrt(2)  # half size 35 mm, 45 deg about z
    np.testing.assert_allclose(np.ptp(box.vertices, axis=0), [2 * d, 2 * d, 0.07], atol=1e-6)


def test_3d_axes_have_equal_scale(arm7):
    """The 3-D panel's box aspect is proportional to its axis ranges (1 m is 1 m on x, y, z)."""
    log = load_log(arm7)
    views = viz.choose_views(viz.path_points(log))
    fig = plot.path_figure(log, viz.obstacle_solids(arm7, log), views)
    ax = fig.axes[0]
    ranges = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
    aspect = np.asarray(ax.get_box_aspect())
    np.testing.assert_allclose(aspect / aspect.max(), ranges / ranges.max(), rtol=1e-6)
    plt.close(fig)


def test_postures_by_time_with_the_runs_arm(arm7):
    """Postures: one segment per logged capsule per drawn sample, coloured from early to late,
    a colorbar in seconds, capsules wider than their axes."""
    log = load_log(arm7)
    views = viz.choose_views(viz.path_points(log))
    fig = plot.postures_figure(log, viz.obstacle_solids(arm7, log), views)
    assert any(ax.get_label() == "<colorbar>" and ax.get_ylabel() == "t [s]" for ax in fig.axes)
    n_caps = log["capsules"].shape[1]
    cols = [c for c in fig.axes[1].collections if c.get_gid() == "postures"]
    assert len(cols) == 2  # capsules (at their radius) and axes
    wide, thin = cols
    segs = wide.get_segments()
    assert len(segs) == n_caps * min(len(log["t"]), plot.N_POSTURES)
    c = wide.get_colors()
    assert not np.allclose(c[0], c[-1])  # first and last postures differ in colour
    assert np.min(wide.get_linewidths()) > np.max(thin.get_linewidths())
    plt.close(fig)


def test_plot_log_writes_tracking_error_and_skips_fixed_weights(arm7):
    """A fixed-weight run: tracking_error.png written, weights.png not (skipped with the
    reason); every written PNG is non-trivial; joints labelled with the arm's names."""
    figs = plot.plot_log(arm7)
    names = {p.name for p in figs}
    assert {"path.png", "tracking_error.png", "postures.png", "joint_positions.png"} <= names
    assert "weights.png" not in names and not (arm7 / "weights.png").exists()
    assert "constant" in figs.skipped["weights.png"]
    assert all(p.stat().st_size > 5000 for p in figs)
    labels = plot.joint_labels(load_log(arm7))
    assert labels[0] == "shoulder pan (1)" and len(labels) == 7


def test_fuzzy_run_writes_weights(tmp_path_factory):
    """A fuzzy controller's Q and R vary: weights.png is written and nothing is skipped."""
    run = _run(tmp_path_factory, "paper-fuzzy")
    log = load_log(run)
    assert plot.weights_skip_reason(log) is None
    figs = plot.plot_log(run)
    assert "weights.png" in {p.name for p in figs} and not figs.skipped


def test_tracking_error_shades_the_boundary_periods(workcell, arm7):
    """The tracking-error plot shades the times a link is within 0.2 m of an obstacle, and only
    then (workcell starts inside the boundary; 3 s of arm7-workcell stay outside it)."""
    for run in (workcell, arm7):
        log = load_log(run)
        fig = plot.tracking_error_figure(log)
        labels = [c.get_label() for c in fig.axes[0].collections]
        near = bool((log["clearance_fine"] < plot.BOUNDARY).any())
        assert any("within 0.2 m" in lab for lab in labels) == near
        line = fig.axes[0].lines[0]
        err = np.linalg.norm(log["ee_fine"] - log["ref_fine"], axis=1) * 1e3
        np.testing.assert_allclose(line.get_ydata(), err)
        plt.close(fig)
    assert (load_log(workcell)["clearance_fine"] < plot.BOUNDARY).any()


@pytest.mark.parametrize("key", [k for k, *_ in plot.TIME_SERIES])
def test_time_series_legend_covers_no_curve(arm7, key):
    """The legend of joint_positions.png (and the velocity and voltage plots) lies outside the
    axes: its box, in display coordinates, overlaps neither the axes nor any curve's points."""
    log = load_log(arm7)
    fig = plot.time_series_figure(log, key)
    fig.draw_without_rendering()
    (ax,) = fig.axes
    box = ax.get_legend().get_window_extent()
    assert not box.overlaps(ax.get_window_extent())
    for line in ax.get_lines():
        xy = line.get_transform().transform(line.get_xydata())
        inside = (
            (xy[:, 0] >= box.x0)
            & (xy[:, 0] <= box.x1)
            & (xy[:, 1] >= box.y0)
            & (xy[:, 1] <= box.y1)
        )
        assert not inside.any(), line.get_label()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == plot.joint_labels(log)
    assert fig.bbox.contains(box.x1 - 1, box.y1 - 1)  # and it is on the figure, not cut off
    plt.close(fig)
