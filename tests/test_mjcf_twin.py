"""The MJCF twin equals MuJoCo and the closed-form ArmModel, and refuses what it cannot model."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjnmpc.errors import ConfigError
from mjnmpc.model import ArmModel
from mjnmpc.model.dynamics import DRY_FRICTION_SMOOTHING
from mjnmpc.model.mjcf_twin import MjcfTwin, derive_twin

ARM_XML = Path(__file__).parents[1] / "models" / "arm4dof.xml"

# A 5-joint tree with everything the twin claims to handle: mixed axes, a slide, two joints in one
# body (the first with an off-centre anchor), a branch (link3 and link4 both ride on link2), body
# quats, offset and rotated inertials (one fullinertia), a welded body with mass, hinges with
# `ref`, armature, damping, motors declared out of joint order with different gears and
# ctrlranges, an offset site, collision capsules by fromto and by pos/quat/size, and things that
# are not the arm (floor, obstacle, mocap body, base plate).
MIXED_XML = """
<mujoco model="mixed">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0.3 -0.2 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" pos="0 0 -0.5"/>
    <geom name="obstacle" type="capsule" size="0.05" fromto="0.5 0.5 0 0.5 0.5 1"/>
    <body name="target" mocap="true" pos="0.3 0 0.4"><geom type="sphere" size="0.02"/></body>
    <body name="base_link" pos="0.05 -0.02 0.1" quat="0.9 0.1 0.2 0.3">
      <geom name="base_plate" type="cylinder" size="0.1 0.01"/>
      <body name="link1" pos="0 0 0.05" quat="0.8 0 0.6 0">
        <joint name="j1" axis="0 0 1" armature="0.02" damping="0.3" range="-2 2"/>
        <inertial pos="0.01 0.02 0.1" quat="0.7 0.1 -0.7 0.1" mass="1.3"
                  diaginertia="0.02 0.03 0.04"/>
        <geom name="link1_collision" type="capsule" size="0.04" fromto="0 0 0 0 0 0.2"/>
        <body name="link2" pos="0.02 0.01 0.2" quat="0.5 0.5 -0.5 0.5">
          <joint name="j2" axis="0.3 0.5 0.81" pos="0.02 0 0.01" armature="0.015" damping="0.2"/>
          <joint name="j3" type="slide" axis="1 0 0.2" armature="0.5" damping="4" range="-0.1 0.1"/>
          <inertial pos="0.15 0.01 -0.02" mass="0.8"
                    fullinertia="0.004 0.02 0.021 0.0005 -0.0003 0.0002"/>
          <geom name="link2_collision" type="capsule" size="0.03" fromto="0 0 0 0.3 0.02 0"/>
          <geom name="link2_visual" type="capsule" size="0.035" fromto="0 0 0 0.3 0.02 0"
                contype="0" conaffinity="0"/>
          <body name="link3" pos="0.3 0.02 0" quat="0.96 0 0 0.28">
            <joint name="j4" axis="0 1 0" ref="0.4" armature="0.01" damping="0.1"/>
            <inertial pos="0.12 0 0.01" quat="0.9 0.3 0.1 -0.3" mass="0.5"
                      diaginertia="0.002 0.006 0.007"/>
            <geom name="link3_collision" type="capsule" size="0.025 0.1" pos="0.12 0 0"
                  quat="0.7071067811865476 0 0.7071067811865476 0" contype="0" conaffinity="1"/>
          </body>
          <body name="link4" pos="0.3 0.02 0.05" quat="0.6 0.8 0 0">
            <joint name="j5" axis="-0.6 0.8 0" ref="-0.3" armature="0.005" damping="0.05"/>
            <inertial pos="0.05 0.01 0" mass="0.3" diaginertia="0.0004 0.001 0.0011"/>
            <body name="tool_link" pos="0.1 0 0.02" quat="0.9 0 0.1 0.2">
              <inertial pos="0.02 0 0.01" quat="0.8 0.2 0.4 0.4" mass="0.2"
                        diaginertia="0.0001 0.0002 0.00025"/>
              <geom name="tool_collision" type="capsule" size="0.015"
                    fromto="0 0 0 0.06 0.01 0.03"/>
              <site name="tool_site" pos="0.07 0.01 0.04"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m4" joint="j4" gear="3" ctrlrange="-2 2"/>
    <motor name="m1" joint="j1" gear="40" ctrlrange="-1 1"/>
    <motor name="m3" joint="j3" gear="12"/>
    <motor name="m5" joint="j5" gear="0.7" ctrlrange="-5 5"/>
    <motor name="m2" joint="j2" gear="25" ctrlrange="-1.5 1.5"/>
  </actuator>
</mujoco>
"""


def chain_xml(n: int = 7) -> str:
    """An n-joint serial chain with non-coordinate axes, body quats and rotated inertials."""
    rng = np.random.default_rng(7)
    fmt = lambda xs: " ".join(repr(float(x)) for x in xs)
    body, close = "", ""
    for i in range(n):
        quat = rng.normal(size=4)
        axis = rng.normal(size=3)
        iquat = rng.normal(size=4)
        a, b = rng.uniform(0.005, 0.02, 2)
        inertia = (a, b, rng.uniform(max(a, b), a + b))
        body += f"""
      <body name="link{i + 1}" pos="{fmt(rng.uniform(-0.1, 0.2, 3))}" quat="{fmt(quat)}">
        <joint name="j{i + 1}" axis="{fmt(axis)}" armature="0.1" damping="{0.5 + i}"/>
        <inertial pos="{fmt(rng.uniform(-0.05, 0.1, 3))}" quat="{fmt(iquat)}"
                  mass="{1.5 - 0.1 * i}" diaginertia="{fmt(inertia)}"/>
        <geom name="link{i + 1}_collision" type="capsule" size="0.03" fromto="0 0 0 0.1 0 0.05"/>"""
        close = "\n      </body>" + close
    motors = "\n".join(
        f'    <motor name="a{i + 1}" joint="j{i + 1}" gear="{50 - 5 * i}" ctrlrange="-1 1"/>'
        for i in range(n)
    )
    return f"""<mujoco model="chain{n}">
  <compiler angle="radian"/>
  <worldbody>{body}
        <site name="ee_site" pos="0.1 0 0.05"/>{close}
  </worldbody>
  <actuator>
{motors}
  </actuator>
</mujoco>"""


def _full_mass(m, d) -> np.ndarray:
    dst = np.zeros((m.nv, m.nv))
    try:
        mujoco.mj_fullM(m, d, dst)  # MuJoCo 4: (m, d, dst)
    except TypeError:
        mujoco.mj_fullM(m, dst, d.qM)  # MuJoCo 3: (m, dst, qM)
    return dst


def _rel(a, b) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def _compare_with_mujoco(m, twin: MjcfTwin, states) -> dict:
    """Largest error of each twin quantity against MuJoCo over ``states`` (q, qd, ctrl).

    Positions and the Jacobian are absolute; M, bias and qdd relative to their largest entry.
    M is compared links only, mj_fullM - diag(armature) against the twin's M, which is stricter
    than M + diag(armature) against mj_fullM when the armature dominates (arm4dof: 2000 kg m^2).
    """
    d = mujoco.MjData(m)
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, twin.site)
    gids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in twin.capsule_geoms]
    half = m.geom_size[gids, 1]
    err = dict.fromkeys(("fk", "jac", "mass", "bias", "qdd", "caps"), 0.0)
    for q, qd, u in states:
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, qd, twin.to_mujoco_ctrl(u)
        mujoco.mj_forward(m, d)
        jac = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jac, None, sid)
        links = _full_mass(m, d) - np.diag(twin.armature)
        z = d.geom_xmat[gids].reshape(-1, 3, 3)[:, :, 2]
        caps = np.stack(
            [d.geom_xpos[gids] + half[:, None] * z, d.geom_xpos[gids] - half[:, None] * z], axis=1
        )
        for key, value in (
            ("fk", np.abs(twin.fk(q) - d.site_xpos[sid]).max()),
            ("jac", np.abs(twin.jacobian(q) - jac).max()),
            ("mass", _rel(twin.mass(q), links)),
            ("bias", _rel(twin.bias(q, qd), d.qfrc_bias)),
            ("qdd", _rel(twin.qdd(q, qd, u), d.qacc)),
            ("caps", np.abs(twin.capsule_points(q) - caps).max(initial=0.0)),
        ):
            err[key] = max(err[key], float(value))
    return err


def _states(twin: MjcfTwin, n: int, ctrl_scale: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    lim = np.where(np.isfinite(twin.ctrl_range), twin.ctrl_range, [-ctrl_scale, ctrl_scale])
    return [
        (
            rng.uniform(-np.pi, np.pi, twin.nq),
            rng.uniform(-3, 3, twin.nq),
            rng.uniform(lim[:, 0], lim[:, 1]),
        )
        for _ in range(n)
    ]


MUJOCO_TOL = {"fk": 1e-12, "jac": 1e-12, "mass": 1e-10, "bias": 1e-8, "qdd": 1e-8, "caps": 1e-12}


@pytest.fixture(scope="module")
def arm():
    m = mujoco.MjModel.from_xml_path(str(ARM_XML))
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return m, derive_twin(m)


@pytest.fixture(scope="module")
def mixed():
    m = mujoco.MjModel.from_xml_string(MIXED_XML)
    # Contacts and joint limits are constraints: the twin models the unconstrained arm.
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
    return m, derive_twin(m, "tool_site", source="mixed.xml")


def test_arm4dof_equals_mujoco(arm):
    """On arm4dof.xml (50 random states), FK, Jacobian, M, bias, qdd and capsules equal MuJoCo."""
    m, twin = arm
    err = _compare_with_mujoco(m, twin, _states(twin, 50, 24.0))
    for key, tol in MUJOCO_TOL.items():
        assert err[key] <= tol, (key, err[key])


def test_arm4dof_equals_closed_form(arm):
    """The twin of arm4dof.xml is the closed-form ArmModel to 1e-12 (FK, capsules, M, bias, qdd)."""
    _, twin = arm
    am = ArmModel()
    assert twin.joint_types == ("hinge",) * 4
    assert twin.capsule_geoms == ("upper_arm_collision", "forearm_collision", "hand_collision")
    np.testing.assert_array_equal(twin.capsule_radii, [0.03] * 3)
    for q, qd, u in _states(twin, 50, 24.0, seed=1):
        assert np.abs(twin.fk(q) - am.fk(q)).max() <= 1e-12
        pts = am.points(q)
        caps = twin.capsule_points(q)
        assert np.abs(caps[:, 0] - pts[:-1]).max() <= 1e-12  # capsule k: from points[k] ...
        assert np.abs(caps[:, 1] - pts[1:]).max() <= 1e-12  # ... to points[k + 1]
        assert _rel(twin.mass(q), am.mass(q)) <= 1e-12
        assert _rel(twin.bias(q, qd), am.bias(q, qd)) <= 1e-12
        assert _rel(twin.qdd(q, qd, u), am.qdd(q, qd, u)) <= 1e-12


def test_mixed_tree_equals_mujoco(mixed):
    """A 5-joint tree (mixed axes, slide, two joints in a body, ref, offsets) equals MuJoCo."""
    m, twin = mixed
    err = _compare_with_mujoco(m, twin, _states(twin, 30, 10.0, seed=2))
    for key, tol in MUJOCO_TOL.items():
        assert err[key] <= tol, (key, err[key])


def test_mixed_tree_reads_the_model(mixed):
    """Names, types, ranges, gears and capsules are read in joint order; non-arm geoms excluded."""
    m, twin = mixed
    assert twin.nq == 5
    assert twin.joint_names == ("j1", "j2", "j3", "j4", "j5")
    assert twin.joint_types == ("hinge", "hinge", "slide", "hinge", "hinge")
    assert twin.actuator_names == ("m1", "m2", "m3", "m4", "m5")
    np.testing.assert_array_equal(twin.actuator_ids, [1, 4, 2, 0, 3])
    np.testing.assert_array_equal(twin.gear, [40, 25, 12, 3, 0.7])
    np.testing.assert_array_equal(
        twin.ctrl_range, [[-1, 1], [-1.5, 1.5], [-np.inf, np.inf], [-2, 2], [-5, 5]]
    )
    np.testing.assert_array_equal(twin.joint_ranges[[0, 2]], [[-2, 2], [-0.1, 0.1]])
    assert np.isinf(twin.joint_ranges[[1, 3, 4]]).all()
    np.testing.assert_array_equal(twin.armature, [0.02, 0.015, 0.5, 0.01, 0.005])
    np.testing.assert_array_equal(twin.damping, [0.3, 0.2, 4, 0.1, 0.05])
    np.testing.assert_array_equal(twin.gravity, [0.3, -0.2, -9.81])
    assert twin.capsule_geoms == (
        "link1_collision",
        "link2_collision",
        "link3_collision",
        "tool_collision",
    )
    np.testing.assert_array_equal(twin.capsule_radii, [0.04, 0.03, 0.025, 0.015])
    np.testing.assert_allclose(m.qpos0[[3, 4]], [0.4, -0.3])  # the refs are MuJoCo's qpos0
    q = np.full(5, 0.3)
    assert twin.mass(q)[3, 4] == 0 and twin.mass(q)[4, 3] == 0  # sibling branches do not couple


def test_gravity_is_bias_at_rest(mixed):
    """G(q) equals the bias forces at zero velocity."""
    _, twin = mixed
    for q, _, _ in _states(twin, 5, 1.0, seed=3):
        np.testing.assert_allclose(
            twin.gravity_torques(q), twin.bias(q, np.zeros(5)), rtol=0, atol=1e-12
        )


def test_fromto_maps_from_to_the_first_end():
    """A fromto capsule's first end point is `from` and its second `to`."""
    xml = """<mujoco><worldbody><body><joint name="j"/>
      <geom name="c" type="capsule" size="0.01" fromto="0.1 0.2 0.3 0.4 0.6 0.9"/>
      <site name="ee_site"/></body></worldbody>
      <actuator><motor joint="j"/></actuator></mujoco>"""
    twin = derive_twin(mujoco.MjModel.from_xml_string(xml))
    np.testing.assert_allclose(
        twin.capsule_points([0.0])[0], [[0.1, 0.2, 0.3], [0.4, 0.6, 0.9]], rtol=0, atol=1e-15
    )


def test_frictionloss_enters_qdd_smoothed():
    """frictionloss enters qdd as frictionloss * tanh(qd / DRY_FRICTION_SMOOTHING)."""
    xml = MIXED_XML.replace('damping="0.3"', 'damping="0.3" frictionloss="0.7"')
    twin = derive_twin(mujoco.MjModel.from_xml_string(xml), "tool_site")
    np.testing.assert_array_equal(twin.frictionloss, [0.7, 0, 0, 0, 0])
    for q, qd, u in _states(twin, 5, 10.0, seed=4):
        rhs = (
            twin.gear * u
            - twin.damping * qd
            - twin.bias(q, qd)
            - twin.frictionloss * np.tanh(qd / DRY_FRICTION_SMOOTHING)
        )
        want = np.linalg.solve(twin.mass(q) + np.diag(twin.armature), rhs)
        assert _rel(twin.qdd(q, qd, u), want) <= 1e-12


def test_ode_is_velocity_and_qdd(mixed):
    """ode_fn(x, ctrl) stacks qd on qdd."""
    _, twin = mixed
    q, qd, u = _states(twin, 1, 10.0, seed=5)[0]
    xdot = np.asarray(twin.ode_fn(np.concatenate([q, qd]), u)).ravel()
    np.testing.assert_array_equal(xdot[:5], qd)
    np.testing.assert_allclose(xdot[5:], twin.qdd(q, qd, u), rtol=1e-14, atol=0)


def test_chain7_equals_mujoco_and_stays_cheap():
    """The 7-joint chain equals MuJoCo, and its ode_fn keeps its measured instruction count."""
    m = mujoco.MjModel.from_xml_string(chain_xml(7))
    twin = derive_twin(m)
    err = _compare_with_mujoco(m, twin, _states(twin, 10, 1.0, seed=6))
    for key, tol in MUJOCO_TOL.items():
        assert err[key] <= tol, (key, err[key])
    # Measured 2858 instructions (CasADi 3.8.2); the bound leaves ~2x headroom.
    assert twin.ode_fn.n_instructions() <= 5700


def _three_joint_xml(first: str, second_axis: str) -> str:
    # c and d turn about one axis: only their armature keeps M + diag(armature) regular.
    return f"""<mujoco><compiler angle="radian"/><default><joint armature="0.01"/></default>
      <worldbody><body pos="0 0 0.1"><joint name="a" type="{first}" axis="0 1 0"/>
        <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
        <body pos="0.5 0 0"><joint name="b" axis="{second_axis}" ref="0.2"/>
          <inertial pos="0.1 0.02 0" mass="1" diaginertia="0.01 0.02 0.02"/>
          <body pos="0.3 0.1 0"><joint name="c" axis="0 0 1"/><joint name="d" axis="0 0 1"/>
            <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
            <site name="ee_site" pos="0.1 0 0"/></body></body></body></worldbody>
      <actuator><motor joint="a"/><motor joint="b"/><motor joint="c"/><motor joint="d"/></actuator>
    </mujoco>"""


@pytest.mark.parametrize("first", ["hinge", "slide"])
@pytest.mark.parametrize("axis", ["0 1 0", "0 -1 0", "1e-9 1 0", "0.3 0.4 0.5"])
def test_axis_geometries_equal_mujoco(first, axis):
    """Parallel, antiparallel, nearly parallel, skew and coincident axes all equal MuJoCo."""
    m = mujoco.MjModel.from_xml_string(_three_joint_xml(first, axis))
    twin = derive_twin(m)
    err = _compare_with_mujoco(m, twin, _states(twin, 5, 1.0, seed=8))
    for key, tol in MUJOCO_TOL.items():
        assert err[key] <= tol, (key, err[key])


def random_tree_xml(seed: int) -> str:
    """A random tree: branches, 0-3 joints per body (hinge or slide, some sharing an axis),
    anchors, refs, body quats, rotated inertials, actuators in random order."""
    rng = np.random.default_rng(seed)
    fmt = lambda xs: " ".join(repr(float(x)) for x in xs)
    count = [0]

    def body(depth: int) -> str:
        quat = rng.normal(size=4) if rng.random() < 0.6 else [1, 0, 0, 0]
        out = f'<body pos="{fmt(rng.uniform(-0.2, 0.2, 3))}" quat="{fmt(quat)}">'
        axis = None
        for _ in range(rng.choice([0, 1, 1, 1, 2, 3]) if depth else 1):
            kind = "slide" if rng.random() < 0.25 else "hinge"
            if axis is None or rng.random() > 0.3:
                axis = [0, 1, 0] if rng.random() < 0.3 else rng.normal(size=3)
            anchor = rng.uniform(-0.05, 0.05, 3) if rng.random() < 0.5 else np.zeros(3)
            ref = rng.uniform(-1, 1) if rng.random() < 0.3 else 0.0
            out += (
                f'<joint name="j{count[0]}" type="{kind}" axis="{fmt(axis)}" '
                f'pos="{fmt(anchor)}" ref="{ref!r}" armature="0.01" damping="0.1"/>'
            )
            count[0] += 1
        a, b = rng.uniform(0.005, 0.02, 2)
        out += (
            f'<inertial pos="{fmt(rng.uniform(-0.1, 0.1, 3))}" quat="{fmt(rng.normal(size=4))}"'
            f' mass="{rng.uniform(0.2, 2)!r}" '
            f'diaginertia="{fmt([a, b, rng.uniform(max(a, b), a + b)])}"/>'
        )
        out += (
            f'<geom name="g{count[0]}_{depth}_{rng.integers(10**9)}" type="capsule" '
            f'size="0.02" fromto="{fmt(rng.uniform(-0.1, 0.1, 6))}"/>'
        )
        if depth < 4:
            out += "".join(body(depth + 1) for _ in range(rng.choice([1, 1, 1, 2])))
        return out + "</body>"

    tree = body(0).replace("</body>", '<site name="ee_site" pos="0.05 0.02 0.01"/></body>', 1)
    motors = "".join(
        f'<motor joint="j{i}" gear="{rng.uniform(1, 5)!r}"/>' for i in rng.permutation(count[0])
    )
    return (
        f'<mujoco><compiler angle="radian"/><worldbody>{tree}</worldbody>'
        f"<actuator>{motors}</actuator></mujoco>"
    )


@pytest.mark.parametrize("seed", range(8))
def test_random_trees_equal_mujoco(seed):
    """Random trees (branches, several joints per body, slides, refs) equal MuJoCo."""
    m = mujoco.MjModel.from_xml_string(random_tree_xml(seed))
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    twin = derive_twin(m)
    err = _compare_with_mujoco(m, twin, _states(twin, 5, 1.0, seed=seed))
    for key, tol in MUJOCO_TOL.items():
        assert err[key] <= tol, (key, err[key])


# -- out of scope: one line naming the element ------------------------------------------------


def _arm_with(body: str = "", actuators: str = "", extra: str = "") -> str:
    return f"""<mujoco><worldbody><body name="b1"><joint name="j1"/><geom size="0.1"/>
      <site name="ee_site"/>{body}</body></worldbody>
      <actuator><motor name="a1" joint="j1"/>{actuators}</actuator>{extra}</mujoco>"""


REFUSED = {
    "ball joint": (
        _arm_with('<body name="b2"><joint name="jb" type="ball"/><geom size="0.1"/></body>'),
        "joint 'jb'",
        "ball",
    ),
    "free joint": (
        """<mujoco><worldbody><body name="floating"><freejoint name="root"/>
        <geom size="0.1"/><site name="ee_site"/></body></worldbody></mujoco>""",
        "joint 'root'",
        "free",
    ),
    "tendon": (
        _arm_with(
            '<body name="b2"><joint name="j2"/><geom size="0.1"/></body>',
            '<motor joint="j2"/>',
            '<tendon><fixed name="coupling"><joint joint="j1" coef="1"/>'
            '<joint joint="j2" coef="-1"/></fixed></tendon>',
        ),
        "tendons",
        "['coupling']",
    ),
    "equality": (
        _arm_with(
            '<body name="b2"><joint name="j2"/><geom size="0.1"/></body>',
            '<motor joint="j2"/>',
            '<equality><joint name="mimic" joint1="j1" joint2="j2"/></equality>',
        ),
        "equality",
        "['mimic']",
    ),
    "damper actuator": (
        _arm_with(
            '<body name="b2"><joint name="j2"/><geom size="0.1"/></body>',
            '<damper name="brake" joint="j2" kv="1" ctrlrange="0 1"/>',
        ),
        "actuator 'brake'",
        "<damper>",
    ),
    "integrating actuator": (
        _arm_with(
            '<body name="b2"><joint name="j2"/><geom size="0.1"/></body>',
            '<intvelocity name="integ" joint="j2" kp="10" actrange="-1 1"/>',
        ),
        "actuator 'integ'",
        "<intvelocity>",
    ),
    "site actuator": (
        _arm_with("", '<motor name="thruster" site="ee_site"/>'),
        "actuator 'thruster'",
        "site",
    ),
    "joint without actuator": (
        _arm_with('<body name="b2"><joint name="idle"/><geom size="0.1"/></body>'),
        "joint 'idle'",
        "got []",
    ),
    "joint with two actuators": (
        _arm_with("", '<motor name="a2" joint="j1"/>'),
        "joint 'j1'",
        "['a1', 'a2']",
    ),
    "missing site": (_arm_with().replace('name="ee_site"', 'name="tcp"'), "site", "'tcp'"),
    "unnamed capsule": (
        _arm_with('<geom type="capsule" size="0.01" fromto="0 0 0 0 0 1"/>'),
        "collision capsule",
        "name",
    ),
    "no joints": (
        "<mujoco><worldbody><site name='ee_site'/></worldbody></mujoco>",
        "joints",
        "at least one",
    ),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_out_of_scope_is_refused_in_one_line(case):
    """Out-of-scope MJCFs raise a one-line ConfigError naming the element."""
    xml, element, detail = REFUSED[case]
    with pytest.raises(ConfigError) as info:
        derive_twin(mujoco.MjModel.from_xml_string(xml), source="bad.xml")
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith("bad.xml: ")
    assert element in msg and detail in msg, msg
