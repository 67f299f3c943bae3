"""Obstacle slots (`mjnmpc.control.slots`): the bound on what they leave out, and the closed loop
with k slots against every obstacle compiled in."""

import warnings

import numpy as np
import pytest

from mjnmpc.api import load_scenario
from mjnmpc.control.controllers.nmpc import NmpcController
from mjnmpc.control.slots import SLOT_TOLERANCE, ObstacleArrays, band_for, pair_distances, select
from mjnmpc.control.solver import SlotWarning
from mjnmpc.model import ArmModel
from mjnmpc.sim.loop import simulate
from mjnmpc.world.obstacles import SphereObstacle


def _soft_min(d, k):
    lo = d.min()
    return lo - np.log(np.sum(np.exp(-k * (d - lo)))) / k


def test_pair_distances_match_the_models_clearance():
    """The vectorised distances equal the model's own capsule-sphere clearance, pair by pair."""
    am = ArmModel()
    rng = np.random.default_rng(0)
    q = rng.uniform(-1.5, 1.5, (3, 4))
    obs = [
        SphereObstacle(tuple(rng.uniform(-0.6, 0.6, 3)), float(rng.uniform(0.02, 0.1)))
        for _ in range(5)
    ]
    arr = ObstacleArrays(obs)
    d = pair_distances(
        am.capsule_points(q), am.capsule_radii, arr.centres_at(np.zeros(3)), arr.radii
    )
    for s in range(3):
        for i, ob in enumerate(obs):
            assert d[s, :, i].min() == pytest.approx(
                am.clearance_np(q[s], ob.centre, ob.radius), abs=1e-12
            )


@pytest.mark.parametrize("seed", range(5))
def test_omitted_obstacles_change_the_soft_minimum_by_less_than_the_tolerance(seed):
    """D_o over the selected obstacles is within SLOT_TOLERANCE of D_o over all of them, at
    every step, on scenes of hundreds of spheres around random postures."""
    am = ArmModel()
    rng = np.random.default_rng(seed)
    k = 100.0
    q = rng.uniform(-1.5, 1.5, (5, 4))
    n = 300
    obs = ObstacleArrays(
        [
            SphereObstacle(tuple(rng.uniform(-0.8, 0.8, 3)), float(rng.uniform(0.01, 0.05)))
            for _ in range(n)
        ]
    )
    d = pair_distances(
        am.capsule_points(q), am.capsule_radii, obs.centres_at(np.zeros(5)), obs.radii
    )
    band = band_for(k, 3 * n)
    idx = select(d, band)
    assert len(idx) < n  # it does leave some out
    for s in range(5):
        full = _soft_min(d[s].ravel(), k)
        part = _soft_min(d[s][:, idx].ravel(), k)
        assert abs(full - part) <= SLOT_TOLERANCE
        assert d[s][:, idx].min() == d[s].min()  # the nearest pair is always kept


def _far_spheres(n, rng):
    """Spheres behind the base, out of the arm's way (x < -0.3 m)."""
    return [
        {
            "centre": [
                float(rng.uniform(-1.2, -0.45)),
                float(rng.uniform(-0.8, 0.8)),
                float(rng.uniform(0.0, 0.8)),
            ],
            "radius": 0.04,
        }
        for _ in range(n)
    ]


def _with(scenario_name, extra, sets=()):
    sc = load_scenario(scenario_name)
    raw = dict(sc.raw)
    raw["obstacles"] = list(raw.get("obstacles", [])) + extra
    return load_scenario(raw, list(sets))


def test_k_slots_equal_all_obstacles_compiled_in():
    """On paper-workspace plus far spheres (at most 4 matter), 4 slots give the path of all
    obstacles compiled into the NLP to 0.1 mm, the README's resolution (D_o is kept within
    SLOT_TOLERANCE = 0.1 mm; measured: 30 um over the 12 s)."""
    rng = np.random.default_rng(1)
    extra = _far_spheres(6, rng)
    sets = ["duration=12", "controller.codegen=false"]  # the same NLP, no compile
    few = simulate(_with("paper-workspace", extra, sets + ["controller.obstacle_slots=4"]))
    every = simulate(_with("paper-workspace", extra, sets + ["controller.obstacle_slots=8"]))
    assert few.status == every.status == "completed"
    assert few.metrics["invalid_commands"] == every.metrics["invalid_commands"] == 0
    assert np.max(np.abs(few.log["ee_fine"] - every.log["ee_fine"])) < 1e-4
    assert few.metrics["min_clearance_m"] == pytest.approx(
        every.metrics["min_clearance_m"], abs=1e-4
    )


def test_a_moving_obstacle_is_never_omitted():
    """A sphere crossing the workspace among many static far ones enters the slots whenever it
    comes within the band on the applied plan, and no omitted obstacle is ever within it."""
    rng = np.random.default_rng(2)
    extra = _far_spheres(12, rng)
    # starts far behind the arm and drives through the links' sweep at 5 cm/s
    extra.append({"centre": [-0.6, 0.0, 0.3], "radius": 0.05, "velocity": [0.06, 0.0, 0.0]})
    sc = _with("paper-on-path", extra, ["duration=20", "controller.obstacle_slots=2"])
    ctrl = NmpcController(dict(sc.controller), config=sc.nmpc_config)
    seen, moving = [], len(sc.planner_obstacles) - 1

    original = ctrl.compute

    def compute(m):
        v = original(m)
        info = ctrl.last_info
        if info.success:
            need = ctrl._needed(info.extras["states"], *ctrl._problem_data(m)[2:])
            assert set(need) <= set(ctrl.last_slots)
            seen.append(moving in ctrl.last_slots)
        return v

    ctrl.compute = compute
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlotWarning)
        r = simulate(sc, ctrl)
    assert r.status == "completed" and len(seen) > 30 and r.metrics["invalid_commands"] == 0
    assert any(seen) and not all(seen)  # it entered the slots on its way, and was left out before


def test_more_obstacles_than_slots_recompile_with_a_warning():
    """When more obstacles can matter than slots, the controller says so and grows the slots."""
    extra = [{"centre": [0.41 + 0.03 * i, 0.08, 0.29], "radius": 0.02} for i in range(3)]
    sc = _with(
        "paper-workspace",
        extra,
        ["duration=2", "controller.obstacle_slots=1", "controller.codegen=false"],
    )
    ctrl = NmpcController(dict(sc.controller), config=sc.nmpc_config)
    with pytest.warns(SlotWarning, match="obstacle_slots"):
        simulate(sc, ctrl)
    assert ctrl.problem.n_obstacles > 1


def test_a_new_scene_reuses_the_compiled_problem():
    """Scenes with different numbers of obstacles and the same robot and horizon share the
    compiled NLP: the controller keeps its problem, and the library file is the same."""
    rng = np.random.default_rng(3)
    a = _with("paper-workspace", _far_spheres(3, rng), ["duration=1"])
    b = _with("paper-workspace", _far_spheres(40, rng), ["duration=1"])
    ctrl = NmpcController(dict(a.controller), config=a.nmpc_config)
    simulate(a, ctrl)
    first, lib = ctrl.problem, getattr(ctrl.problem.solver, "library", None)
    simulate(b, ctrl)
    assert ctrl.problem is first
    other = NmpcController(dict(b.controller), config=b.nmpc_config)
    simulate(b, other)
    assert getattr(other.problem.solver, "library", None) == lib


def test_a_start_inside_the_clearance_margin_moves_out_instead_of_failing():
    """Feasibility restoration: with the arm starting 15 mm from a sphere and a 30 mm hard
    clearance, the run completes without solver failures and never comes closer than it
    started (today's behaviour without it: an infeasible QP at every sample)."""
    sc = load_scenario("free", ["duration=8", "controller.min_clearance=0.03"])
    am = ArmModel()
    seg = am.capsule_points(sc.initial_joints)[1]  # the forearm's axis
    mid = 0.5 * (seg[0] + seg[1])
    normal = np.cross(seg[1] - seg[0], [0.0, 0.0, 1.0])
    normal /= np.linalg.norm(normal)
    r = 0.04
    centre = mid + normal * (am.capsule_radii[1] + r + 0.015)
    raw = dict(sc.raw)
    raw["obstacles"] = [{"centre": [float(x) for x in centre], "radius": r}]
    sc = load_scenario(
        raw, ["duration=8", "controller.min_clearance=0.03", "controller.codegen=false"]
    )  # the same NLP, no compile
    ctrl = NmpcController(dict(sc.controller), config=sc.nmpc_config)
    run = simulate(sc, ctrl)
    assert ctrl.restorations > 0  # the floor was lowered
    start = am.clearance_np(sc.initial_joints, centre, r)
    assert start == pytest.approx(0.015, abs=1e-6)
    assert run.status == "completed"
    assert run.metrics["solver_failures"] == 0 and run.metrics["invalid_commands"] == 0
    assert run.metrics["min_clearance_m"] >= start - 1e-4
    assert run.log["clearance"][-1] > 0.03 - 1e-3  # out of the margin by the end


@pytest.mark.parametrize("clearance", [None, 0.01])
def test_the_stage_for_the_occupied_slots_equals_the_full_stage_bit_for_bit(clearance, monkeypatch):
    """The condensed backend's stage variants (`stage_variants`): with the empty slots after
    the last occupied one left out of D_o, cost, gradient, Hessian, distances and their minimum
    are those of a stage built without variants, to the bit (CasADi's VM: the compiled code may
    contract a*b + c into one FMA differently in the two); the Jacobian rows of the occupied
    pairs too, the empty ones' rows are zero. The switch picks the variant by the last occupied
    slot (radius > 0), so an occupied slot after an empty one runs the full stage, and a moving
    obstacle that has drifted beyond any scene's coordinates is still occupied."""
    from dataclasses import replace

    import casadi as ca

    import mjnmpc.control.backends.condensed_build as condensed_build
    from mjnmpc.control.config import NmpcConfig
    from mjnmpc.control.problem import NmpcNlp
    from mjnmpc.control.slots import DUMMY_CENTRE, EMPTY_RADIUS, stage_variants

    am = ArmModel()
    cfg = replace(NmpcConfig(), min_clearance=clearance)
    k = 8
    build = condensed_build.CondensedBuild(NmpcNlp(am, cfg, k))
    assert build.stage_variants == stage_variants(k) == (2, 8)
    switch, cheap = build.stage_function()
    monkeypatch.setattr(condensed_build, "stage_variants", lambda n: (n,))
    plain = condensed_build.CondensedBuild(NmpcNlp(am, cfg, k))
    assert plain.stage_variants == (k,)
    full, full_cheap = plain.stage_function()  # built on its own, no switch
    r_sym = ca.MX.sym("r", k)
    index = ca.Function("index", [r_sym], [build.occupied(r_sym)])
    rng = np.random.default_rng(3)
    seen = set()
    for occupied in ([], [0], [0, 1], [1], [0, 1, 2], [0, 5], list(range(8))):
        for trial in range(20):
            q = rng.uniform(-2, 2, 4)
            oc = np.full((3, k), DUMMY_CENTRE)
            oc[:, occupied] = rng.uniform(-0.6, 0.6, (3, len(occupied)))
            if occupied and trial == 0:  # drifted far away, still an obstacle
                oc[:, occupied[-1]] = 3 * DUMMY_CENTRE
            r = np.full(k, EMPTY_RADIUS)
            r[occupied] = rng.uniform(0.02, 0.1, len(occupied))
            args = (q, rng.uniform(-0.5, 0.8, 3), oc, r, 10.0, 0.8)
            last = max(occupied, default=-1) + 1
            ind = int(index(r))
            assert ind == (0 if last <= 2 else 1)
            seen.add(ind)
            got, want = switch(ind, *args), full(*args)
            for i in (0, 1, 2, 3, 5):  # cost, gradient, Hessian, distances, their minimum
                assert np.array_equal(np.array(got[i]), np.array(want[i])), (occupied, i)
            jg, jw = np.array(got[4]), np.array(want[4])
            n_in = 3 * (2 if ind == 0 else k)
            assert np.array_equal(jg[:n_in], jw[:n_in])
            assert not jg[n_in:].any()
            if clearance:
                assert jw[: 3 * max(last, 1)].any()  # the occupied pairs' rows are not zero
            for a, b in zip(cheap(ind, *args), full_cheap(*args)):
                assert np.array_equal(np.array(a), np.array(b))
    assert seen == {0, 1}
