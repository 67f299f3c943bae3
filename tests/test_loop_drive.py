"""The drive of an arm file (issue #24 items 5-7): what holds it between samples is chosen by
the rule of `mjnmpc.robot.actuators` (the paper-like motors plan their controls; torque motors
and servos run the plant's joint-impedance loop), the planner's model of the loop is the plant's
exactly, no validate row is NaN, set-points inside the ranges keep the joints inside them, and
a scenario without a [controller] table gets the drive's settings."""

from __future__ import annotations

import numpy as np
import pytest

from mjnmpc._mujoco import mujoco
from mjnmpc.model import robot_model
from mjnmpc.robot.actuators import LOOP_PERIOD, SETPOINT_MARGIN
from mjnmpc.robot.catalog import bundled_robots, mjcf_robot
from mjnmpc.scenario.parse import parse_scenario
from mjnmpc.sim.plant import Plant
from mjnmpc.studies.validate import cross_validate


def _arm(actuators: str, integrator: str = "Euler", damping: float = 0.05) -> str:
    """A 4-joint arm with light links, tiny distal inertias and the given actuators."""
    return f"""<mujoco>
  <compiler angle="radian"/>
  <option timestep="0.002" integrator="{integrator}"/>
  <default><joint damping="{damping}" range="-2.5 2.5"/>
    <geom type="capsule" size="0.03" contype="1" conaffinity="1"/></default>
  <worldbody>
    <body name="l1"><joint name="j1" axis="0 0 1"/>
      <geom fromto="0 0 0 0 0 0.3" mass="2"/>
      <body name="l2" pos="0 0 0.3"><joint name="j2" axis="0 1 0"/>
        <geom fromto="0 0 0 0.3 0 0" mass="1"/>
        <body name="l3" pos="0.3 0 0"><joint name="j3" axis="0 1 0"/>
          <geom fromto="0 0 0 0.25 0 0" mass="0.5"/>
          <body name="l4" pos="0.25 0 0"><joint name="j4" axis="1 0 0"/>
            <geom fromto="0 0 0 0.05 0 0" size="0.01" mass="0.001"/>
            <site name="tool" pos="0.05 0 0"/>
          </body></body></body></body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>"""


MOTORS = "".join(f'<motor joint="j{i}" ctrlrange="-60 60"/>' for i in range(1, 5))
SERVOS = "".join(
    f'<position joint="j{i}" kp="400" kv="40" ctrlrange="-3 3" forcerange="-60 60"/>'
    for i in range(1, 5)
)


@pytest.fixture(params=["motors", "servos"])
def loop_arm(request, tmp_path):
    path = tmp_path / f"{request.param}.xml"
    if request.param == "motors":
        path.write_text(_arm(MOTORS))
    else:
        path.write_text(_arm(SERVOS, integrator="implicitfast"))
    return mjcf_robot(path, "tool")


def test_torque_motors_and_servos_get_the_loop(loop_arm):
    """An undamped torque arm, and an arm of position servos, are held by the plant's loop; the
    planner's commands are set-points inside the joint ranges."""
    drive = loop_arm.drive
    assert drive.kind == "loop" and 2 <= drive.omega <= 20
    assert np.allclose(loop_arm.ctrl_range, [[-2.5 + SETPOINT_MARGIN, 2.5 - SETPOINT_MARGIN]] * 4)


def test_validate_rows_hold_and_none_is_nan(loop_arm):
    """Every row with a tolerance holds (the loop's prediction is the plant's to 1e-6), and no
    row reports NaN."""
    rows = cross_validate(robot=loop_arm, samples=12)
    for r in rows:
        assert np.isfinite(r.max_abs_error) and np.isfinite(r.max_rel_error), r.quantity
        assert r.passed, (r.quantity, r.max_abs_error, r.max_rel_error)
    names = [r.quantity for r in rows]
    assert any(n.startswith("loop predictor") for n in names)


def test_the_loop_model_is_the_plant(loop_arm):
    """From a state in the operating range, one period of the plant's loop ends where the
    planner's model says (1e-9)."""
    plant = Plant(loop_arm, timestep=loop_arm.drive.timestep)
    model = robot_model(loop_arm)
    assert model.position_limits is None  # its set-points are bounded instead (Eq. 13)
    q0 = loop_arm.home + 0.1
    plant.reset(q0)
    r = q0 + np.array([0.05, -0.04, 0.03, 0.1])
    n = round(LOOP_PERIOD / plant.timestep)
    plant.hold(r, n)
    x = np.asarray(model.step_fn("rk4", LOOP_PERIOD)(np.r_[q0, np.zeros(4)], r)).ravel()
    m = plant.measure()
    assert np.abs(np.r_[m.q, m.qd] - x).max() < 1e-9


def test_the_loop_models_step_is_not_rebuilt_from_its_ode(loop_arm):
    """The condensed solver rebuilds a model's rk4 step from its ODE (the called sensitivities of
    large models, the chained step Jacobians) only where that step is RK4 of the ODE: not for
    the loop model, whose rk4 step is the loop's exact discrete law (it has an ODE too, and RK4
    of it is another step); the paper's arm, yes."""
    from mjnmpc.control.backends.condensed_build import rk4_by_ode
    from mjnmpc.model import ArmModel

    model = robot_model(loop_arm)
    assert hasattr(model, "ode_fn") and not rk4_by_ode(model)
    assert rk4_by_ode(ArmModel())
    x0 = np.r_[loop_arm.home + 0.1, np.zeros(4)]
    r = loop_arm.home + np.array([0.05, -0.04, 0.03, 0.1])
    exact = np.asarray(model.step_fn("rk4", LOOP_PERIOD)(x0, r)).ravel()
    import casadi as ca

    from mjnmpc.model.predictors import Predictors

    x, v = ca.SX.sym("x", 8), ca.SX.sym("v", 4)
    rk4 = ca.Function("rk4", [x, v], [Predictors.rk4_step_expr(model, x, v, LOOP_PERIOD, 1)])
    by_ode = np.asarray(rk4(x0, r)).ravel()
    assert np.abs(by_ode - exact).max() > 1e-6  # rebuilding it would change the predictor


def test_setpoints_inside_the_ranges_keep_the_joints_inside():
    """Critically damped: from rest, any sequence of set-points inside the set-point range keeps
    the predicted joints inside the joint ranges (the set-point bounds are the planner's joint
    limits)."""
    robot = mjcf_robot_from_text(_arm(MOTORS))
    model = robot_model(robot)
    step = model.step_fn("rk4", LOOP_PERIOD)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(robot.ctrl_range).T
    for _ in range(20):
        x = np.r_[lo + (hi - lo) * rng.uniform(0, 1, 4), np.zeros(4)]
        for _ in range(15):
            x = np.asarray(step(x, np.where(rng.uniform(size=4) < 0.5, lo, hi))).ravel()
            assert np.all(x[:4] >= lo - 1e-12) and np.all(x[:4] <= hi + 1e-12)


_TMP: list = []


def mjcf_robot_from_text(text: str):
    import tempfile
    from pathlib import Path

    d = tempfile.TemporaryDirectory()
    _TMP.append(d)
    path = Path(d.name) / "arm.xml"
    path.write_text(text)
    return mjcf_robot(path, "tool")


def test_paper_like_motors_keep_their_drive():
    """arm7dof's DC motors hold it between samples: the planner plans their voltages, and the
    drive chooses nothing for the scenario (its README rows stay as they are)."""
    r = mjcf_robot(bundled_robots()["arm7dof"])
    assert r.drive.kind == "motor" and r.drive.growth <= 0.1
    assert r.drive.controller_defaults() == {} and r.drive.controller_defaults(0.5) == {}


def test_a_scenario_without_controller_gets_the_drives_settings(tmp_path):
    """No [controller] table: T = 0.1 s, Np = Nc = 5, the speed weight and one slot per sphere;
    what the file gives is kept."""
    path = tmp_path / "arm.xml"
    path.write_text(_arm(MOTORS))
    data = {
        "duration": 1.0,
        "robot": {"mjcf": str(path), "site": "tool"},
        "path": {"circle": {"centre": [0.45, 0.0, 0.35], "radius": 0.03, "plane": "yz"}},
        "obstacles": [{"centre": [0.2, 0.3, 0.6], "radius": 0.05}],
    }
    sc = parse_scenario(data)
    c = sc.nmpc_config
    assert (c.period, c.Np, c.Nc, c.speed_weight, c.obstacle_slots) == (0.1, 5, 5, 0.1, 1)
    sc = parse_scenario({**data, "controller": {"period": 0.2, "R": 0.5}})
    c = sc.nmpc_config
    assert (c.period, c.Np, c.R) == (0.2, 5, 0.5)


def test_the_plant_counts_steps_at_a_joint_limit(tmp_path):
    """Plant.hold flags every physics step with a joint at or past its range."""
    path = tmp_path / "arm.xml"
    path.write_text(_arm(MOTORS))
    robot = mjcf_robot(path, "tool")
    plant = Plant(robot, timestep=robot.drive.timestep)
    q = robot.home.copy()
    q[0] = 2.5  # at its upper limit
    plant.reset(q)
    out = plant.hold(q, 5)
    assert out["joint_limit"][0] and out["joint_limit"].dtype == bool
    plant.reset(robot.home)
    assert not plant.hold(robot.home, 5)["joint_limit"].any()


def test_mujoco_warnings_of_a_hold_are_counted_not_printed(tmp_path, capfd):
    """An unstable step during a hold is counted (``warnings``) and MuJoCo prints nothing."""
    path = tmp_path / "arm.xml"
    path.write_text(_arm(MOTORS))
    robot = mjcf_robot(path, "tool")
    plant = Plant(robot, timestep=robot.drive.timestep)
    plant.reset(robot.home)
    plant.data.qvel[:] = 1e12
    out = plant.hold(robot.home, 3)
    assert out["warnings"] >= 1
    o, e = capfd.readouterr()
    assert "WARNING" not in o + e
    assert mujoco.mjtWarning  # the warning kinds exist (counted by kind in data.warning)


def test_frictionloss_is_compared_like_with_like(tmp_path):
    """A motor-driven arm with joint frictionloss (arm7dof with 0.5 N m): validate's qdd row
    compares the planner's smooth friction with the same law applied in MuJoCo, and holds."""
    text = bundled_robots()["arm7dof"].read_text()
    text = text.replace(
        'damping="601.6344086021505"/>', 'damping="601.6344086021505" frictionloss="0.5"/>'
    )
    path = tmp_path / "arm7dof_friction.xml"
    path.write_text(text)
    robot = mjcf_robot(path)
    assert robot.drive.kind == "motor" and robot.compiled().dof_frictionloss.max() == 0.5
    rows = cross_validate(robot=robot, samples=10)
    qdd = [r for r in rows if r.quantity.startswith("qdd")]
    assert qdd and all(r.passed for r in rows if r.tolerance is not None), [
        (r.quantity, r.max_rel_error) for r in rows if not r.passed
    ]


def test_unnamed_motors_work(tmp_path):
    """An arm whose <motor>s have no names is read (they are named after their joints) and
    validates."""
    path = tmp_path / "arm.xml"
    path.write_text(_arm(MOTORS))
    robot = mjcf_robot(path, "tool")
    assert robot.actuator_names == ("j1_actuator", "j2_actuator", "j3_actuator", "j4_actuator")
    Plant(robot, timestep=robot.drive.timestep).hold(robot.home, 2)


def test_a_large_arm_is_said_to_compile_for_minutes(tmp_path):
    """An arm of more than 12 joints gets one line saying its first run compiles for minutes."""
    from mjnmpc.scenario.robot import arm_notes

    chain = "".join(
        '<body pos="0 0 .05"><joint axis="0 1 0" range="-1 1"/>'
        '<geom type="capsule" fromto="0 0 0 0 0 .05" size=".01" mass=".05"/>'
        for _ in range(14)
    )
    acts = "".join(f'<motor joint="j{i}" ctrlrange="-5 5"/>' for i in range(14))
    chain = chain.replace("<joint ", '<joint name="j{}" ', 14)
    for i in range(14):
        chain = chain.replace('name="j{}"', f'name="j{i}"', 1)
    xml = f'<mujoco><compiler angle="radian"/><worldbody>{chain}<site name="tool"/>{"</body>" * 14}</worldbody><actuator>{acts}</actuator></mujoco>'
    path = tmp_path / "long.xml"
    path.write_text(xml)
    robot = mjcf_robot(path, "tool")
    notes = arm_notes(robot, {})
    assert any("14 joints" in n and "minutes" in n for n in notes)
    assert not any("minutes" in n for n in arm_notes(robot, {"codegen": False}))
