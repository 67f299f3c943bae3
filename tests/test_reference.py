"""Reference generation along polylines."""

import numpy as np
import pytest

from mjnmpc.errors import ConfigError
from mjnmpc.world.paths import PathReference, rectangle


def test_constant_speed_along_open_polyline():
    """The reference moves at the given speed and stops at the end of an open path."""
    ref = PathReference(np.array([[0, 0, 0], [0.3, 0, 0], [0.3, 0.4, 0]]), speed=0.1)
    assert ref.period == pytest.approx(7.0)
    np.testing.assert_allclose(ref.position_at(1.5), [0.15, 0, 0])
    np.testing.assert_allclose(ref.position_at(5.0), [0.3, 0.2, 0])
    np.testing.assert_allclose(ref.position_at(100.0), [0.3, 0.4, 0])
    np.testing.assert_allclose(ref.position_at(-1.0), [0, 0, 0])


def test_closed_path_wraps_and_keeps_shape():
    """A closed path returns to its start and vector inputs keep their shape."""
    corners = rectangle([0.6, 0, 0], [0.4, 0.3], "yz")
    ref = PathReference(corners, closed=True, speed=0.05)
    assert ref.length == pytest.approx(1.4)
    t = np.linspace(0, 2 * ref.period, 57)
    p = ref.position_at(t)
    assert p.shape == (57, 3)
    np.testing.assert_allclose(ref.position_at(ref.period), corners[0], atol=1e-12)
    speeds = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    # constant speed except in the samples that cut a corner
    assert np.median(speeds) == pytest.approx(0.05)
    assert np.all(ref.distance_to_path(p) < 1e-12)


def test_segment_times():
    """With a time per segment, each segment takes its own time."""
    ref = PathReference(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]]), segment_times=(1.0, 4.0))
    np.testing.assert_allclose(ref.position_at(0.5), [0.5, 0, 0])
    np.testing.assert_allclose(ref.position_at(3.0), [1, 0.5, 0])


def test_rectangle_corners():
    """The rectangle helper gives four corners of the requested size in the requested plane."""
    c = rectangle([0.5, 0.1, -0.2], [0.4, 0.3], "xz")
    assert c.shape == (4, 3)
    np.testing.assert_allclose(c[:, 1], 0.1)
    np.testing.assert_allclose(np.ptp(c[:, 0]), 0.4)
    np.testing.assert_allclose(np.ptp(c[:, 2]), 0.3)


@pytest.mark.parametrize(
    "kwargs,field",
    [
        (dict(waypoints=[[0, 0, 0]]), "path.waypoints"),
        (dict(waypoints=[[0, 0, 0], [0, 0, 0]]), "path.waypoints"),
        (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=-1), "path.speed"),
        (dict(waypoints=[[0, 0, 0], [1, 0, 0]], segment_times=(1.0, 2.0)), "path.segment_times"),
    ],
)
def test_bad_paths_name_the_field(kwargs, field):
    """Bad paths raise a ConfigError naming the field."""
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        PathReference(**kwargs)


# -- circles, splines, CSV trajectories ---------------------------------------------------------
from mjnmpc.world.paths import CircleReference, SplineReference, circle_axes  # noqa: E402
from mjnmpc.world.trajectory import TrajectoryReference, read_trajectory_csv  # noqa: E402


def _speeds(ref, t):
    p = ref.position_at(t)
    return np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)


def test_circle_constant_speed_from_its_lowest_point():
    """A yz circle starts at its lowest point, goes towards +y, keeps its radius and speed, and
    closes after 2 pi r / v."""
    ref = CircleReference((0.7, 0.0, 0.0), 0.15, plane="yz", speed=0.025)
    assert ref.closed and ref.period == pytest.approx(2 * np.pi * 0.15 / 0.025)
    np.testing.assert_allclose(ref.position_at(0.0), [0.7, 0.0, -0.15], atol=1e-15)
    assert ref.position_at(1.0)[1] > 0
    t = np.linspace(0, 2 * ref.period, 4001)
    p = ref.position_at(t)
    np.testing.assert_allclose(np.linalg.norm(p - [0.7, 0, 0], axis=1), 0.15, rtol=1e-12)
    np.testing.assert_allclose(p[:, 0], 0.7, atol=1e-15)
    np.testing.assert_allclose(_speeds(ref, t), 0.025, rtol=1e-4)  # chords of a circle
    np.testing.assert_allclose(ref.position_at(ref.period), ref.position_at(0.0), atol=1e-12)
    assert ref.max_acceleration == pytest.approx(0.025**2 / 0.15)
    np.testing.assert_allclose(ref.waypoints[0], ref.position_at(0.0))
    assert ref.waypoints.shape[1] == 3 and ref.length == pytest.approx(2 * np.pi * 0.15)


def test_circle_normal_matches_plane_and_spans_its_plane():
    """normal = [1, 0, 0] is plane "yz"; "xz" is normal [0, -1, 0]; any normal gives a circle
    perpendicular to it, counter-clockwise seen from +normal."""
    t = np.linspace(0, 30, 50)
    a = CircleReference((0.7, 0, 0), 0.1, plane="yz")
    b = CircleReference((0.7, 0, 0), 0.1, normal=(2.0, 0.0, 0.0))
    np.testing.assert_allclose(a.position_at(t), b.position_at(t), atol=1e-15)
    c = CircleReference((0.5, 0, 0.1), 0.1, plane="xz")
    d = CircleReference((0.5, 0, 0.1), 0.1, normal=(0.0, -1.0, 0.0))
    np.testing.assert_allclose(c.position_at(t), d.position_at(t), atol=1e-15)
    n = np.array([1.0, 1.0, 0.5]) / np.linalg.norm([1.0, 1.0, 0.5])
    e = CircleReference((0.6, 0.1, 0.0), 0.12, normal=tuple(n))
    p = e.position_at(t) - [0.6, 0.1, 0.0]
    np.testing.assert_allclose(p @ n, 0.0, atol=1e-15)
    turn = np.cross(p[:-1], p[1:]) @ n
    assert np.all(turn > 0)
    u, v = circle_axes(normal=(0.0, 0.0, 3.0))  # vertical normal: v along world y
    np.testing.assert_allclose([u, v], [[1, 0, 0], [0, 1, 0]], atol=1e-15)


def test_circle_rejects_a_zero_normal():
    """A zero normal names path.circle.normal."""
    with pytest.raises(ConfigError, match=r"path\.circle\.normal.*non-zero"):
        CircleReference((0.7, 0, 0), 0.1, normal=(0.0, 0.0, 0.0))


SPLINE = np.array(
    [
        [0.70, -0.20, -0.12],
        [0.74, 0.00, -0.18],
        [0.70, 0.20, -0.10],
        [0.64, 0.16, 0.10],
        [0.66, -0.02, 0.16],
        [0.72, -0.18, 0.08],
    ]
)


def test_closed_spline_through_points_at_constant_speed():
    """A closed spline passes through every given point, at constant speed along its arc
    length, and joins its start smoothly (same position and velocity across the seam)."""
    ref = SplineReference(SPLINE, closed=True, speed=0.025)
    dense = ref.samples(40001)
    for p in SPLINE:
        assert np.linalg.norm(dense - p, axis=1).min() < 5e-5
    t = np.linspace(0, 1.5 * ref.period, 6001)
    np.testing.assert_allclose(_speeds(ref, t), 0.025, rtol=2e-3)  # chords of a curve
    fine = np.linspace(0, ref.period, 200001)
    np.testing.assert_allclose(_speeds(ref, fine), 0.025, rtol=1e-6)
    np.testing.assert_allclose(ref.position_at(0.0), SPLINE[0], atol=1e-12)
    np.testing.assert_allclose(ref.position_at(ref.period), SPLINE[0], atol=1e-9)
    eps = 1e-3
    v_end = ref.position_at(ref.period) - ref.position_at(ref.period - eps)
    v_start = ref.position_at(eps) - ref.position_at(0.0)
    np.testing.assert_allclose(v_end, v_start, atol=1e-8)
    assert ref.length == pytest.approx(ref.period * 0.025)
    # the polyline through the points is shorter than the smooth curve through them
    assert (
        ref.length > np.linalg.norm(np.diff(np.vstack([SPLINE, SPLINE[:1]]), axis=0), axis=1).sum()
    )
    assert ref.max_acceleration == pytest.approx(ref.max_curvature * 0.025**2)


def test_open_spline_holds_its_end_and_two_points_are_a_line():
    """An open spline stops at its last point; through two points it is the straight line."""
    ref = SplineReference(np.array([[0.5, 0, 0], [0.5, 0.3, 0.4]]), speed=0.1)
    assert ref.period == pytest.approx(5.0)
    np.testing.assert_allclose(ref.position_at(2.5), [0.5, 0.15, 0.2], atol=1e-9)
    np.testing.assert_allclose(ref.position_at(99.0), [0.5, 0.3, 0.4], atol=1e-12)
    np.testing.assert_allclose(ref.position_at(-1.0), [0.5, 0, 0], atol=1e-12)
    assert ref.max_curvature == pytest.approx(0.0, abs=1e-9)
    assert ref.position_at(np.array([0.0, 1.0])).shape == (2, 3)
    assert ref.position_at(1.0).shape == (3,)


@pytest.mark.parametrize(
    "points,closed,match",
    [
        ([[0.5, 0, 0], [0.6, 0, 0]], True, r"path\.spline.*>= 3 points"),
        ([[0.5, 0, 0], [0.5, 0, 0], [0.6, 0, 0]], False, r"path\.spline\[1\].*differs"),
        ([[0.5, 0, 0], [0.6, 0, 0], [0.5, 0, 0]], True, r"path\.spline\[0\].*differs"),
    ],
)
def test_bad_splines(points, closed, match):
    """Too few points for a closed spline, or a repeated point, name the field."""
    with pytest.raises(ConfigError, match=match):
        SplineReference(np.array(points, float), closed=closed)


def test_trajectory_interpolates_cubically_and_holds(tmp_path):
    """A CSV trajectory hits its rows, reproduces a cubic in t exactly (not-a-knot spline),
    holds its first point before 0 and its last after the end; comments and a header in any
    column order are read."""
    t = np.linspace(0, 4, 9)
    p = np.stack([0.5 + 0.01 * t**3, 0.1 * t - 0.02 * t**2, np.full_like(t, 0.2)], axis=1)
    rows = "\n".join(
        f"{z!r}, {a!r}, {ti!r}, {y!r}" for ti, (a, y, z) in zip(t.tolist(), p.tolist())
    )
    f = tmp_path / "traj.csv"
    f.write_text(f"# made by a test\nz [m], x [m], t [s], y [m]\n\n{rows}\n")
    ref = read_trajectory_csv(f)
    assert isinstance(ref, TrajectoryReference) and not ref.closed and ref.speed is None
    assert ref.period == 4.0 and ref.lines.tolist() == list(range(4, 13))
    tt = np.linspace(0, 4, 77)
    exact = np.stack([0.5 + 0.01 * tt**3, 0.1 * tt - 0.02 * tt**2, np.full_like(tt, 0.2)], axis=1)
    np.testing.assert_allclose(ref.position_at(tt), exact, atol=1e-12)
    np.testing.assert_allclose(ref.position_at(10.0), p[-1], atol=1e-12)
    np.testing.assert_allclose(ref.position_at(-3.0), p[0], atol=1e-12)
    np.testing.assert_allclose(ref.waypoints[0], p[0], atol=1e-12)
    speed = np.hypot(0.03 * tt**2, 0.1 - 0.04 * tt)
    assert ref.max_speed == pytest.approx(speed.max(), rel=1e-6)
    assert ref.max_acceleration == pytest.approx(np.hypot(0.06 * 4, 0.04), rel=1e-6)
    assert ref.length == pytest.approx(np.trapezoid(speed, tt), rel=1e-4)
    g = tmp_path / "plain.csv"  # no header: t, x, y, z
    g.write_text("0,0.5,0,0\n1,0.5,0.1,0\n")
    np.testing.assert_allclose(read_trajectory_csv(g).position_at(0.5), [0.5, 0.05, 0])


@pytest.mark.parametrize(
    "text,match",
    [
        ("0,0.5,0,0\n", r"path\.csv: .*at least 2 rows"),
        (
            "0,0.5,0,0\n1,0.5,0.1\n",
            r"path\.csv line 2: got '1,0.5,0.1'; expected a row of 4 finite",
        ),
        ("0.5,0.5,0,0\n1,0.5,0.1,0\n", r"path\.csv line 1: .*first time t = 0"),
        ("0,0.5,0,0\n1,0.5,0,0\n1,0.5,0.1,0\n", r"path\.csv line 3: .*strictly increasing"),
        ("time,x,y,z\n0,0.5,0,0\n", r"path\.csv line 1: .*header naming the columns t, x, y, z"),
        ("t,x,y,z\n0,0.5,0,0\n1,a,0,0\n", r"path\.csv line 3: got '1,a,0,0'"),
        ("0,0.5,0,0\n1,0.5,nan,0\n", r"path\.csv line 2: .*finite"),
        (
            "0,0.5,0,0\n1,0.7_00000,0,0\n",
            r"path\.csv line 2: got '1,0.7_00000,0,0'; expected a row",
        ),
        ("0,0.5,0,0\n1,\u0661,0,0\n", r"path\.csv line 2: .*a row of 4 numbers"),
    ],
)
def test_bad_csv_names_the_line(tmp_path, text, match):
    """Every defect of a CSV trajectory is one line naming the file's line."""
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match) as e:
        read_trajectory_csv(f)
    assert "\n" not in str(e.value)


def test_missing_csv(tmp_path):
    """A missing CSV file names path.csv and the path tried."""
    with pytest.raises(
        ConfigError, match=r"path\.csv: got '.*nope\.csv'; expected an existing CSV"
    ):
        read_trajectory_csv(tmp_path / "nope.csv")


def test_csv_bom_and_trailing_comments_are_read(tmp_path):
    """A UTF-8 byte-order mark (a spreadsheet's export) and a ``# comment`` after a row are
    read as documented: the same trajectory as the plain file."""
    plain = tmp_path / "plain.csv"
    plain.write_text("t, x, y, z\n0, 0.5, 0, 0\n1, 0.5, 0.1, 0\n")
    marked = tmp_path / "marked.csv"
    marked.write_bytes(
        b"\xef\xbb\xbft, x, y, z  # header\n0, 0.5, 0, 0  # start\n1, 0.5, 0.1, 0 # end\n"
    )
    a, b = read_trajectory_csv(plain), read_trajectory_csv(marked)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.times, b.times)


def test_csv_row_limit_is_enforced(tmp_path, monkeypatch):
    """More rows than MAX_CSV_ROWS is one line naming the limit (the documented 4 M rows,
    lowered here so that the test writes a small file)."""
    import mjnmpc.world.trajectory as trajectory

    monkeypatch.setattr(trajectory, "MAX_CSV_ROWS", 1000)
    f = tmp_path / "long.csv"
    f.write_text("".join(f"{i * 1e-3!r},0.7,0,0\n" for i in range(1001)))
    with pytest.raises(
        ConfigError, match=r"^path\.csv: got '.*long\.csv'; expected at most 1000 rows"
    ):
        read_trajectory_csv(f)
    f.write_text("".join(f"{i * 1e-3!r},0.7,0,0\n" for i in range(1000)))
    assert len(read_trajectory_csv(f).times) == 1000
    assert trajectory.MAX_CSV_ROWS == 1000 and monkeypatch.undo() is None
    assert trajectory.MAX_CSV_ROWS == 4_000_000


def test_csv_memory_is_linear_with_a_small_constant(tmp_path):
    """Loading a CSV trajectory streams it: the memory it holds (float64 x 4 per row, its line,
    the spline's coefficients) is a small constant per row, and so is the growth of its peak
    while loading (a fixed, bounded working set aside): measured at 20 000 and 80 000 rows
    (tracemalloc: numpy's arrays are traced)."""
    import tracemalloc

    warm = tmp_path / "warm.csv"  # the first load imports scipy: not the rows' memory
    warm.write_text("0,0.7,0,0\n1,0.7,0.1,0\n")
    read_trajectory_csv(warm)
    held, peak = {}, {}
    for n in (20_000, 80_000):
        f = tmp_path / f"t{n}.csv"
        t = np.arange(n) * 1e-3
        f.write_text("".join(f"{ti:.3f},0.7,{0.1 * np.sin(ti):.6f},0\n" for ti in t))
        tracemalloc.start()
        ref = read_trajectory_csv(f)
        held[n], peak[n] = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert len(ref.times) == n
        del ref
    assert held[20_000] / 20_000 < 200 and held[80_000] / 80_000 < 200, held  # [bytes per row]
    slope = (peak[80_000] - peak[20_000]) / 60_000
    assert slope < 400, (slope, peak)  # [bytes per row]
