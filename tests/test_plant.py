"""The plant leaves far obstacles out (#15): per physics step its clearance is the all-pairs
``mjSENS_GEOMDIST`` value (``Plant(cull=False)``, the old plant) wherever that is below
`EXACT_BELOW`, a lower bound >= `EXACT_BELOW` above it; collisions and trajectories are the same
to the last bit; the capsule balls hold the capsules in every posture; no bundled scenario
leaves anything out."""

import numpy as np
import pytest
import tomllib

from mjnmpc._mujoco import mujoco
from mjnmpc.robot.catalog import bundled_robots, robot_named
from mjnmpc.scenario.load import bundled_scenarios, load_scenario
from mjnmpc.sim.plant import EXACT_BELOW, Plant, capsule_bounds, reachable_obstacles
from mjnmpc.world.obstacles import SphereObstacle
from mjnmpc.world.shapes import parse_shape

Q0 = [-0.27829966, 0.92523900, -1.74167937, -0.21815811]  # paper-workspace's start
MESHES = bundled_scenarios()["workcell"].parent

NEAR = [
    SphereObstacle((0.41, 0.08, 0.29), 0.05),
    SphereObstacle((0.12, -0.10, 0.32), 0.05),
    SphereObstacle((0.55, -0.2, 0.1), 0.08),
]
# moving: from 2.2 m behind the arm (kept: moving obstacles always are) towards it at 0.6 m/s
MOVING = [SphereObstacle((-2.2, 0.0, 0.3), 0.1, velocity=(0.6, 0.0, 0.0))]
FAR = [SphereObstacle((-4.0 - 0.1 * (i % 4), 0.3 * (i // 4) - 0.6, 0.2), 0.05) for i in range(8)]
# spheres between 1.5 m and 2.7 m from the arm's ball: kept (within EXACT_BELOW of it)
MIDDLE = [SphereObstacle((-2.0, 1.0, 0.5), 0.05), SphereObstacle((0.0, 2.2, 0.5), 0.1)]


def _shapes(far=False):
    dx = -4.2 if far else 0.0
    return [
        parse_shape(
            {
                "box": [0.035, 0.035, 0.035],
                "pos": [0.41 + dx, 0.08, 0.12],
                "quat": [0.9239, 0, 0, 0.3827],
            },
            "box",
            None,
        ),
        parse_shape(
            {"mesh": "meshes/fixture.stl", "pos": [0.30 + dx, -0.22, 0.28]}, "mesh", MESHES
        ),
    ]


def _run(plant, seed=0, n=6, steps=400):
    """Hold random voltages (a fixed sequence) from paper-workspace's start; concatenated per-step
    outputs."""
    rng = np.random.default_rng(seed)
    plant.reset(Q0)
    parts = [plant.hold(rng.uniform(-24, 24, 4), steps) for _ in range(n)]
    return {k: np.concatenate([p[k] for p in parts]) for k in ("t", "q", "qd", "clearance")}


def _assert_same(new, ref):
    """Bit-identical states; clearance equal below EXACT_BELOW, a bound in [EXACT_BELOW, ref] above."""
    for k in ("t", "q", "qd"):
        np.testing.assert_array_equal(new[k], ref[k])
    below = ref["clearance"] < EXACT_BELOW
    np.testing.assert_array_equal(new["clearance"][below], ref["clearance"][below])
    above = new["clearance"][~below]
    assert np.all(above >= EXACT_BELOW) and np.all(above <= ref["clearance"][~below])
    np.testing.assert_array_equal(new["clearance"] <= 0, ref["clearance"] <= 0)


def test_clearance_is_the_all_pairs_value_per_step():
    """Near, middle, far and moving spheres, a box and a mesh near, another box and mesh far: the
    far ones are left out, and every step's clearance is the old plant's (it dips below zero)."""
    obstacles = NEAR + MIDDLE + FAR + MOVING
    shapes = _shapes() + _shapes(far=True)
    new = Plant(obstacles=obstacles, shapes=shapes)
    ref = Plant(obstacles=obstacles, shapes=shapes, cull=False)
    assert new.kept[0] == tuple(range(len(NEAR + MIDDLE))) + (len(obstacles) - 1,)
    assert new.kept[1] == (0, 1)
    assert EXACT_BELOW < new.far_bound < np.inf and ref.far_bound == np.inf
    assert new.n_distances == 3 * (len(NEAR + MIDDLE + MOVING) + 2)
    a, b = _run(new), _run(ref)
    _assert_same(a, b)
    assert (b["clearance"] <= 0).sum() > 50 and (b["clearance"] > 0).sum() > 50  # both happen


def test_moving_sphere_passes_through_the_arm():
    """The moving sphere alone with far spheres: it crosses the arm and is measured all the way."""
    new = Plant(obstacles=FAR + MOVING)
    ref = Plant(obstacles=FAR + MOVING, cull=False)
    assert new.kept == ((len(FAR),), ())
    a, b = _run(new, seed=1, n=10, steps=500), _run(ref, seed=1, n=10, steps=500)
    _assert_same(a, b)
    assert b["clearance"].min() < 0 < b["clearance"].max()


def test_far_obstacles_change_nothing():
    """Adding far spheres and far shapes leaves the stepped model, the trajectory and the
    clearance as without them (below EXACT_BELOW); all far: the bound, and no sensor."""
    base = Plant(obstacles=NEAR)
    more = Plant(obstacles=NEAR + FAR, shapes=_shapes(far=True))
    assert more.model.nsensordata == base.model.nsensordata
    assert more.model.nbody == base.model.nbody and more.model.ngeom == base.model.ngeom
    a, b = _run(more, seed=2), _run(base, seed=2)
    _assert_same(a, b)
    only_far = Plant(obstacles=FAR)
    assert only_far.n_distances == 0 and only_far.distances().size == 0
    r = _run(only_far, n=2)
    assert np.all(r["clearance"] == only_far.far_bound) and only_far.far_bound > EXACT_BELOW


def test_to_mjb_keeps_every_obstacle():
    """The saved model (for replays and plots) has every obstacle geom, left out or not."""
    plant = Plant(obstacles=NEAR + FAR, shapes=_shapes(far=True))
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "plant.mjb")
        path.write_bytes(plant.to_mjb())
        model = mujoco.MjModel.from_binary_path(str(path))
    names = {model.geom(g).name for g in range(model.ngeom)}
    assert {f"obstacle_{i}" for i in range(len(NEAR + FAR))} <= names
    assert {"obstacle_shape_0", "obstacle_shape_1"} <= names
    assert model.nmocap == len(NEAR + FAR)


@pytest.mark.parametrize("robot", ["arm4dof", "arm7dof"])
def test_capsule_balls_hold_every_posture(robot):
    """Random postures over each joint's range: every capsule's end points plus its radius stay
    inside its ball (and the bound is not loose by more than the chain allows)."""
    path = bundled_robots()[robot]
    desc = robot_named(str(path)) if path is not None else Plant().robot
    m = desc.spec().compile()
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in desc.capsule_geoms]
    centres, radii = capsule_bounds(m, ids)
    assert np.all(np.isfinite(radii))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    lo = np.where(m.jnt_limited, m.jnt_range[:, 0], -np.pi)
    hi = np.where(m.jnt_limited, m.jnt_range[:, 1], np.pi)
    worst = np.zeros(len(ids))
    for _ in range(500):
        d.qpos[:] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(m, d)
        for n, g in enumerate(ids):
            p, ax = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)[:, 2]
            h, rc = m.geom_size[g][1], m.geom_size[g][0]
            far = max(np.linalg.norm(p + s * h * ax - centres[n]) for s in (-1, 1)) + rc
            worst[n] = max(worst[n], far)
    assert np.all(worst <= radii + 1e-12)
    assert np.all(worst >= 0.5 * radii)  # a bound, not a guess: reached within a factor 2


def test_no_bundled_scenario_leaves_anything_out():
    """Every bundled scenario's obstacles are all within EXACT_BELOW of the arm: the stepped
    model is the old one, so min_clearance_m and every figure are unchanged."""
    checked = 0
    for name, path in bundled_scenarios().items():
        if not tomllib.loads(path.read_text()).get("obstacles"):
            continue  # (loading the others costs seconds: IK starts)
        sc = load_scenario(path)
        keep_s, keep_k, bound = reachable_obstacles(sc.robot, sc.obstacles, sc.shapes, EXACT_BELOW)
        assert (keep_s, keep_k) == (
            tuple(range(len(sc.obstacles))),
            tuple(range(len(sc.shapes))),
        ), name
        assert bound == np.inf
        checked += 1
    assert checked >= 5


def test_validate_timestep_row():
    """`mjnmpc validate`'s timestep row (a short run here: 1 s): the default step's tool path is
    within 0.1 mm of the 10x finer step's, and the row states the clearance check's resolution."""
    from mjnmpc.studies.validate import TIMESTEP_TOL, timestep_row

    row = timestep_row(1.0)
    assert row.tolerance == TIMESTEP_TOL == 1e-4 and row.passed, row
    assert row.samples >= 100 and "links move <=" in row.note


def test_warnings_are_counted_per_hold():
    """MuJoCo's warnings (here a NaN voltage, which MuJoCo zeroes and warns of) count once in
    the hold that raised them and not again, nor negatively, in the holds after: a hold split
    into pieces (`mjnmpc.sim.loop`'s HOLD_CHUNK) sums to the warnings it raised."""
    plant = Plant()
    good = np.zeros(plant.robot.nq)
    assert plant.hold(good, 10)["warnings"] == 0
    bad = good.copy()
    bad[0] = np.nan
    assert plant.hold(bad, 10)["warnings"] >= 1
    assert plant.hold(good, 10)["warnings"] == 0
    assert plant.hold(good, 10)["warnings"] == 0
    pieces = [plant.hold(bad, 5)["warnings"], plant.hold(good, 5)["warnings"]]
    assert pieces[0] >= 1 and sum(pieces) == pieces[0]
