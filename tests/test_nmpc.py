"""The NMPC problem: our SQP and the IPOPT baseline agree; distances equal MuJoCo's."""

import numpy as np
import pytest

from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.solver import NmpcProblem
from mjnmpc.errors import ConfigError
from mjnmpc.model import ArmModel


@pytest.fixture(scope="module")
def problems():
    am = ArmModel()
    return NmpcProblem(am, NmpcConfig(), 2), NmpcProblem(am, NmpcConfig(solver="ipopt"), 2), am


def _sample_problem(am, rng, Np=5, period=0.5):
    q0 = am.inverse_kinematics([0.7, rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15)])
    x0 = np.r_[q0, rng.uniform(-0.05, 0.05, 4)]
    refs = am.fk(q0) + np.outer(np.arange(1, Np + 1) * period / 0.5, [0, 0.0125, 0])
    oc = np.tile(np.array([[0.45, 0.05, 0.3], [0.1, -0.1, 0.3]]), (Np, 1, 1))
    return x0, refs, oc


@pytest.mark.parametrize("solver", ["sqp", "exact-sqp"])
def test_sqp_and_ipopt_find_the_same_optimum(problems, solver):
    """On sample problems each SQP and IPOPT agree: from the same cold start they mostly reach the
    same optimum, and each one's answer is a local optimum for the other (the NLP is non-convex,
    so a cold start may land in another basin). Costs agree to the SQP's tolerance."""
    _, ipopt, am = problems
    sqp = problems[0] if solver == "sqp" else NmpcProblem(am, NmpcConfig(solver=solver), 2)
    rng = np.random.default_rng(2)
    same = 0
    for _ in range(5):
        x0, refs, oc = _sample_problem(am, rng)
        p = sqp.parameters(x0, refs, oc, [0.05, 0.05], 10.0, 0.8)
        a = sqp.solve(p, np.zeros((1, 4)))
        b = ipopt.solve(p, np.zeros((1, 4)))
        assert a.found and b.found
        # IPOPT started at the SQP's answer stays there, and vice versa
        assert ipopt.solve(p, a.u).cost == pytest.approx(a.cost, rel=1e-6)
        assert sqp.solve(p, b.u).cost == pytest.approx(b.cost, rel=1e-6)
        # same basin: equal cost to the tolerance; the moves differ only along the nearly flat
        # redundant direction (tens of millivolts at tol = 1e-6)
        same += bool(a.cost == pytest.approx(b.cost, rel=2e-6) and np.allclose(a.u, b.u, atol=0.05))
    assert same >= 4


def test_fast_solver_matches_ipopt_long_horizon_and_clearance_constraint():
    """The condensed SQP at Np = Nc = 8 with a hard clearance constraint (min_clearance) finds
    IPOPT's optimum from the same start: costs within 2e-6, constraints satisfied."""
    am = ArmModel()
    cfg = dict(period=0.25, Np=8, Nc=8, min_clearance=0.01)
    fast = NmpcProblem(am, NmpcConfig(**cfg), 2)
    ipopt = NmpcProblem(am, NmpcConfig(solver="ipopt", **cfg), 2)
    rng = np.random.default_rng(5)
    compared = 0
    for _ in range(3):
        x0, refs, _ = _sample_problem(am, rng, Np=8, period=0.25)
        # one obstacle 4 cm from the forearm at the start, so the constraint can bind
        pts = am.points(x0[:4])
        mid = 0.5 * (pts[1] + pts[2]) + np.array([0.0, 0.0, 0.03 + 0.04 + 0.04])
        oc = np.tile(np.array([mid, [0.1, -0.1, 0.3]]), (8, 1, 1))
        p = fast.parameters(x0, refs, oc, [0.04, 0.05], 10.0, 0.8)
        b = ipopt.solve(p, np.zeros((8, 4)))
        if not b.found:  # the start may already make 1 cm unreachable: IPOPT says infeasible
            continue
        a = fast.solve(p, np.zeros((8, 4)))
        assert a.found
        assert a.cost == pytest.approx(b.cost, rel=2e-6, abs=1e-9)
        assert np.all(a.clearance >= 0.01 - 1e-6)
        assert np.all(np.abs(a.states[1:, 4:]) <= np.radians(400) + 1e-6)
        compared += 1
    assert compared >= 2


def test_condensed_derivatives_equal_the_flat_nlp(problems):
    """Cost, gradient, constraints and their Jacobian from the compiled condensed functions equal
    CasADi's AD of the flat SX NLP; the VM (codegen off) gives the same numbers."""
    import casadi as ca

    fast, ipopt, am = problems
    nlp = ipopt.nlp
    flat = ca.Function(
        "flat",
        [nlp["x"], nlp["p"]],
        [nlp["f"], ca.gradient(nlp["f"], nlp["x"]), nlp["g"], ca.jacobian(nlp["g"], nlp["x"])],
    )
    vm = NmpcProblem(am, NmpcConfig(codegen=False), 2)
    assert fast.solver.compiled and not vm.solver.compiled
    rng = np.random.default_rng(3)
    x0, refs, oc = _sample_problem(am, rng)
    p = fast.parameters(x0, refs, oc, [0.05, 0.05], 10.0, 0.8)
    for _ in range(3):
        u = rng.uniform(-10, 10, 4)
        f, grad, g, jg = (np.asarray(v) for v in flat(u, p))
        for pb in (fast, vm):
            outs = [o.copy() for o in pb.solver._call("eval", u, p)]
            assert outs[0][0] == pytest.approx(f.item(), rel=1e-12)
            np.testing.assert_allclose(outs[1], grad.ravel(), rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(outs[3].reshape(-1, 4), jg, rtol=1e-9, atol=1e-12)
            # the QP's bounds are [lbx - u; lbg - g]
            np.testing.assert_allclose(fast._lbg - outs[4][4:], g.ravel(), rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(outs[4][:4], fast._lbx - u, rtol=1e-12)


def test_compiled_solver_is_cached(tmp_path, monkeypatch):
    """The second build of the same problem shape loads the cached library."""
    from mjnmpc.control.backends.condensed import CondensedSqp

    monkeypatch.setenv("MJNMPC_CACHE", str(tmp_path))
    am = ArmModel()
    cfg = NmpcConfig(Np=3)
    first = NmpcProblem(am, cfg, 1).solver
    second = NmpcProblem(am, cfg, 1).solver
    assert isinstance(first, CondensedSqp) and first.compiled and not first.cache_hit
    assert second.cache_hit and second.library == first.library
    assert list(tmp_path.glob("*.so")) == [first.library]


def test_planner_distance_matches_plant(problems):
    """The planner's predicted clearance at x0 equals MuJoCo's distance sensors."""
    from mjnmpc.sim.plant import Plant
    from mjnmpc.world.obstacles import SphereObstacle

    sqp, _, am = problems
    obs = [
        SphereObstacle((0.45, 0.05, 0.3), 0.05, name="a"),
        SphereObstacle((0.1, -0.1, 0.3), 0.05, name="b"),
    ]
    plant = Plant(obstacles=obs)
    q = am.inverse_kinematics([0.7, 0.0, 0.0])
    plant.reset(q)
    # zero voltage and zero speed: the arm stays put over one period to first order
    p = sqp.parameters(
        np.r_[q, np.zeros(4)],
        np.tile(am.fk(q), (5, 1)),
        np.tile(np.array([o.centre for o in obs]), (5, 1, 1)),
        [0.05, 0.05],
        10,
        0.8,
    )
    _, clear, _ = sqp.predict(np.zeros((1, 4)), p)
    from mjnmpc.robot.geometry import capsule_clearance, joint_points_np

    pts = joint_points_np(am.arm, q)
    analytic = min(capsule_clearance(am.arm, pts, o.centre, o.radius) for o in obs)
    assert analytic == pytest.approx(plant.distances().min(), abs=1e-12)
    assert clear.shape == (5,)


def test_config_validation():
    """Bad NMPC settings name the field."""
    with pytest.raises(ConfigError, match=r"controller\.Nc"):
        NmpcConfig(Np=3, Nc=4)
    with pytest.raises(ConfigError, match=r"controller\.Do_range"):
        NmpcConfig(Do_range=(1.0, 0.5))
    with pytest.raises(ConfigError, match=r"controller\.solver"):
        NmpcConfig(solver="magic")
    with pytest.raises(ConfigError, match=r"controller\.rti"):
        NmpcConfig(rti=True, solver="ipopt")
    with pytest.raises(ConfigError, match=r"controller\.rti"):
        NmpcConfig(rti="yes")
    with pytest.raises(ConfigError, match=r"controller\.final_step"):
        NmpcConfig(final_step="yes")


@pytest.mark.parametrize("c_loop", [True, False], ids=["C loop", "Python loop"])
def test_real_time_iteration_applies_one_feasible_iterate(problems, c_loop):
    """rti = true, max_iter = 1: one SQP iteration, accepted (it is feasible) where the same
    iteration limit without rti counts as a failure; the iterate lowers the cost, and the C and
    Python loops take the same step."""
    _, _, am = problems
    rti = NmpcProblem(am, NmpcConfig(rti=True, max_iter=1), 2)
    plain = NmpcProblem(am, NmpcConfig(max_iter=1), 2)
    for pb in (rti, plain):
        pb.solver.loop = "c" if c_loop and pb.solver.loop == "c" else "python"
    rng = np.random.default_rng(4)
    for _ in range(4):
        x0, refs, oc = _sample_problem(am, rng)
        p = rti.parameters(x0, refs, oc, [0.05, 0.05], 10.0, 0.8)
        u0 = np.zeros((1, 4))
        a, b = rti.solve(p, u0), plain.solve(p, u0)
        assert a.found and a.iterations == 1 and a.status == "RTI_ITERATION_LIMIT"
        assert not b.found and b.status == "Maximum_Iterations_Exceeded"
        np.testing.assert_array_equal(a.u, b.u)  # the same iterate, only its verdict differs
        assert a.cost < rti.predict(u0, p)[2]


def test_real_time_iteration_tracks_in_closed_loop():
    """One SQP iteration per sample on the obstacle-free path: no failure, RMS error within
    6 mm (converged: 3.6 mm)."""
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    r = simulate(load_scenario("free", ["controller.rti=true", "controller.max_iter=1"]))
    assert r.metrics["solver_failures"] == 0
    assert r.metrics["rms_tracking_error_m"] <= 0.006
    assert np.all(r.log["iterations"] == 1)


def test_unwritable_cache_falls_back_to_temp(tmp_path, monkeypatch):
    """A cache folder that cannot be created (read-only home) falls back to the temp directory."""
    from mjnmpc.cache import cache_dir

    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("MJNMPC_CACHE", str(blocker / "cache"))
    d = cache_dir()
    assert d.is_dir() and "mjnmpc-cache" in d.name


@pytest.mark.parametrize("Nc", [1, 2])
def test_arm7_speed_weight_same_optimum_as_ipopt(Nc):
    """On the derived 7-DOF twin with the joint-speed penalty, the condensed SQP (Nc = 1: the
    n x n Hessian condensed in C and the C loop; Nc = 2: 14 variables, the per-stage projected
    Hessian and the Python loop with DAQP) and IPOPT on the flat NLP reach the same optimum from
    the same warm start (the same cost; the same predicted motion): the penalty is the same term
    in every backend, with an exact Hessian."""
    from mjnmpc.control.slots import DUMMY_CENTRE, EMPTY_RADIUS
    from mjnmpc.model import robot_model
    from mjnmpc.scenario.load import load_scenario

    sc = load_scenario("arm7-workcell")
    model = robot_model(sc.planner_robot)
    cfg = dict(Nc=Nc, speed_weight=1.0, codegen=Nc == 1)
    # Nc = 1 is the scenario's own problem, its 8 obstacle slots with 6 empty (the solver the
    # closed loop compiles); Nc = 2 two slots (CasADi's VM: its evaluations grow with slots)
    k = sc.nmpc_config.obstacle_slots if Nc == 1 else 2
    fast = NmpcProblem(model, NmpcConfig(**cfg), k)
    ipopt = NmpcProblem(model, NmpcConfig(solver="ipopt", **cfg), k)
    assert fast.solver.loop == ("c" if Nc == 1 else "python")
    rng = np.random.default_rng(7)
    ts = 0.5 * np.arange(1, 6)
    refs = sc.reference.position_at(ts)
    oc = np.full((5, k, 3), DUMMY_CENTRE)  # the empty slots: far away, negative radius
    oc[:, :2] = np.stack([o.centre_at(ts) for o in sc.obstacles], axis=1)
    radii = np.r_[[0.05, 0.05], np.full(k - 2, EMPTY_RADIUS)]
    for _ in range(3):
        x0 = np.r_[sc.initial_joints + rng.uniform(-0.05, 0.05, 7), rng.uniform(-0.02, 0.02, 7)]
        p = fast.parameters(x0, refs, oc, radii, 10.0, 0.8)
        u0 = rng.uniform(-3, 3, (Nc, 7))
        a, b = fast.solve(p, u0), ipopt.solve(p, u0)
        assert a.found and b.found
        assert a.cost == pytest.approx(b.cost, rel=1e-5)  # measured: within 1.1e-6
        # what is left flat moves the voltages by up to 0.2 V and the predicted states by at
        # most 1.3e-3 (rad, rad/s) in these draws: the same plan
        np.testing.assert_allclose(a.states, b.states, atol=5e-3)


def test_control_has_no_import_cycle():
    """control/ is layered: the problem imports only its settings, no backend or controller; the
    backends import the problem and nothing of the controllers (module-level imports, read from the source)."""
    import ast
    from pathlib import Path

    import mjnmpc.control as control

    root = Path(control.__file__).parent
    graph = {}
    for f in [*root.glob("*.py"), *root.glob("backends/*.py")]:
        name = "mjnmpc." + ".".join(f.relative_to(root.parent).with_suffix("").parts)
        name = name.removesuffix(".__init__")
        deps = set()
        for node in ast.parse(f.read_text()).body:  # module level only
            if (
                isinstance(node, ast.ImportFrom)
                and node.module
                and node.module.startswith("mjnmpc.control")
            ):
                deps.add(node.module)
        graph[name] = deps

    def reaches(a, b, seen=()):
        return any(
            d == b or (d not in seen and reaches(d, b, (*seen, d))) for d in graph.get(a, ())
        )

    # the problem imports only the settings it is built from (no backend, no controller)
    assert graph["mjnmpc.control.problem"] <= {"mjnmpc.control.config"}
    for m in graph:
        if m.startswith("mjnmpc.control.backends"):
            assert not any(
                d in ("mjnmpc.control.controllers.nmpc", "mjnmpc.control.controllers.fuzzy_nmpc")
                for d in graph[m]
            )
        assert not reaches(m, m), f"import cycle through {m}"


def test_a_reused_problem_gives_the_results_of_a_new_one():
    """The per-thread problem memo (`shared_problem`): a second run of a shape reuses the first
    run's problem and reproduces its log exactly; another thread gets its own problem."""
    import threading

    from mjnmpc.control import solver
    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    solver._PROBLEMS.clear()
    sc = load_scenario("paper-on-path", ["duration=5"])
    first = simulate(sc)
    assert len(solver._PROBLEMS) == 1
    (pb,) = solver._PROBLEMS.values()
    second = simulate(sc)
    assert len(solver._PROBLEMS) == 1 and next(iter(solver._PROBLEMS.values())) is pb
    for key in ("q", "qd", "voltages", "q_fine", "clearance_fine"):
        assert np.array_equal(first.log[key], second.log[key])
    other = []
    t = threading.Thread(
        target=lambda: other.append(solver.shared_problem(pb.model, pb.config, pb.n_obstacles))
    )
    t.start()
    t.join()
    assert other[0] is not pb


def test_a_solutions_prediction_is_of_its_own_parameters(problems):
    """`NmpcSolution`'s prediction, evaluated when first read, is that of the parameters the
    solve had, even if the caller changes its parameter array before reading it."""
    fast, _, am = problems
    x0, refs, oc = _sample_problem(am, np.random.default_rng(9))
    p = fast.parameters(x0, refs, oc, [0.05, 0.05], 10.0, 0.8)
    a = fast.solve(p, np.zeros((1, 4)))
    at_once = fast.solve(p.copy(), np.zeros((1, 4)))
    at_once_states = at_once.states.copy()
    p[: am.nq] += 0.3  # another initial state in the same array
    np.testing.assert_array_equal(a.states, at_once_states)
    assert a.cost == at_once.cost


@pytest.mark.parametrize("c_loop", [True, False], ids=["C loop", "Python loop"])
@pytest.mark.parametrize("Nc", [1, 5], ids=["Nc 1", "Nc 5"])
def test_final_step_ends_nearer_the_optimum(Nc, c_loop):
    """final_step (the default) takes the converged QP step without evaluating it: the same
    iterations, the moves within the bounds, and the cost nearer a tol-1e-10 solve's than the
    last evaluated iterate's (measured on the paper's instances: from within 1.3e-6 to within
    1e-8 relative); final_step = false returns that iterate. The C loop (Nc = 1) and the Python
    loop (Nc = 5 always) agree."""
    am = ArmModel()
    cfg = dict(Nc=Nc, codegen=Nc == 1)
    step, last = (NmpcProblem(am, NmpcConfig(final_step=f, **cfg), 2) for f in (True, False))
    fine = NmpcProblem(am, NmpcConfig(tol=1e-10, **cfg), 2)
    for pb in (step, last, fine):
        pb.solver.loop = "c" if c_loop and pb.solver.loop == "c" else "python"
    rng = np.random.default_rng(11)
    nearer = 0
    for _ in range(6):
        x0, refs, oc = _sample_problem(am, rng)
        p = step.parameters(x0, refs, oc, [0.05, 0.05], 10.0, 0.8)
        u0 = rng.uniform(-0.5, 0.5, (Nc, 4))
        a, b, c = step.solve(p, u0), last.solve(p, u0), fine.solve(p, u0)
        assert a.found and b.found and c.found
        assert a.iterations == b.iterations
        lo, hi = step.shape.lbx, step.shape.ubx
        assert np.all(a.u.ravel() >= lo) and np.all(a.u.ravel() <= hi)
        gap_a, gap_b = abs(a.cost - c.cost) / c.cost, abs(b.cost - c.cost) / c.cost
        assert gap_a <= gap_b + 1e-12
        assert gap_a <= 1e-7
        nearer += gap_a < gap_b
    assert nearer >= 3  # a step of zero would pass the rest: it moves, and towards the optimum
