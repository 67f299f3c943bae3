"""Joint limits in the planner (#24 item 7) for an arm whose commands do not bound its joints
(a motor-driven MJCF arm): a soft penalty keeps the predicted joints a margin inside their
ranges; without it the same run drives a joint into its stop."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import mjnmpc
from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.problem import limit_stage

MODELS = Path(__file__).resolve().parents[1] / "models"
WRIST = '<joint name="wrist_joint" class="motor_1to10"/>'


@pytest.fixture(scope="module")
def limited_arm(tmp_path_factory) -> Path:
    """The paper's arm as an MJCF file with a range on the wrist, [-0.3, 0.3] rad, that the
    `free` rectangle's unconstrained plan leaves (its wrist reaches 0.30 rad by t = 20 s)."""
    xml = (MODELS / "arm4dof.xml").read_text()
    assert WRIST in xml
    path = tmp_path_factory.mktemp("limited") / "arm4dof.xml"
    path.write_text(xml.replace(WRIST, WRIST[:-2] + ' range="-0.3 0.3"/>'))
    return path


def _run(xml: Path, weight: float):
    # the solver in CasADi's VM: the penalty is under test, and its shapes no other test needs
    sets = {
        "robot": {"mjcf": str(xml)},
        "controller.joint_limit_weight": weight,
        "controller.codegen": False,
        "duration": 20.0,
    }
    return mjnmpc.run(mjnmpc.load_scenario("free", sets))


def test_soft_limits_keep_a_motor_arm_inside_its_ranges(limited_arm):
    with_limits, without = _run(limited_arm, 1e3), _run(limited_arm, 0.0)
    assert without.metrics.joint_limit_steps > 0  # the obstacle-free plan runs into the stop
    assert with_limits.metrics.joint_limit_steps == 0
    wrist = with_limits.log.q[:, 3]
    assert wrist.max() < 0.3 - 0.03 and wrist.min() > -0.3  # inside, about the margin in
    assert with_limits.metrics.solver_failures == 0
    # the redundant arm keeps tracking with the wrist held back
    assert with_limits.metrics.rms_tracking_error_m < 0.006


def test_limit_stage_is_zero_inside_the_margin_and_quadratic_past_it():
    class Model:
        position_limits = np.array([[-1.0, 1.0], [-np.inf, 0.5], [-np.inf, np.inf]])

    cfg = NmpcConfig(joint_limit_weight=100.0, joint_limit_margin=0.1, Np=5)
    q = ca.SX.sym("q", 3)
    f = ca.Function("f", [q], [limit_stage(Model(), cfg, q)])
    assert float(f([0.0, 0.0, 5.0])) == 0.0  # inside every band; joint 3 has no range
    assert float(f([0.9, 0.4, 0.0])) == 0.0  # at the margins' edges
    # 0.2 past the upper margin of joint 1 (hi - m = 0.9), 0.1 past joint 2's one-sided limit
    assert float(f([1.1, 0.5, 0.0])) == pytest.approx(100.0 / 5 * (0.2**2 + 0.1**2))
    assert float(f([-1.2, 0.0, 0.0])) == pytest.approx(100.0 / 5 * 0.3**2)


def test_no_soft_limits_where_the_commands_bound_the_joints_or_none_are_set():
    cfg = NmpcConfig()
    q = ca.SX.sym("q", 4)
    paper = mjnmpc.paper_robot()
    from mjnmpc.model import robot_model

    assert limit_stage(robot_model(paper), cfg, q) is None  # the paper gives no ranges
    assert limit_stage(robot_model(mjnmpc.mjcf_robot(MODELS / "arm4dof.xml")), cfg, q) is None

    class Limited:
        position_limits = np.array([[-1.0, 1.0]] * 4)

    assert limit_stage(Limited(), NmpcConfig(joint_limit_weight=0.0), q) is None  # off
