"""Any MJCF arm can be a scenario's robot: a test-built 5-joint arm validates, runs and plots; the
bundled 7-DOF arm's plant and planner agree; bad robots fail in one line; ``robot = "arm4dof"`` is
the default."""

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjnmpc.cli import main
from mjnmpc.errors import ConfigError
from mjnmpc.model import robot_model
from mjnmpc.robot.catalog import bundled_robots, mjcf_robot
from mjnmpc.robot.params import PAPER_ARM
from mjnmpc.runlog.write import write_outputs
from mjnmpc.scenario.load import load_scenario
from mjnmpc.sim.loop import simulate
from mjnmpc.sim.plant import Plant
from mjnmpc.studies.validate import cross_validate

# -- a test-built arm ----------------------------------------------------------------------------
# The paper's DC motor (Table III, `mjnmpc.robot.params.MotorParams`) on every joint, reflected to the
# joint side as models/arm4dof.xml does: armature J_m/r^2, damping (B_m + K_E K_T/R_a)/r^2,
# gear K_T/(r R_a) [N m/V, or N/V for the slide]. The time constant J_m/(B_m + K_E K_T/R_a) is
# 3.3 s whatever r, so the arm is well damped and the RK4 predictor row holds at 1e-6. Smaller
# gear ratios than the paper's 1/100 (1/20 proximal, 1/10 distal) so that the arm moves: no-load
# speeds 1.5 and 3.1 rad/s. The slide is a lead screw of r = 0.03 m/rad (0.09 m/s no-load).
_MOTOR = PAPER_ARM.motor
_KM = _MOTOR.B_m[0] + _MOTOR.K_E[0] * _MOTOR.K_T[0] / _MOTOR.R_a[0]  # [N m s/rad] motor side


def _motor_class(name: str, r: float, v_max: float) -> str:
    return f"""    <default class="{name}">
      <joint armature="{_MOTOR.J_m[0] / r**2!r}" damping="{_KM / r**2!r}"/>
      <motor gear="{_MOTOR.K_T[0] / (r * _MOTOR.R_a[0])!r}" ctrlrange="-{v_max} {v_max}"/>
    </default>"""


# Five joints: a turret about z, a shoulder about a skew axis in a body turned 20 deg about z, a
# slide along a skew axis in a body tilted about x, an elbow and a wrist about skew axes. Offset
# and rotated inertials, capsules (contype 1, conaffinity 0: they touch the floor and obstacles,
# not each other) on four links, the motors declared in another order than the joints.
ARM5_XML = f"""<mujoco model="arm5">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>
  <default>
{_motor_class("proximal", 1 / 20, 24)}
{_motor_class("distal", 1 / 10, 12)}
{_motor_class("screw", 0.03, 24)}
    <default class="collision">
      <geom type="capsule" contype="1" conaffinity="0"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.05" contype="0" conaffinity="1"/>
    <body name="base_link" pos="0 0 0.05">
      <geom name="base_visual" type="cylinder" size="0.08 0.05" contype="0" conaffinity="0"/>
      <body name="turret_link" pos="0 0 0.05">
        <joint name="turret_joint" class="proximal" axis="0 0 1"/>
        <inertial pos="0.01 -0.005 0.1" quat="0.9 0.1 0 0.2" mass="1.0"
                  diaginertia="0.004 0.005 0.002"/>
        <geom name="turret_collision" class="collision" size="0.04" fromto="0 0 0.02 0 0 0.2"/>
        <body name="upper_arm_link" pos="0 0 0.25" quat="0.9848 0 0 0.1736">
          <joint name="shoulder_joint" class="proximal" axis="0.2 1 0"/>
          <inertial pos="0.12 0.01 0" quat="0.95 0 0.3 0.1" mass="0.6"
                    diaginertia="0.0003 0.004 0.004"/>
          <geom name="upper_arm_collision" class="collision" size="0.03" fromto="0 0 0 0.25 0 0"/>
          <body name="slider_link" pos="0.25 0 0" quat="0.995 0.0998 0 0">
            <joint name="slide_joint" class="screw" type="slide" axis="1 0 0.1" range="-0.08 0.08"/>
            <inertial pos="0.02 0 0.005" mass="0.3" diaginertia="0.0001 0.0002 0.0002"/>
            <body name="forearm_link" pos="0.05 0 0" quat="0.9914 0.1305 0 0">
              <joint name="elbow_joint" class="distal" axis="0 1 0.3"/>
              <inertial pos="0.1 0 0.01" quat="0.9 0 0.2 0.3" mass="0.4"
                        diaginertia="0.0002 0.0015 0.0016"/>
              <geom name="forearm_collision" class="collision" size="0.025" fromto="0 0 0 0.2 0 0"/>
              <body name="hand_link" pos="0.2 0 0">
                <joint name="wrist_joint" class="distal" axis="0.3 0.9 0.3"/>
                <inertial pos="0.05 0.005 0" quat="0.8 0.4 0.2 0.4" mass="0.2"
                          diaginertia="0.0001 0.0003 0.0003"/>
                <geom name="hand_collision" class="collision" size="0.02" fromto="0 0 0 0.1 0 0"/>
                <site name="ee_site" pos="0.1 0 0" size="0.01"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="slide" joint="slide_joint" class="screw"/>
    <motor name="turret" joint="turret_joint" class="proximal"/>
    <motor name="wrist" joint="wrist_joint" class="distal"/>
    <motor name="shoulder" joint="shoulder_joint" class="proximal"/>
    <motor name="elbow" joint="elbow_joint" class="distal"/>
  </actuator>
</mujoco>
"""
ARM5_JOINTS = ("turret_joint", "shoulder_joint", "slide_joint", "elbow_joint", "wrist_joint")
ARM5_MOTORS = ("turret", "shoulder", "slide", "elbow", "wrist")  # per joint, in joint order
ARM5_Q0 = [0.0, -0.3, 0.0, 0.8, 0.3]  # [rad, rad, m, rad, rad]
ARM5_OBSTACLE = ([0.1, -0.35, 0.35], 0.05)  # [m]: behind the arm, 0.28 m from it
ARM5_DURATION = 4.0  # [s]
# RMS tracking error of the 4 s line. Measured 10.5 mm (MuJoCo 4.0.1, CasADi 3.8.2): the motors
# start from rest with a 3.3 s time constant. A tool that stood still would score 45 mm.
ARM5_RMS_BOUND = 0.020  # [m]


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string for plain text
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v))


def _toml(data: dict) -> str:
    """A scenario dictionary as TOML: top-level values, tables, arrays of tables."""
    lines = [
        f"{k} = {_toml_value(v)}"
        for k, v in data.items()
        if not isinstance(v, (dict, list))
        or (isinstance(v, list) and not (v and isinstance(v[0], dict)))
    ]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += [f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines += [f"[[{k}]]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def _tool_at(xml_path: Path, q, site: str = "ee_site") -> np.ndarray:
    """The site's position at joint positions ``q``, by MuJoCo's kinematics [m]."""
    m = mujoco.MjModel.from_xml_path(str(xml_path))
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    return d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)].copy()


def _arm5_scenario(xml_path: Path) -> dict:
    """A polyline from the tool's start (7 cm at 2 cm/s), an obstacle away from it; the solver
    in CasADi's VM (a shape no other test needs: the description and the loop are under test,
    not the compiled code)."""
    p0 = _tool_at(xml_path, ARM5_Q0)
    waypoints = [p0, p0 + [0.0, -0.04, 0.0], p0 + [0.0, -0.04, 0.03]]
    return {
        "name": "arm5-line",
        "duration": ARM5_DURATION,
        "initial_joints": ARM5_Q0,
        "robot": {"mjcf": xml_path.name},  # relative to the scenario file
        "path": {"waypoints": [list(map(float, w)) for w in waypoints], "speed": 0.02},
        "obstacles": [{"centre": ARM5_OBSTACLE[0], "radius": ARM5_OBSTACLE[1]}],
        "controller": {"codegen": False},
    }


@pytest.fixture(scope="module")
def arm5(tmp_path_factory):
    """arm5.xml next to arm5.toml, which names it by a relative path."""
    folder = tmp_path_factory.mktemp("arm5")
    xml = folder / "arm5.xml"
    xml.write_text(ARM5_XML)
    toml = folder / "arm5.toml"
    toml.write_text(_toml(_arm5_scenario(xml)))
    return xml, toml


@pytest.fixture(scope="module")
def arm5_run(arm5):
    """The scenario and one closed-loop run of it (the first compiles the arm's solver)."""
    _, toml = arm5
    scenario = load_scenario(toml)
    return scenario, simulate(scenario)


def test_arm5_description_follows_joint_order(arm5):
    """The description lists joints in qpos order, with each joint's own motor and bounds, and the
    plant maps a joint-order command to MuJoCo's actuator order."""
    xml, _ = arm5
    robot = mjcf_robot(xml)
    assert robot.nq == 5 and robot.name == "arm5" and robot.site == "ee_site"
    assert robot.joint_names == ARM5_JOINTS
    assert robot.actuator_names == ARM5_MOTORS
    assert robot.capsule_geoms == (
        "turret_collision",
        "upper_arm_collision",
        "forearm_collision",
        "hand_collision",
    )
    np.testing.assert_array_equal(robot.ctrl_range, [[-24, 24]] * 3 + [[-12, 12]] * 2)
    np.testing.assert_array_equal(robot.capsule_radii, [0.04, 0.03, 0.025, 0.02])
    assert robot.floor_z == 0.0
    plant = Plant(robot)
    u = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    plant.hold(u, 1)
    ids = [mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in ARM5_MOTORS]
    assert ids != sorted(ids)  # the permutation is not the identity
    np.testing.assert_array_equal(plant.data.ctrl[ids], u)


def test_arm5_cross_validates(arm5):
    """cross_validate(robot=...) of the 5-joint arm: FK, Jacobian, M, bias, qdd, the RK4
    predictor and the capsule distances all hold their tolerances (1e-12 m ... 1e-6)."""
    xml, _ = arm5
    rows = cross_validate(robot=mjcf_robot(xml), samples=40)
    names = [r.quantity for r in rows]
    for name in (
        "FK vs ee_site",
        "Jacobian vs mj_jacSite",
        "M + armature vs mj_fullM",
        "C + G vs qfrc_bias",
        "qdd of Eq. 7 vs qacc",
        "RK4 predictor (4 substeps) vs MuJoCo, T = 0.5 s",
        "capsule-sphere distance vs mj_geomDistance",
    ):
        assert name in names, names
    checked = [r for r in rows if r.tolerance is not None]
    assert len(checked) == 7
    for r in checked:
        assert r.passed, (r.quantity, r.max_abs_error, r.max_rel_error, r.tolerance)
        assert r.samples == 40


def test_cli_validate_robot(arm5, capsys):
    """`mjnmpc validate --robot PATH --samples 10` exits 0 and says every row holds."""
    xml, _ = arm5
    assert main(["validate", "--robot", str(xml), "--samples", "10"]) == 0
    out = capsys.readouterr().out
    assert "all rows with a tolerance hold" in out
    assert "FK vs ee_site" in out and "FAIL" not in out


def test_arm5_closed_loop(arm5, arm5_run):
    """The arm tracks its polyline in closed loop: completed, no solver failure or invalid
    command, nq-wide logs, (samples, K, 2, 3) capsules, RMS error under 20 mm, clearance > 0."""
    xml, _ = arm5
    scenario, result = arm5_run
    m, log = result.metrics, result.log
    assert result.status == "completed" and m["status"] == "completed"
    assert m["solver_failures"] == 0 and m["invalid_commands"] == 0
    assert m["mujoco_warnings"] == 0 and m["collisions"] == 0
    n = round(ARM5_DURATION / scenario.period)
    assert m["samples"] == n
    for key in ("q", "qd", "voltages"):
        assert log[key].shape == (n, 5), key
    assert log["capsules"].shape == (n, 4, 2, 3)
    assert tuple(log["joint_names"]) == ARM5_JOINTS and str(log["robot"]) == "arm5"
    # The logged capsules (the planner's twin) are MuJoCo's at the logged states, to 1e-9 m
    # (end points compared as unordered pairs: the description lists the +z end second).
    mj = np.stack([scenario.robot.capsule_points(q) for q in log["q"]])
    same = np.abs(log["capsules"] - mj).max(axis=(2, 3))
    swapped = np.abs(log["capsules"] - mj[:, :, ::-1]).max(axis=(2, 3))
    assert np.minimum(same, swapped).max() <= 1e-9
    # the commands stay inside each joint's own actuator bounds
    assert np.all(np.abs(log["voltages"]) <= scenario.robot.ctrl_max + 1e-12)
    assert m["rms_tracking_error_m"] < ARM5_RMS_BOUND, m["rms_tracking_error_m"]
    # MuJoCo's signed distance, by construction: finite, positive, and no more than at the start
    clear0 = scenario.robot.clearance(ARM5_Q0, *ARM5_OBSTACLE)
    assert clear0 > 0.2
    assert m["min_clearance_m"] is not None and np.isfinite(m["min_clearance_m"])
    assert 0 < m["min_clearance_m"] <= clear0 + 1e-9
    np.testing.assert_allclose(log["ee"][0], _tool_at(xml, ARM5_Q0), rtol=0, atol=1e-12)


def test_arm5_outputs_write_and_plot(arm5_run, tmp_path):
    """write_outputs then plot_log of the arm's run give the figures (postures from the logged
    capsules), and log.npz keeps the capsules."""
    from mjnmpc.runlog.read import load_log
    from mjnmpc.viz.plot import plot_log

    _, result = arm5_run
    log_path, metrics_path = write_outputs(result, tmp_path)
    assert json.loads(metrics_path.read_text())["status"] == "completed"
    log = load_log(tmp_path)
    np.testing.assert_array_equal(log["capsules"], result.log["capsules"])
    paths = plot_log(tmp_path)
    names = {p.name for p in paths}
    assert {
        "path.png",
        "joint_positions.png",
        "joint_velocities.png",
        "voltages.png",
        "postures.png",
        "clearance_solve_time.png",
    } <= names
    for p in paths:
        assert p.stat().st_size > 1000, p


# -- the bundled 7-DOF arm -----------------------------------------------------------------------


def test_arm7dof_plant_tool_is_the_twin_fk(tmp_path):
    """3 s of the bundled arm7dof on a 5 cm line completes, and the plant's tool (MuJoCo's
    ee_site) equals the planner twin's FK at every logged state to 1e-9 m. (The solver in
    CasADi's VM: a shape of its own, not the property under test.)"""
    xml = bundled_robots()["arm7dof"]
    m = mujoco.MjModel.from_xml_path(str(xml))
    q0 = [float(x) for x in m.key_qpos[0]]  # the home keyframe (Franka's ready pose)
    p0 = _tool_at(xml, q0)
    path = tmp_path / "arm7.toml"
    path.write_text(
        _toml(
            {
                "duration": 3.0,
                "robot": "arm7dof",
                "initial_joints": q0,
                "path": {"waypoints": [list(p0), list(p0 + [0.0, 0.05, 0.0])], "speed": 0.02},
                "controller": {"codegen": False},
            }
        )
    )
    scenario = load_scenario(path)
    assert scenario.robot.nq == 7 and scenario.planner_arm is None
    result = simulate(scenario)
    log = result.log
    assert result.status == "completed" and result.metrics["solver_failures"] == 0
    assert log["q"].shape == (6, 7)
    model = robot_model(scenario.planner_robot)
    assert np.abs(model.fk_np(log["q"]) - log["ee"]).max() <= 1e-9
    # ee_fine (the twin's FK on the fine log) at the sample times is the plant's tool too
    step = round(scenario.period / 0.01)
    np.testing.assert_allclose(log["t_fine"][::step], log["t"], rtol=0, atol=1e-9)
    assert np.abs(log["ee_fine"][::step] - log["ee"]).max() <= 1e-9


# -- bad robots: one line naming the field -------------------------------------------------------


def _with(xml: str, old: str, new: str) -> str:
    assert old in xml
    return xml.replace(old, new, 1)


BAD_XML = {
    "broken.xml": "<mujoco><worldbody><body><joint name='j'/></body></worldbody",  # unclosed
    "unknown_joint.xml": _with(
        ARM5_XML, 'joint="elbow_joint" class="distal"/>', 'joint="knee_joint" class="distal"/>'
    ),
    "ball.xml": _with(  # a ball joint on the chain to the tool
        ARM5_XML,
        '<site name="ee_site" pos="0.1 0 0" size="0.01"/>',
        '<body name="ball_link" pos="0.1 0 0">'
        '<joint name="ball_joint" type="ball"/><inertial pos="0 0 0" mass="0.1" '
        'diaginertia="1e-4 1e-4 1e-4"/><site name="ee_site" size="0.01"/></body>',
    ),
    "intvelocity.xml": _with(
        ARM5_XML,
        '<motor name="elbow" joint="elbow_joint" class="distal"/>',
        '<intvelocity name="elbow" joint="elbow_joint" kp="10" actrange="-1 1"/>',
    ),
    "tendon.xml": _with(
        ARM5_XML,
        "</actuator>",
        '</actuator><tendon><fixed name="coupling">'
        '<joint joint="elbow_joint" coef="1"/><joint joint="wrist_joint" '
        'coef="-1"/></fixed></tendon>',
    ),
}

# case: (changes to the good scenario, the message's start, words it must contain)
BAD_ROBOTS = {
    "unknown name": ({"robot": "nope"}, "robot: got 'nope'", ["'arm4dof'", "'arm7dof'", "mjcf"]),
    "misspelt name": ({"robot": "arm7dfo"}, "robot: got 'arm7dfo'", ["did you mean 'arm7dof'"]),
    "missing file": (
        {"robot": {"mjcf": "missing.xml"}},
        "robot.mjcf: got",
        ["missing.xml", "existing MJCF"],
    ),
    "malformed XML": ({"robot": {"mjcf": "broken.xml"}}, "robot.mjcf: got", ["compiles"]),
    "does not compile": (
        {"robot": {"mjcf": "unknown_joint.xml"}},
        "robot.mjcf: got",
        ["compiles", "knee_joint"],
    ),
    "ball joint": (
        {"robot": {"mjcf": "ball.xml"}},
        "robot.mjcf: joint 'ball_joint'",
        ["ball", "hinge or slide joints on the chain"],
    ),
    "integrating actuator": (
        {"robot": {"mjcf": "intvelocity.xml"}},
        "robot.mjcf: actuator 'elbow'",
        ["<intvelocity>", "<motor>, <position>"],
    ),
    "tendon": ({"robot": {"mjcf": "tendon.xml"}}, "robot.mjcf: tendons", ["coupling"]),
    "missing site": (
        {"robot": {"mjcf": "arm5.xml", "site": "tool"}},
        "robot.site",
        ["'tool'", "ee_site"],
    ),
    "initial_joints length": (
        {"initial_joints": [0.0, 0.1, 0.2, 0.3]},
        "initial_joints",
        ["exactly 5"],
    ),
    "plant.mjcf with an MJCF robot": (
        {"plant": {"mjcf": "arm5.xml"}},
        "plant.mjcf",
        ["robot.mjcf"],
    ),
    "max_joint_speed length": (
        {"robot": {"mjcf": "arm5.xml", "max_joint_speed": [1.0, 1.0]}},
        "robot.max_joint_speed",
        ["5 numbers"],
    ),
    "name and mjcf": ({"robot": {"name": "arm7dof", "mjcf": "arm5.xml"}}, "robot", ["not both"]),
}


@pytest.mark.parametrize("case", list(BAD_ROBOTS))
def test_bad_robot_is_one_line(case, tmp_path, monkeypatch, capsys):
    """A bad robot is a one-line ConfigError from load_scenario naming the field, and `mjnmpc run`
    exits 2 with that one line on stderr, writing nothing."""
    changes, start, words = BAD_ROBOTS[case]
    xml = tmp_path / "arm5.xml"
    xml.write_text(ARM5_XML)
    for name, text in BAD_XML.items():
        (tmp_path / name).write_text(text)
    data = _arm5_scenario(xml)
    data.update(changes)
    path = tmp_path / "bad.toml"
    path.write_text(_toml(data))

    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(start), msg
    for w in words:
        assert w in msg, (w, msg)

    monkeypatch.chdir(tmp_path)
    before = sorted(tmp_path.rglob("*"))
    capsys.readouterr()
    assert main(["run", str(path)]) == 2
    out, err = capsys.readouterr()
    assert err.splitlines() == [f"mjnmpc: error: {msg}"]
    assert out == "" and "Traceback" not in err
    assert sorted(tmp_path.rglob("*")) == before  # no runs/ folder, no log


def test_missing_mjcf_is_relative_to_the_scenario(tmp_path):
    """robot.mjcf is resolved against the scenario file's folder, not the working directory."""
    (tmp_path / "sub").mkdir()
    xml = tmp_path / "arm5.xml"
    xml.write_text(ARM5_XML)
    data = _arm5_scenario(xml)
    data["robot"] = {"mjcf": "missing.xml"}
    path = tmp_path / "sub" / "bad.toml"
    path.write_text(_toml(data))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert str(tmp_path / "sub" / "missing.xml") in str(info.value)


def test_max_joint_speed_reaches_the_planner(tmp_path):
    """Two scenarios of one MJCF that differ only in robot.max_joint_speed get planner models
    with their own Eq. (14) bounds, whichever is loaded first."""
    xml = tmp_path / "arm5.xml"
    xml.write_text(ARM5_XML)
    data = _arm5_scenario(xml)
    (tmp_path / "free.toml").write_text(_toml(data))
    data["robot"]["max_joint_speed"] = [0.1] * 5
    (tmp_path / "bounded.toml").write_text(_toml(data))
    free, bounded = load_scenario(tmp_path / "free.toml"), load_scenario(tmp_path / "bounded.toml")
    np.testing.assert_array_equal(bounded.robot.max_joint_speed, [0.1] * 5)  # parsed: fine
    assert robot_model(free.planner_robot).max_joint_speed is None
    np.testing.assert_array_equal(robot_model(bounded.planner_robot).max_joint_speed, [0.1] * 5)


# -- the default robot ---------------------------------------------------------------------------


def test_explicit_arm4dof_is_the_default():
    """robot = "arm4dof" gives the same scenario as no robot (planner and plant arms, initial
    joints, description) and the same closed loop over 3 s of paper-workspace, bit for bit."""
    implicit = load_scenario("paper-workspace", ["duration=3.0"])
    explicit = load_scenario("paper-workspace", ["duration=3.0", 'robot="arm4dof"'])
    assert "robot" not in implicit.raw and explicit.raw["robot"] == "arm4dof"
    assert explicit.planner_arm == implicit.planner_arm == PAPER_ARM
    assert explicit.plant_arm == implicit.plant_arm
    np.testing.assert_array_equal(explicit.initial_joints, implicit.initial_joints)
    a, b = explicit.robot, implicit.robot
    assert a.key == b.key and a.name == b.name == "arm4dof" and a.mjcf is b.mjcf is None
    assert (
        a.joint_names,
        a.actuator_names,
        a.capsule_geoms,
        a.site,
        a.reach,
        a.floor_z,
        a.base_column,
    ) == (
        b.joint_names,
        b.actuator_names,
        b.capsule_geoms,
        b.site,
        b.reach,
        b.floor_z,
        b.base_column,
    )
    np.testing.assert_array_equal(a.ctrl_range, b.ctrl_range)
    ra, rb = simulate(explicit), simulate(implicit)
    timing = {"wall_time_s", "realtime_factor", "wall_time_split_s", "solve_time_ms"}
    same = [
        json.dumps({k: v for k, v in r.metrics.items() if k not in timing}, sort_keys=True)
        for r in (ra, rb)
    ]  # JSON: NaN (no sample away from obstacles) equals NaN
    assert same[0] == same[1]
    assert ra.metrics["solver_failures"] == 0 and ra.metrics["samples"] == 6
    for key in ("q", "qd", "voltages", "ee", "q_fine", "ee_fine", "clearance_fine"):
        np.testing.assert_array_equal(ra.log[key], rb.log[key], err_msg=key)


def test_paper_arm_in_a_user_scene(tmp_path):
    """plant.mjcf: the paper arm in a user scene (here the repository's models/scene.xml, which
    includes models/arm4dof.xml) runs exactly like the generated scene; a scene whose joints are
    not only the arm's is one line (it used to be a broadcasting traceback)."""
    models = Path(__file__).resolve().parents[1] / "models"
    a = simulate(load_scenario("paper-workspace", ["duration=3.0"])).metrics
    b = simulate(
        load_scenario("paper-workspace", ["duration=3.0", f'plant.mjcf="{models / "scene.xml"}"'])
    ).metrics
    for k in ("rms_tracking_error_m", "max_tracking_error_m", "min_clearance_m", "collisions"):
        assert a[k] == b[k]
    extra = (
        (models / "scene.xml")
        .read_text()
        .replace(
            "</mujoco>",
            '<worldbody><body name="cart" pos="2 0 0"><joint name="extra" type="slide"/>'
            '<geom type="box" size=".1 .1 .1"/></body></worldbody></mujoco>',
        )
    )
    (tmp_path / "arm4dof.xml").write_text((models / "arm4dof.xml").read_text())
    (tmp_path / "scene.xml").write_text(extra)
    with pytest.raises(ConfigError) as e:  # when the scenario loads, before anything runs
        load_scenario("paper-workspace", ["duration=1.0", f'plant.mjcf="{tmp_path / "scene.xml"}"'])
    assert str(e.value).startswith("plant.mjcf") and "\n" not in str(e.value)


def test_review_fixes(tmp_path, capsys):
    """Found in review: an arm without collision capsules, a NaN target, the reach bound, a
    mass scale with a user scene, a replay without the saved plant, a scenario's base folder."""
    import mjnmpc
    from mjnmpc.robot.catalog import mjcf_robot
    from mjnmpc.runlog.read import plant_model

    bare = tmp_path / "bare.xml"  # an arm without any geometry: nothing to plan around
    bare.write_text("""<mujoco><worldbody><body name="l1"><joint name="j1" axis="0 0 1"
        armature="1" damping="1"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
        <site name="ee_site" pos=".2 0 0"/></body></worldbody>
        <actuator><motor name="m1" joint="j1"/></actuator></mujoco>""")
    with pytest.raises(ConfigError, match="geometry on its links"):
        mjcf_robot(bare)
    assert main(["ik", "nan", "0", "0"]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0
    # the reach is an upper bound of the tool's distance from the first joint, in any posture
    r7 = mjcf_robot(Path(__file__).resolve().parents[1] / "models" / "arm7dof.xml")
    model = robot_model(r7)
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, (500, 7))
    assert np.linalg.norm(model.fk_np(q) - np.asarray(r7.reach_centre), axis=1).max() <= r7.reach
    models = Path(__file__).resolve().parents[1] / "models"
    with pytest.raises(ConfigError, match=r"^plant\.mass_scale"):
        load_scenario(
            "paper-workspace", [f'plant.mjcf="{models / "scene.xml"}"', "plant.mass_scale=1.1"]
        )
    # without plant.mjb.gz a bundled robot's run replays in its own model
    run = simulate(load_scenario("arm7-workcell", ["duration=1.0"]))
    write_outputs(run, tmp_path / "a7")
    (tmp_path / "a7" / "plant.mjb.gz").unlink()
    from mjnmpc.runlog.read import load_log

    assert plant_model(tmp_path / "a7", load_log(tmp_path / "a7")).nq == 7
    # a scenario from mjnmpc.scenario.load keeps its folder: override finds its relative CSV
    sc = load_scenario("trajectory")
    assert mjnmpc.override(sc, {"duration": 2.0}).duration == 2.0
