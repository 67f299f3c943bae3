"""The SQP loop in C (csqp.c): its QP solver satisfies the KKT conditions and agrees with DAQP,
its eigenvalue projection equals numpy's, and the whole C loop reaches the Python loop's optimum."""

import ctypes

import daqp
import numpy as np
import pytest

from mjnmpc.control.backends.base import clip_eigenvalues
from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.solver import NmpcProblem
from mjnmpc.model import ArmModel
from mjnmpc.robot.geometry import capsule_clearance, joint_points_np

QP_OK, QP_NONCONVEX, QP_INFEASIBLE = 0, 1, 2


@pytest.fixture(scope="module")
def am():
    return ArmModel()


@pytest.fixture(scope="module")
def paper(am):
    pb = NmpcProblem(am, NmpcConfig(), 2)
    if pb.solver.loop != "c":
        pytest.skip("no C compiler: the C loop is not built")
    return pb


@pytest.fixture(scope="module")
def dll(paper):
    return paper.solver._c_sqp.dll


def _ptr(a):
    return ctypes.c_void_p(a.ctypes.data)


def _c_qp(dll, h, g, a, lo, hi):
    n, m = len(g), a.shape[0]
    h, g, lo, hi = (np.ascontiguousarray(x, dtype=float) for x in (h, g, lo, hi))
    jt = np.ascontiguousarray(a, dtype=float)  # row-major (m, n) = column-major J^T
    x, fval, lam = np.zeros(n), np.zeros(1), np.zeros(n + m)
    rc = dll.mjnmpc_qp(
        n, m, _ptr(h), _ptr(g), _ptr(jt), _ptr(lo), _ptr(hi), _ptr(x), _ptr(fval), _ptr(lam)
    )
    return rc, x, float(fval[0]), lam


def _random_qp(rng, degenerate=False):
    n = int(rng.integers(1, 13))
    m = int(rng.integers(0, 25))
    b = rng.normal(size=(n, n))
    h = b @ b.T + 10.0 ** rng.uniform(-6, 0) * np.eye(n)
    g = rng.normal(size=n) * 10
    a = rng.normal(size=(m, n))
    x_feasible = rng.uniform(-1, 1, n)  # keeps the constraints consistent
    c = np.vstack([np.eye(n), a])
    cx = c @ x_feasible
    lo = cx - rng.uniform(0.0, 2.0, n + m)
    hi = cx + rng.uniform(0.0, 2.0, n + m)
    lo[rng.random(n + m) < 0.2] = -np.inf
    hi[rng.random(n + m) < 0.2] = np.inf
    if degenerate and m >= 2:  # repeated rows, and equalities (lo = hi) through the feasible point
        a[-1] = a[0]
        lo[-1], hi[-1] = lo[n], hi[n]
        k = n + int(rng.integers(0, m - 1))
        lo[k] = hi[k] = cx[k]
    return h, g, a, lo, hi


@pytest.mark.parametrize(
    "degenerate", [False, True], ids=["general", "repeated-rows-and-equalities"]
)
def test_c_qp_satisfies_kkt_and_agrees_with_daqp(dll, degenerate):
    """300 random strictly convex QPs (n <= 12, up to 24 general constraints, some bounds
    infinite; then with a repeated row and an equality each): KKT conditions hold to 1e-7 and
    the optimal value equals DAQP's."""
    rng = np.random.default_rng(0)
    for _ in range(300):
        h, g, a, lo, hi = _random_qp(rng, degenerate)
        n, m = len(g), a.shape[0]
        rc, x, fval, lam = _c_qp(dll, h, g, a, lo, hi)
        assert rc == QP_OK
        c = np.vstack([np.eye(n), a])
        cx = c @ x
        scale = 1.0 + np.abs(g).max() + np.abs(h).max()
        assert np.all(cx >= lo - 1e-7) and np.all(cx <= hi + 1e-7)  # primal feasible
        assert np.abs(h @ x + g + c.T @ lam).max() <= 1e-7 * scale  # stationary
        assert np.all(np.abs(cx[lam > 0] - hi[lam > 0]) <= 1e-7)  # complementary
        assert np.all(np.abs(cx[lam < 0] - lo[lam < 0]) <= 1e-7)
        assert fval == pytest.approx(g @ x + 0.5 * x @ h @ x, rel=1e-9, abs=1e-12)
        xd, fd, flag, _ = daqp.solve(h, g, a, hi.copy(), lo.copy(), np.zeros(n + m, dtype=np.int32))
        assert flag == 1
        assert fval == pytest.approx(fd, rel=1e-6, abs=1e-8)


def test_c_qp_reports_infeasible_and_nonconvex(dll):
    h, g = np.eye(2), np.zeros(2)
    a = np.array([[1.0, 1.0], [1.0, 1.0]])
    lo = np.array([-1.0, -1.0, 1.0, -np.inf])
    hi = np.array([1.0, 1.0, np.inf, 0.0])  # x1 + x2 >= 1 and x1 + x2 <= 0
    assert _c_qp(dll, h, g, a, lo, hi)[0] == QP_INFEASIBLE
    assert _c_qp(dll, np.diag([1.0, -1e-3]), g, np.zeros((0, 2)), lo[:2], hi[:2])[0] == QP_NONCONVEX
    # a negative diagonal (the case an LDL pivot ratio min D / max H_kk once misjudged)
    assert _c_qp(dll, -np.eye(2), g, np.zeros((0, 2)), lo[:2], hi[:2])[0] == QP_NONCONVEX


def test_c_projection_equals_numpy(dll):
    rng = np.random.default_rng(1)
    for _ in range(100):
        n = int(rng.integers(1, 13))
        b = rng.normal(size=(n, n))
        h = np.ascontiguousarray(b + b.T)
        want = clip_eigenvalues(h, 1e-9)
        got = h.copy()
        assert dll.mjnmpc_project(n, _ptr(got), ctypes.c_double(1e-9)) == 0
        assert np.abs(got - want).max() <= 1e-11 * np.abs(h).max()
        assert np.linalg.eigvalsh(got).min() > 0


def _instances(am, rng, count, Np=5, near=False):
    out = []
    for _ in range(count):
        q0 = am.inverse_kinematics([0.7, rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15)])
        x0 = np.r_[q0, rng.uniform(-0.1, 0.1, 4)]
        refs = am.fk(q0) + np.outer(np.arange(1, Np + 1), [0, 0.0125, 0]) + rng.normal(0, 0.03, 3)
        if near:  # an obstacle 2-5 cm from the arm: the clearance term and constraint act
            pts = joint_points_np(am.arm, q0)
            while True:
                c = 0.5 * (pts[1] + pts[2]) + rng.normal(0.0, 0.08, 3)
                if 0.02 <= capsule_clearance(am.arm, pts, c, 0.04) <= 0.05:
                    break
        else:
            c = np.array([0.45, 0.05, 0.3])
        oc = np.tile(np.array([c, [0.1, -0.1, 0.3]]), (Np, 1, 1))
        out.append((x0, refs, oc))
    return out


@pytest.mark.parametrize(
    "cfg",
    [dict(), dict(min_clearance=0.01), dict(Nc=3, period=0.25)],
    ids=["paper", "clearance-constraint", "Nc3"],
)
def test_c_loop_reaches_the_python_loops_optimum(am, paper, cfg):
    """The C loop and the Python loop (DAQP) from the same starts: both succeed (or both find the
    QP infeasible), costs equal to the stopping tolerance, moves within 1 mV where they are well determined, the same iteration counts
    but for a few; the hard clearance constraint holds."""
    pb = paper if not cfg else NmpcProblem(am, NmpcConfig(**cfg), 2)
    assert pb.solver.loop == "c"
    py = NmpcProblem(am, NmpcConfig(**cfg), 2)
    py.solver.loop = "python"
    rng = np.random.default_rng(3)
    same_iters = total = solved = 0
    for x0, refs, oc in _instances(am, rng, 6, near=True) + _instances(am, rng, 4):
        for q, r in ((10.0, 0.8), (10.0, 0.0), (0.2, 5.0)):  # paper and fuzzy-like weights
            p = pb.parameters(x0, refs, oc, [0.04, 0.05], q, r)
            for u0 in (np.zeros((pb.config.Nc, 4)), rng.uniform(-10, 10, (pb.config.Nc, 4))):
                a, b = pb.solve(p, u0), py.solve(p, u0)
                # a start inside the hard clearance can make the linearised constraints
                # infeasible: then both must say so
                assert a.found == b.found, (a.status, b.status)
                total += 1
                if not a.found:
                    continue
                solved += 1
                # both stop once the QP's predicted decrease is below tol (1 + |f|), tol = 1e-6
                assert abs(a.cost - b.cost) <= 2e-6 * (1.0 + abs(b.cost))
                if r > 0 and pb.config.Nc == 1:
                    # with R = 0 the redundant direction is flat, and with Nc = 3 whole move
                    # combinations are (equal costs to 1e-7, moves volts apart): compare moves
                    # only where the optimum is well determined
                    assert np.abs(a.u - b.u).max() <= 1e-3
                if pb.config.min_clearance:
                    assert a.clearance.min() >= pb.config.min_clearance - 1e-6
                same_iters += a.iterations == b.iterations
    assert solved >= 0.6 * total and same_iters >= 0.9 * solved


def test_python_loop_without_compiled_code(am):
    """Without generated C (CasADi's VM) the solver falls back to the Python loop."""
    pb = NmpcProblem(am, NmpcConfig(codegen=False), 2)
    assert pb.solver.loop == "python" and not pb.solver.compiled


def test_c_loop_beyond_small_reaches_the_python_loops_optimum(am):
    """Nc = 4 (16 variables > SMALL): the stage layout (per-stage projected Hessians condensed in
    csqp.c, the step-Jacobian sensitivities) runs in C too, and from the same starts it reaches
    the Python loop's (DAQP's) optimum: same success, costs equal to the stopping tolerance."""
    from mjnmpc.control.backends.condensed import C_LOOP_MAXN, SMALL

    cfg = NmpcConfig(Nc=4)
    pb = NmpcProblem(am, cfg, 2)
    assert SMALL < pb.solver.n <= C_LOOP_MAXN and not pb.solver.small
    if not pb.solver.compiled:
        pytest.skip("no C compiler")
    assert pb.solver.loop == "c"
    assert pb.solver._c_sqp.dll.mjnmpc_maxn() == pb.solver.n  # work arrays sized for this n
    rng = np.random.default_rng(5)
    solved = 0
    for x0, refs, oc in _instances(am, rng, 4, near=True) + _instances(am, rng, 2):
        p = pb.parameters(x0, refs, oc, [0.04, 0.05], 10.0, 0.8)
        u0 = rng.uniform(-3, 3, (4, 4))
        pb.solver.loop = "c"
        a = pb.solve(p, u0)
        pb.solver.loop = "python"
        b = pb.solve(p, u0)
        assert a.found == b.found, (a.status, b.status)
        if a.found:
            solved += 1
            assert abs(a.cost - b.cost) <= 2e-6 * (1.0 + abs(b.cost))
    pb.solver.loop = "c"
    assert solved >= 5


@pytest.mark.parametrize("nc", [1, 5])
@pytest.mark.parametrize("clearance", [None, 0.02])
def test_the_line_search_function_measures_what_the_derivative_evaluation_does(am, nc, clearance):
    """nmpc_fg (the line search's cost and l1 violation) equals nmpc_eval's at the same point,
    to the bit in CasADi's VM, and both equal the flat NLP's (IPOPT's) cost and violation: the
    loops accept a full step on either (a step after a rejected one is tested on nmpc_fg
    first), so they must measure the same thing. Two spheres in 8 slots, a clearance floor that
    differs per step (the restoration's), points around the hold and far from it."""
    from dataclasses import replace

    from mjnmpc.control.backends.condensed import CondensedSqp
    from mjnmpc.control.problem import NmpcNlp
    from mjnmpc.control.slots import DUMMY_CENTRE, EMPTY_RADIUS

    cfg = replace(NmpcConfig(), Nc=nc, min_clearance=clearance)
    nlp = NmpcNlp(am, cfg, 8)
    solver = CondensedSqp(nlp, compile=False)
    flat, _ = nlp.flat()
    import casadi as ca

    flat_fg = ca.Function("flat", [flat["x"], flat["p"]], [flat["f"], flat["g"]])
    rng = np.random.default_rng(7)
    violated = 0
    for _ in range(12):
        centres = np.full((cfg.Np, 8, 3), DUMMY_CENTRE)
        centres[:, :2] = rng.uniform(-0.5, 0.7, (1, 2, 3))
        radii = np.full(8, EMPTY_RADIUS)
        radii[:2] = 0.05
        floor = rng.uniform(0.0, 1.0, cfg.Np)  # up to 1 m: most draws violate it somewhere
        x0 = np.concatenate([rng.uniform(-1.5, 1.5, 4), rng.uniform(-0.2, 0.2, 4)])
        p = nlp.parameters(
            x0, rng.uniform(-0.3, 0.8, (cfg.Np, 3)), centres, radii, 10.0, 0.8, floor
        )
        solver._set_parameters(p)
        u = rng.uniform(-20, 20, solver.n)
        ev = solver._call("eval", u, None, 0)
        f, viol = solver._call("fg", u)
        assert f[0] == ev[0][0] and viol[0] == ev[2][0]
        ff, gg = (np.asarray(a).ravel() for a in flat_fg(u, p))
        flat_viol = np.sum(np.maximum(gg - nlp.ubg, 0) + np.maximum(nlp.lbg - gg, 0))
        assert f[0] == pytest.approx(ff[0], rel=1e-12)
        assert viol[0] == pytest.approx(flat_viol, rel=1e-10, abs=1e-12)
        violated += flat_viol > 0
    if clearance:  # the points do violate the floor (the paper's motors cannot reach Eq. 14)
        assert violated >= 6


@pytest.mark.parametrize("substeps", [1, 3])
def test_chained_rk4_jacobians_equal_the_expanded_steps(am, substeps):
    """The stage layout's step Jacobians by the chain rule through RK4's stages
    (`CondensedBuild.rk4_ab_chained`) equal forward mode through the expanded step: x+ to the
    bit (the fg step's value) and A = dx+/dx, B = dx+/dv to 1e-12 of their scale, over states
    and voltages across the bounds; and they are chosen, being shorter, for the paper's arm."""
    import casadi as ca

    from mjnmpc.control.backends.condensed_build import CondensedBuild
    from mjnmpc.control.problem import NmpcNlp

    cfg = NmpcConfig(Nc=5, substeps=substeps)
    build = CondensedBuild(NmpcNlp(am, cfg, 2))
    step_b, step_ab = build.rk4_ab_chained(am)
    x, v = ca.SX.sym("x", 8), ca.SX.sym("v", 4)
    xn = am.step_fn("rk4", cfg.period, substeps)(x, v)
    ref = ca.Function("ref", [x, v], [xn, ca.jacobian(xn, x), ca.jacobian(xn, v)])
    kind, chosen = build.step_functions()
    assert kind == "ab" and chosen.n_instructions() == step_ab.n_instructions()
    assert step_ab.n_instructions() < ref.n_instructions()
    rng = np.random.default_rng(11)
    for _ in range(20):
        xx = np.concatenate([rng.uniform(-2.5, 2.5, 4), rng.uniform(-3, 3, 4)])
        vv = rng.uniform(-24, 24, 4)
        want = [np.asarray(a) for a in ref(xx, vv)]
        got = [np.asarray(a) for a in step_ab(xx, vv)]
        got_b = [np.asarray(a) for a in step_b(xx, vv)]
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got_b[0], want[0])
        for g, w in ((got[1], want[1]), (got[2], want[2]), (got_b[1], want[2])):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-12 * max(1.0, np.abs(w).max()))


def test_the_stage_layouts_backtracking_stops_at_the_shortest_step(am):
    """With the interpolating backtracking a trial step can shrink tenfold a time; it never goes
    below `MIN_STEP_LENGTH` (halving's 30th trial, 2^-30), where a step would pass Armijo's test
    on rounding alone: against a merit that never decreases, every trial is at least that long
    and the search gives up (None) before its 30 trials."""
    from mjnmpc.control.backends.condensed import MIN_STEP_LENGTH

    pb = NmpcProblem(am, NmpcConfig(Nc=4, codegen=False), 2)
    solver = pb.solver
    assert not solver.small
    rng = np.random.default_rng(2)
    u = rng.uniform(-3, 3, solver.n)
    d = rng.uniform(-1, 1, solver.n)  # small: no trial reaches a bound
    merit, slope = 1.0, -1e-3
    trials: list[float] = []

    def merit_above(ut, mu):
        trials.append(float(np.max(np.abs(ut - u)) / np.max(np.abs(d))))
        return merit + 1.0  # never below the current merit

    solver._fg_merit = merit_above
    assert solver._backtrack(u, d, 10.0, merit, slope, merit + 1.0) is None
    assert 1 < len(trials) < 30
    assert min(trials) >= MIN_STEP_LENGTH * (1 - 1e-9)
    assert min(trials) < 1e-8  # it did shrink faster than halving would in as many trials
