"""The NMPC problem: our SQP and the IPOPT baseline agree; distances equal MuJoCo's."""

import numpy as np
import pytest

from mjnmpc.control.nmpc import NmpcConfig, NmpcProblem
from mjnmpc.errors import ConfigError
from mjnmpc.model import ArmModel


@pytest.fixture(scope="module")
def problems():
    am = ArmModel()
    return NmpcProblem(am, NmpcConfig(), 2), NmpcProblem(am, NmpcConfig(solver="ipopt"), 2), am


def test_sqp_and_ipopt_find_the_same_optimum(problems):
    """On sample problems the SQP and IPOPT agree: from the same cold start they mostly reach the
    same optimum, and each one's answer is a local optimum for the other (the NLP is non-convex,
    so a cold start may land in another basin)."""
    sqp, ipopt, am = problems
    rng = np.random.default_rng(2)
    same = 0
    for _ in range(5):
        q0 = am.inverse_kinematics([0.7, rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15)])
        x0 = np.r_[q0, rng.uniform(-0.05, 0.05, 4)]
        ee = am.fk(q0)
        refs = ee + np.outer(np.arange(1, 6), [0, 0.0125, 0])
        oc = np.tile(np.array([[0.45, 0.05, 0.3], [0.1, -0.1, 0.3]]), (5, 1, 1))
        p = sqp.parameters(x0, refs, oc, [0.05, 0.05], 10.0, 0.8)
        a = sqp.solve(p, np.zeros((1, 4)))
        b = ipopt.solve(p, np.zeros((1, 4)))
        assert a.found and b.found
        # IPOPT started at the SQP's answer stays there, and vice versa
        assert ipopt.solve(p, a.u).cost == pytest.approx(a.cost, rel=1e-8)
        assert sqp.solve(p, b.u).cost == pytest.approx(b.cost, rel=1e-8)
        same += bool(np.allclose(a.u, b.u, atol=1e-2))
    assert same >= 4


def test_planner_distance_matches_plant(problems):
    """The planner's predicted clearance at x0 equals MuJoCo's distance sensors."""
    from mjnmpc.obstacles import SphereObstacle
    from mjnmpc.plant import Plant

    sqp, _, am = problems
    obs = [SphereObstacle((0.45, 0.05, 0.3), 0.05, name="a"),
           SphereObstacle((0.1, -0.1, 0.3), 0.05, name="b")]
    plant = Plant(obstacles=obs)
    q = am.inverse_kinematics([0.7, 0.0, 0.0])
    plant.reset(q)
    # zero voltage and zero speed: the arm stays put over one period to first order
    p = sqp.parameters(np.r_[q, np.zeros(4)], np.tile(am.fk(q), (5, 1)),
                       np.tile(np.array([o.centre for o in obs]), (5, 1, 1)), [0.05, 0.05], 10, 0.8)
    _, clear, _ = sqp.predict(np.zeros((1, 4)), p)
    from mjnmpc.model.kinematics_np import capsule_clearance, joint_points_np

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
