"""Box and mesh obstacles: the planner's sphere cover is conservative and within its stated slack
of MuJoCo's own distance; bad mesh files get one-line errors; the bundled workcell is clear."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from mjnmpc.errors import ConfigError
from mjnmpc.robot.geometry import joint_points_np
from mjnmpc.robot.params import PAPER_ARM
from mjnmpc.scenario.load import bundled_scenarios, load_scenario
from mjnmpc.sim.plant import Plant
from mjnmpc.world.shapes import parse_shape

MESHES = Path(bundled_scenarios()["workcell"]).parent


@pytest.fixture()
def _private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MJNMPC_CACHE", str(tmp_path / "cache"))


def _l_bracket(path):
    """A non-convex L-shaped part (two boxes), as an STL."""
    a = trimesh.creation.box(extents=[0.12, 0.03, 0.03])
    b = trimesh.creation.box(extents=[0.03, 0.03, 0.10])
    b.apply_translation([-0.045, 0.0, 0.05])
    trimesh.util.concatenate([a, b]).export(path)
    return path


SHAPES = [
    (
        {"box": [0.035, 0.035, 0.035], "pos": [0.41, 0.08, 0.29], "quat": [0.9239, 0, 0, 0.3827]},
        None,
    ),
    ({"mesh": "meshes/fixture.stl", "pos": [0.10, -0.12, 0.32]}, MESHES),
    (
        {
            "mesh": "L.stl",
            "pos": [0.35, -0.25, 0.1],
            "quat": [0.8, 0.2, 0.3, 0.1],
            "max_spheres": 6,
        },
        "L",
    ),
]


def _shape(entry, base, tmp_path):
    if base == "L":
        _l_bracket(tmp_path / "L.stl")
        base = tmp_path
    return parse_shape(entry, "obstacles[0]", base)


@pytest.mark.parametrize("entry,base", SHAPES)
def test_cover_contains_the_hull(entry, base, tmp_path):
    """Every mesh vertex and a dense sample of the hull's surface lie inside some sphere; the
    number of spheres respects max_spheres."""
    sh = _shape(entry, base, tmp_path)
    cov = sh.cover()
    assert 1 <= len(cov.radii) <= entry.get("max_spheres", 8)
    hull = trimesh.Trimesh(sh.vertices, sh.faces).convex_hull
    pts = np.vstack([sh.vertices, trimesh.sample.sample_surface(hull, 5000, seed=1)[0]])
    inside = np.linalg.norm(pts[:, None, :] - cov.centres[None], axis=2) <= cov.radii[None] + 1e-12
    assert inside.any(axis=1).all()


@pytest.mark.parametrize("entry,base", SHAPES)
def test_planner_distance_is_conservative_within_slack(entry, base, tmp_path):
    """For random arm postures: the distance to the cover never exceeds MuJoCo's distance to the
    shape (conservative), and falls short of it by at most the cover's slack."""
    sh = _shape(entry, base, tmp_path)
    cov = sh.cover()
    plant = Plant(shapes=[sh])
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(300):
        q = rng.uniform([-np.pi, -0.5, -2.5, -2.5], [np.pi, 2.0, 2.5, 2.5])
        pts = joint_points_np(PAPER_ARM, q)
        if pts[:, 2].min() < -0.9:
            continue
        plant.reset(q)
        true = plant.distances()  # one sensor per capsule
        for k in range(3):
            planner = (
                min(
                    _segment_sphere(pts[k], pts[k + 1], c, r)
                    for c, r in zip(cov.centres, cov.radii)
                )
                - PAPER_ARM.capsule_radius
            )
            if 1e-6 < true[k] < 9.0:
                assert planner <= true[k] + 1e-6, (q, k)
                assert true[k] - planner <= cov.slack + 1e-6, (q, k)
                checked += 1
    assert checked > 300


def _segment_sphere(a, b, c, r):
    ab = b - a
    t = np.clip(np.dot(c - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(c - (a + t * ab))) - r


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "mjnmpc.cli", *args], capture_output=True, text=True
    )


def _scenario_with(tmp_path, obstacle: str) -> Path:
    text = Path(bundled_scenarios()["free"]).read_text()
    p = tmp_path / "s.toml"
    p.write_text(text + "\n[[obstacles]]\n" + obstacle + "\n")
    return p


@pytest.mark.parametrize(
    "make,needle",
    [
        (lambda d: (d / "junk.stl").write_bytes(b"\x00\x01 not a mesh" * 10), "obstacles[0].mesh"),
        (
            lambda d: (d / "flat.stl").write_text(
                "solid f\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\nvertex 0 0.1 0\n"
                "endloop\nendfacet\nendsolid f\n"
            ),
            "obstacles[0].mesh",
        ),
        (
            lambda d: trimesh.creation.box(extents=[100, 100, 100]).export(d / "mm.stl"),
            "obstacles[0].scale",
        ),
        (lambda d: None, "obstacles[0].mesh"),
    ],
)
def test_broken_mesh_files_exit_2_with_one_line(tmp_path, make, needle):
    """Unreadable, flat, millimetre-scale and missing meshes: exit 2, one line naming the field."""
    make(tmp_path)
    files = [p.name for p in tmp_path.iterdir() if p.suffix == ".stl"]
    target = files[0] if files else "missing.stl"
    sc = _scenario_with(tmp_path, f'mesh = "{target}"\npos = [0.5, 0.4, 0.4]')
    p = _cli("run", str(sc), "--out", str(tmp_path / "out"))
    lines = p.stderr.strip().splitlines()
    assert (
        p.returncode == 2 and len(lines) == 1 and needle in lines[0] and "Traceback" not in p.stderr
    )
    assert not (tmp_path / "out").exists()


def test_shape_validation_messages():
    with pytest.raises(ConfigError, match=r"obstacles\[0\]: .*exactly one of 'mesh' or 'box'"):
        parse_shape({"mesh": "a.stl", "box": [1, 1, 1]}, "obstacles[0]", None)
    with pytest.raises(ConfigError, match=r"obstacles\[0\].box"):
        parse_shape({"box": [0.1, -0.1, 0.1]}, "obstacles[0]", None)
    with pytest.raises(ConfigError, match=r"obstacles\[0\].quat"):
        parse_shape({"box": [0.1, 0.1, 0.1], "quat": [0, 0, 0, 0]}, "obstacles[0]", None)
    with pytest.raises(ConfigError, match=r"obstacles\[0\].max_spheres"):
        parse_shape({"box": [0.1, 0.1, 0.1], "max_spheres": 0}, "obstacles[0]", None)


def test_cover_is_cached_by_content(tmp_path, _private_cache):
    """The second cover of the same file and settings is read from the cache, not recomputed."""
    import mjnmpc.world.shapes as shapes

    sh = parse_shape({"mesh": "meshes/fixture.stl", "pos": [0.1, -0.12, 0.32]}, "o", MESHES)
    first = sh.cover()
    calls = []
    orig = shapes.sphere_cover
    shapes.sphere_cover = lambda *a: calls.append(a) or orig(*a)
    try:
        again = parse_shape(
            {"mesh": "meshes/fixture.stl", "pos": [0.1, -0.12, 0.32]}, "o", MESHES
        ).cover()
    finally:
        shapes.sphere_cover = orig
    assert not calls and np.array_equal(first.radii, again.radii)


def test_workcell_runs_without_collision():
    """The bundled box-and-mesh scenario: 0 collisions measured by MuJoCo on the real shapes."""
    from mjnmpc.sim.loop import simulate

    r = simulate(load_scenario("workcell"))
    m = r.metrics
    assert m["status"] == "completed" and m["collisions"] == 0 and m["min_clearance_m"] > 0
    assert m["solver_failures"] == 0
    # and the shapes matter: without the obstacle term and the clearance constraint the links hit
    from mjnmpc.scenario.parse import parse_scenario

    raw = dict(r_raw := load_scenario("workcell").raw)
    raw["controller"] = {k: v for k, v in r_raw["controller"].items() if k != "min_clearance"}
    raw["controller"]["R"] = 0.0
    raw["controller"]["codegen"] = False  # another problem shape: spare the compile
    raw["duration"] = 30.0
    m0 = simulate(parse_scenario(raw, base_dir=MESHES)).metrics
    assert m0["collisions"] > 0
