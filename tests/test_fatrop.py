"""The fatrop baseline (multiple shooting, CasADi's fatrop plugin) solves the same NLP as the
condensed SQP: from the same warm starts it reaches the same optimum on paper-like instances."""

import numpy as np
import pytest

from mjnmpc.control.backends.fatrop import available
from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.solver import NmpcProblem
from mjnmpc.model import ArmModel

pytestmark = pytest.mark.skipif(not available(), reason="CasADi without the fatrop plugin")


@pytest.mark.parametrize("Nc", [1, 4])
def test_fatrop_reaches_the_condensed_sqps_optimum(Nc):
    """Np = 5, two obstacles, paper weights; Nc = 1 and Nc = 4 (the held moves of Eq. 9 as the
    carried last move). The NLP is non-convex: from a zero start the two can reach different
    local optima, so fatrop (tol 1e-8) starts from the SQP's solution (tol 1e-6) and must
    stay at it -- the same cost to 1e-6 (relative) -- i.e. the SQP's optimum is a KKT point of
    fatrop's multiple-shooting NLP too, and fatrop's cost is the shared predictor's. (The two
    shapes are those test_csqp compiles already: no compile of its own.)"""
    am = ArmModel()
    cfg = NmpcConfig(Nc=Nc)
    ours = NmpcProblem(am, cfg, 2)
    fat = NmpcProblem(am, NmpcConfig(Nc=Nc, tol=1e-8, max_iter=3000), 2, solver="fatrop")
    rng = np.random.default_rng(11)
    for _ in range(2):
        q0 = am.inverse_kinematics([0.7, rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15)])
        x0 = np.r_[q0, rng.uniform(-0.1, 0.1, 4)]
        refs = am.fk(q0) + np.outer(np.arange(1, 6), [0, 0.0125, 0]) + rng.normal(0, 0.03, 3)
        oc = np.tile(np.array([[0.45, 0.05, 0.3], [0.1, -0.1, 0.3]]), (5, 1, 1))
        p = ours.parameters(x0, refs, oc, [0.05, 0.05], 10.0, 0.8)
        u0 = np.zeros((Nc, 4))
        a = ours.solve(p, u0)
        b = fat.solve(p, a.u)
        assert a.found and b.found, (a.status, b.status)
        assert a.cost == pytest.approx(b.cost, rel=1e-6)
        assert b.u.shape == a.u.shape
        # fatrop's solution, rolled out by the shared predictor, has the cost it reports
        assert ours.predict(b.u, p)[2] == pytest.approx(b.cost, rel=1e-9)
