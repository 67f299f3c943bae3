"""The pass over the horizon, written once (`mjnmpc.control.problem.Horizon`): the moves held
after Nc (Eq. 9), and every backend's rollout of the same moves gives the same states, costs and
constraint rows (the flat NLP, the condensed SQP's trajectory and line-search functions, fatrop's
warm start)."""

import casadi as ca
import numpy as np
import pytest

from mjnmpc.control.backends.condensed_build import CondensedBuild
from mjnmpc.control.backends.fatrop import FatropBackend, available
from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.problem import Horizon, NmpcNlp, split_parameters
from mjnmpc.model import ArmModel


def test_rollout_holds_the_moves_after_nc():
    """Np = 6, Nc = 2: the steps use moves 0, 1, 1, 1, 1, 1 and carry the step's output on."""
    nlp = NmpcNlp(ArmModel(), NmpcConfig(Np=6, Nc=2), 1)
    hz = Horizon(nlp, split_parameters(ca.SX.sym("p", nlp.n_p), nlp.sizes))
    U = np.arange(8.0)
    out = list(hz.rollout([], U, lambda rec, u, j, c: [*rec, (j, c, tuple(u))]))
    assert [j for j, _ in out] == list(range(6))
    steps = out[-1][1]  # each step got the previous one's output
    assert [c for _, c, _ in steps] == [0, 1, 1, 1, 1, 1]
    assert steps[0][2] == (0.0, 1.0, 2.0, 3.0) and steps[-1][2] == (4.0, 5.0, 6.0, 7.0)


def _instance(nlp, rng):
    am, Np = nlp.model, nlp.config.Np
    q0 = am.inverse_kinematics([0.7, rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15)])
    x0 = np.r_[q0, rng.uniform(-0.05, 0.05, 4)]
    refs = am.fk(q0) + np.outer(np.arange(1, Np + 1), [0, 0.0125, 0])
    oc = np.tile(np.array([[0.45, 0.05, 0.3], [0.1, -0.1, 0.3]]), (Np, 1, 1))
    return nlp.parameters(x0, refs, oc, [0.05, 0.05], 10.0, 0.8), rng.uniform(-3, 3, nlp.n)


@pytest.mark.parametrize(
    "kw",
    [dict(Np=5, Nc=3), dict(Np=4, Nc=2, speed_weight=0.5, min_clearance=0.01)],
    ids=["paper-like", "speed-and-clearance"],
)
def test_every_backend_rolls_out_the_same_horizon(kw):
    """For the same moves: the flat NLP's predicted states, clearances and cost equal the
    condensed backend's trajectory function (CasADi's VM, no compile) to 1e-12 and its
    line-search cost and l1 violation the flat NLP's; fatrop's warm start holds the same
    states (x_j, with the last move v_j = u_{j-1})."""
    nlp = NmpcNlp(ArmModel(), NmpcConfig(**kw), 2)
    flat, predict = nlp.flat()
    fg_flat = ca.Function("fg", [flat["x"], flat["p"]], [flat["f"], flat["g"]])
    _, fg, traj = CondensedBuild(nlp).functions()
    rng = np.random.default_rng(5)
    for _ in range(2):
        p, u = _instance(nlp, rng)
        xs, cl, f = (np.asarray(v) for v in predict(u, p))
        xs2, cl2, f2 = (np.asarray(v) for v in traj(u, p))
        np.testing.assert_allclose(xs2, xs, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(cl2.ravel(), cl.ravel(), rtol=1e-12, atol=1e-12)
        assert f2.item() == pytest.approx(f.item(), rel=1e-12)
        f3, g = (np.asarray(v).ravel() for v in fg_flat(u, p))
        viol = np.sum(np.maximum(g - nlp.ubg, 0) + np.maximum(nlp.lbg - g, 0))
        fc, vc = (float(v) for v in fg(u, p))
        assert fc == pytest.approx(f3.item(), rel=1e-12)
        assert vc == pytest.approx(viol, rel=1e-9, abs=1e-12)
        if available():
            w = np.asarray(FatropBackend(nlp)._rollout(u, p)).ravel()
            nx, nq = nlp.nx, nlp.nq
            stride = nx + nq + nq  # s_k = (x_k, v_k), then u_k
            states = np.array([w[k * stride : k * stride + nx] for k in range(nlp.config.Np + 1)])
            np.testing.assert_allclose(states, xs, rtol=1e-12, atol=1e-12)
