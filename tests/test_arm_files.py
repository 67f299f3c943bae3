"""Arm files as they come (issue #24 items 1-4), on small files written here: URDFs with
``package://`` meshes, a tool that is a body with an offset, joints off the chain frozen with
their tendons, equalities and actuators, unnamed elements named, capsules fitted and cached;
and bad files refused in one line (#25 item 8): NaN or inf in an attribute, an unreadable file,
MuJoCo's own warnings kept off the terminal; the file parsed once per run (#23)."""

from __future__ import annotations

import os
from collections import Counter

import numpy as np
import pytest

from mjnmpc._mujoco import mujoco
from mjnmpc.errors import ConfigError
from mjnmpc.robot.catalog import mjcf_robot
from mjnmpc.robot.fit import fit_link

BOX_STL_FACES = [
    (0, 1, 2), (0, 2, 3), (4, 6, 5), (4, 7, 6), (0, 4, 5), (0, 5, 1),
    (1, 5, 6), (1, 6, 2), (2, 6, 7), (2, 7, 3), (3, 7, 4), (3, 4, 0),
]  # fmt: skip


def _box_stl(path, half=(0.03, 0.03, 0.1)) -> None:
    """A binary STL of a box (MuJoCo reads binary STL only)."""
    import struct

    hx, hy, hz = half
    v = [(-hx, -hy, -hz), (hx, -hy, -hz), (hx, hy, -hz), (-hx, hy, -hz),
         (-hx, -hy, hz), (hx, -hy, hz), (hx, hy, hz), (-hx, hy, hz)]  # fmt: skip
    data = bytearray(80) + struct.pack("<I", len(BOX_STL_FACES))
    for face in BOX_STL_FACES:
        data += struct.pack("<3f", 0, 0, 0)
        for i in face:
            data += struct.pack("<3f", *v[i])
        data += struct.pack("<H", 0)
    path.write_bytes(bytes(data))


URDF = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base_link"/>
  <link name="link1">
    <inertial><origin xyz="0 0 0.1"/><mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><mesh filename="package://toy_description/meshes/box.stl"/></geometry></collision>
  </link>
  <link name="link2">
    <inertial><origin xyz="0 0 0.1"/><mass value="0.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.0005"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><box size="0.05 0.05 0.2"/></geometry></collision>
  </link>
  <link name="finger">
    <inertial><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <collision><geometry><box size="0.01 0.01 0.04"/></geometry></collision>
  </link>
  <link name="tool0"/>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="link1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="40" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20" velocity="3"/></joint>
  <joint name="finger_joint" type="prismatic"><parent link="link2"/><child link="finger"/>
    <origin xyz="0 0 0.2"/><axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="5" velocity="0.1"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="link2"/><child link="tool0"/>
    <origin xyz="0 0 0.22"/></joint>
</robot>
"""


@pytest.fixture
def toy_urdf(tmp_path):
    """A ROS workspace: src/toy_description/{urdf/toy.urdf, meshes/box.stl}."""
    pkg = tmp_path / "ws" / "src" / "toy_description"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "meshes").mkdir()
    _box_stl(pkg / "meshes" / "box.stl")
    path = pkg / "urdf" / "toy.urdf"
    path.write_text(URDF)
    return path


def test_urdf_as_shipped_compiles_with_its_links(toy_urdf):
    """A URDF with package:// meshes, a fixed tool link and a finger: read as it comes, the tool
    link is nameable, the finger frozen, motors added at the effort limits, URDF velocity
    limits read as the Eq. (14) bounds, capsules fitted around the mesh and the box."""
    r = mjcf_robot(toy_urdf, "tool0")
    assert r.joint_names == ("j1", "j2") and r.site == "tool0"
    assert r.setup.frozen == (("finger_joint", 0.0),) and r.setup.added_motors
    assert np.allclose(r.max_joint_speed, [2.0, 3.0])
    assert np.allclose(r.drive.law.torque_limit, [40.0, 20.0])
    assert {f.body for f in r.setup.fits} == {"link1", "link2", "finger"}
    model = r.compiled()
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool0")
    assert np.allclose(d.site_xpos[s], [0, 0, 0.42])


def test_package_path_resolves_through_ros_package_path(tmp_path, toy_urdf, monkeypatch):
    """A URDF outside its package finds package://NAME in ROS_PACKAGE_PATH; a package that is
    nowhere is one line naming it."""
    moved = tmp_path / "elsewhere" / "toy.urdf"
    moved.parent.mkdir()
    moved.write_text(URDF)
    with pytest.raises(ConfigError, match="toy_description") as info:
        mjcf_robot(moved, "tool0")
    assert "\n" not in str(info.value)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(toy_urdf.parents[2]))
    assert mjcf_robot(moved, "tool0").nq == 2


def test_collada_meshes_are_converted(tmp_path, toy_urdf):
    """A COLLADA (.dae) collision mesh is converted by trimesh and fitted like an STL."""
    trimesh = pytest.importorskip("trimesh")
    pytest.importorskip("collada")
    mesh = trimesh.creation.box(extents=(0.06, 0.06, 0.2))
    dae = toy_urdf.parents[1] / "meshes" / "box.dae"
    dae.write_bytes(trimesh.exchange.dae.export_collada(mesh))
    toy_urdf.write_text(URDF.replace("box.stl", "box.dae"))
    r = mjcf_robot(toy_urdf, "tool0")
    fit = {f.body: f for f in r.setup.fits}["link1"]
    assert fit.capsules[0].radius == pytest.approx(np.hypot(0.03, 0.03), abs=2e-3)


ARM = """<mujoco>
  <default><default class="col"><geom contype="1" conaffinity="1" group="3"/></default></default>
  <worldbody>
    <body name="l1"><joint name="j1" axis="0 0 1" damping="0.1"/>
      <geom class="col" type="box" size=".03 .03 .1" pos="0 0 .1" mass="1"/>
      <body name="l2" pos="0 0 .2"><joint name="j2" axis="0 1 0" damping="0.1"/>
        <geom class="col" type="capsule" fromto="0 0 0 0 0 .2" size=".03" mass=".5"/>
        <body name="hand" pos="0 0 .2">
          <geom type="capsule" fromto="0 0 0 0 0 .05" size=".03" mass=".2"/>
          <body name="left" pos=".02 0 .05"><joint name="fl" type="slide" axis="1 0 0" range="0 .04"/>
            <geom type="box" size=".005 .01 .02" mass=".01"/></body>
          <body name="right" pos="-.02 0 .05"><joint name="fr" type="slide" axis="-1 0 0" range="0 .04"/>
            <geom type="box" size=".005 .01 .02" mass=".01"/></body>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon><fixed name="split"><joint joint="fl" coef=".5"/><joint joint="fr" coef=".5"/></fixed></tendon>
  <equality><joint joint1="fl" joint2="fr"/></equality>
  <actuator>
    <motor joint="j1" ctrlrange="-5 5"/><motor joint="j2" ctrlrange="-5 5"/>
    <position name="grip" tendon="split" kp="10" ctrlrange="0 .04"/>
  </actuator>
  <sensor><jointpos joint="fl"/></sensor>
  <keyframe><key name="home" qpos=".3 -.5 .03 .03" ctrl="0 0 .03"/></keyframe>
</mujoco>
"""


def test_fingers_are_frozen_at_the_keyframe(tmp_path):
    """Joints off the chain to the tool are frozen where the home keyframe puts them, with
    their tendon, equality, actuator and sensor; unnamed actuators and capsules get names; the
    tool body with an offset gets a site there."""
    path = tmp_path / "arm.xml"
    path.write_text(ARM)
    r = mjcf_robot(path, "hand", tool_offset=[0, 0, 0.1])
    assert r.joint_names == ("j1", "j2") and len(r.actuator_names) == 2
    assert dict(r.setup.frozen) == pytest.approx({"fl": 0.03, "fr": 0.03})
    assert len(r.setup.left_out) == 4  # the tendon, the equality, the servo, the sensor
    assert r.setup.summary().startswith("froze fl (at 0.03), fr (at 0.03)")
    as_given = mujoco.MjModel.from_xml_string(ARM)
    d0 = mujoco.MjData(as_given)
    mujoco.mj_resetDataKeyframe(as_given, d0, 0)
    mujoco.mj_kinematics(as_given, d0)
    model = r.compiled()
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    mujoco.mj_kinematics(model, d)
    for body in ("left", "right", "hand"):
        b0 = mujoco.mj_name2id(as_given, mujoco.mjtObj.mjOBJ_BODY, body)
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        assert np.allclose(d.xpos[b], d0.xpos[b0], atol=1e-12)
    hand = mujoco.mj_name2id(as_given, mujoco.mjtObj.mjOBJ_BODY, "hand")
    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, r.site)
    assert np.allclose(d.site_xpos[s], d0.xpos[hand] + d0.xmat[hand].reshape(3, 3) @ [0, 0, 0.1])
    assert "hand_geom" in r.capsule_geoms and "l2" not in r.setup.fits  # own capsules kept
    assert {f.body for f in r.setup.fits} == {"l1", "left", "right"}


def test_missing_tool_lists_the_candidates(tmp_path):
    """A tool that is neither a site nor a body: one line listing sites and bodies."""
    path = tmp_path / "arm.xml"
    path.write_text(ARM)
    with pytest.raises(ConfigError) as info:
        mjcf_robot(path, "hnad")
    msg = str(info.value)
    assert msg.startswith("robot.site: got 'hnad'") and "'hand'" in msg and "\n" not in msg


def test_fitted_capsules_enclose_and_are_cached(tmp_path, monkeypatch):
    """Every vertex of a link's geometry is inside its fitted capsules (enclosing by
    construction), and a second read of the arm fits nothing (the cache)."""
    path = tmp_path / "arm.xml"
    path.write_text(ARM.replace('size=".03 .03 .1"', 'size=".031 .032 .1003"'))
    r = mjcf_robot(path, "hand")
    model = r.compiled()
    l1 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "l1")
    fit = {f.body: f for f in r.setup.fits}["l1"]
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    pts = corners * [0.031, 0.032, 0.1003] + [0, 0, 0.1]
    for p in pts:
        d = min(
            np.linalg.norm(
                p
                - (
                    np.array(c.a)
                    + np.clip(
                        ((p - c.a) @ (np.subtract(c.b, c.a)))
                        / max(np.sum(np.subtract(c.b, c.a) ** 2), 1e-30),
                        0,
                        1,
                    )
                    * np.subtract(c.b, c.a)
                )
            )
            - c.radius
            for c in fit.capsules
        )
        assert d <= 1e-9
    assert fit.gap > 0 and fit.volume_ratio > 1
    assert l1 >= 0
    calls = Counter()
    monkeypatch.setattr("mjnmpc.robot.fit.fit_link", lambda *a, **k: calls.update(["fit"]))
    mjcf_robot(path, "hand")
    assert not calls


@pytest.mark.parametrize(
    "attr, value", [('mass=".5"', 'mass="nan"'), ('pos="0 0 .2"', 'pos="0 inf .2"')]
)
def test_nan_or_inf_in_an_attribute_is_one_line(tmp_path, attr, value, capfd):
    """NaN or inf anywhere in the file is refused in one line naming the element and the
    attribute, before MuJoCo reads it (and prints nothing)."""
    path = tmp_path / "arm.xml"
    path.write_text(ARM.replace(attr, value, 1))
    with pytest.raises(ConfigError) as info:
        mjcf_robot(path, "hand")
    msg = str(info.value)
    assert "\n" not in msg and value.split("=")[0] in msg and "finite" in msg, msg
    out, err = capfd.readouterr()
    assert "WARNING" not in out + err


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads every file")
def test_unreadable_file_says_so(tmp_path):
    """A file that cannot be read is 'unreadable', not MuJoCo's 'empty file'."""
    path = tmp_path / "arm.xml"
    path.write_text(ARM)
    path.chmod(0)
    with pytest.raises(ConfigError, match="unreadable"):
        mjcf_robot(path, "hand")


def test_empty_file_is_one_line(tmp_path):
    """An empty file is refused as such."""
    path = tmp_path / "arm.xml"
    path.write_text("")
    with pytest.raises(ConfigError, match="empty"):
        mjcf_robot(path, "hand")


def test_mujoco_warnings_stay_off_the_terminal(tmp_path, capfd):
    """A file MuJoCo compiles with warnings prints nothing: the warnings are captured."""
    from mjnmpc.robot.load import quiet_mujoco

    with quiet_mujoco() as caught:
        m = mujoco.MjModel.from_xml_string(ARM)
        d = mujoco.MjData(m)
        d.qacc_warmstart[:] = np.nan
        d.qpos[0] = np.nan
        mujoco.mj_step(m, d)
    out, err = capfd.readouterr()
    assert caught and "WARNING" not in out + err


def test_fit_link_of_a_sphere_is_the_sphere():
    """A link that is one sphere is fitted by that sphere (a ball capsule of its radius)."""
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="b"><joint/><geom size=".07" pos=".1 0 0"/></body>'
        "</worldbody></mujoco>"
    )
    fit = fit_link(m, 1)
    (c,) = fit.capsules
    assert c.radius == pytest.approx(0.07, rel=1e-6) and np.allclose(c.a, [0.1, 0, 0], atol=1e-6)


def test_the_arm_file_is_parsed_once_per_run(monkeypatch):
    """Over one load_scenario and simulate, the robot's file is parsed once, and MuJoCo
    compiles at most three times: the file as given (to read it), the prepared arm, and the
    plant's scene with its obstacles (#23)."""
    from mjnmpc.api import load_scenario
    from mjnmpc.sim.loop import simulate

    counts: Counter = Counter()

    def counted(owner, name, static):
        orig = getattr(owner, name)

        def wrapper(*a, **k):
            counts[name] += 1
            return orig(*a, **k)

        monkeypatch.setattr(owner, name, staticmethod(wrapper) if static else wrapper)

    for name in ("from_file", "from_string"):
        counted(mujoco.MjSpec, name, True)
    for name in ("from_xml_path", "from_xml_string"):
        counted(mujoco.MjModel, name, True)
    counted(mujoco.MjSpec, "compile", False)
    sc = load_scenario("arm7-workcell", ["duration=0.5", "controller.codegen=false"])
    simulate(sc)
    parses = sum(
        counts[k] for k in ("from_file", "from_string", "from_xml_path", "from_xml_string")
    )
    assert parses == 1, counts
    assert counts["compile"] <= 3, counts


def test_capsules_command_writes_a_picture_and_a_file_to_give_back(toy_urdf, tmp_path, capsys):
    """`mjnmpc capsules` writes the picture, the capsule file and the table; the file, given
    back as the arm's capsules, gives the same capsules without fitting."""
    from mjnmpc.cli import main

    out = tmp_path / "caps"
    assert main(["capsules", "--robot", str(toy_urdf), "--site", "tool0", "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"capsules.png", "capsules.xml", "capsules.json"}
    assert "worst outward gap" in capsys.readouterr().out
    fitted = mjcf_robot(toy_urdf, "tool0")
    given = mjcf_robot(toy_urdf, "tool0", capsules=out / "capsules.xml")
    assert np.allclose(given.capsule_radii, fitted.capsule_radii, atol=1e-6)
    assert np.allclose(
        given.capsule_points(given.home), fitted.capsule_points(fitted.home), atol=1e-6
    )
    assert all(f.source == "file" for f in given.setup.fits)


def test_ik_takes_a_site_or_link(toy_urdf, capsys):
    """`mjnmpc ik X Y Z --robot URDF --site LINK`: every solution puts that link on the point."""
    import json

    from mjnmpc.cli import main
    from mjnmpc.model import robot_model

    model = robot_model(mjcf_robot(toy_urdf, "tool0"))
    target = [round(float(x), 6) for x in model.fk(np.array([0.3, 0.5]))]
    rc = main(["ik", *map(str, target), "--robot", str(toy_urdf), "--site", "tool0", "--json"])
    sols = json.loads(capsys.readouterr().out)
    assert rc == 0 and sols
    for s in sols:
        assert np.linalg.norm(model.fk(np.array(s["q"])) - target) < 1e-5


def test_a_scenario_says_in_one_line_what_was_frozen(tmp_path):
    """Loading a scenario of an arm with fingers warns once, on one line, what was frozen and
    fitted."""
    import warnings

    from mjnmpc.scenario.parse import parse_scenario

    path = tmp_path / "arm.xml"
    path.write_text(ARM)
    data = {
        "duration": 0.5,
        "robot": {"mjcf": str(path), "site": "hand"},
        "initial_joints": [0.0, 0.3],
        "path": {"waypoints": [[0.0591, 0.0, 0.391], [0.0591, 0.01, 0.39]]},
        "controller": {"codegen": False},
    }
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parse_scenario(data)
    lines = [str(w.message) for w in caught if "read as it comes" in str(w.message)]
    assert len(lines) == 1 and "froze fl" in lines[0] and "\n" not in lines[0]


def test_unreadable_file_says_so_even_as_root(tmp_path, monkeypatch):
    """A file the process may not read is 'unreadable' (checked by os.access)."""
    path = tmp_path / "arm.xml"
    path.write_text(ARM)
    monkeypatch.setattr(os, "access", lambda p, mode: False)
    with pytest.raises(ConfigError, match="unreadable"):
        mjcf_robot(path, "hand")
