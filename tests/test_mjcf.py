"""The MJCF is generated from the parameters and the committed files match the generator."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjnmpc import PAPER_ARM, ArmParams
from mjnmpc.robot import arm4dof as mjcf
from mjnmpc.robot.catalog import model_files

ROOT = Path(__file__).resolve().parents[1]


def test_committed_models_match_generator():
    """models/*.xml are exactly what mjnmpc.robot.arm4dof generates from mjnmpc.robot.params."""
    assert (ROOT / "models" / "arm4dof.xml").read_text() == mjcf.robot_xml()
    assert (ROOT / "models" / "scene.xml").read_text() == mjcf.scene_xml()
    files = model_files()
    assert "arm7dof.xml" in files  # the bundled 7-DOF arm, copied from mjnmpc/robots
    for name, text in files.items():
        assert (ROOT / "models" / name).read_text() == text, name


def test_scene_file_compiles_like_standalone():
    """models/scene.xml (with its include) compiles to the same model as the inlined scene."""
    a = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "scene.xml"))
    b = mujoco.MjModel.from_xml_string(mjcf.standalone_scene_xml())
    for attr in (
        "body_mass",
        "body_inertia",
        "dof_armature",
        "dof_damping",
        "actuator_gear",
        "actuator_ctrlrange",
        "geom_size",
        "jnt_axis",
    ):
        np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr))


def test_model_numbers_come_from_params():
    """Masses, inertias, armature, damping and gear in the compiled model equal the parameters."""
    m = mujoco.MjModel.from_xml_string(mjcf.standalone_scene_xml())
    arm = PAPER_ARM
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in mjcf.BODY_NAMES]
    np.testing.assert_allclose(m.body_mass[ids], arm.masses, rtol=0, atol=0)
    np.testing.assert_allclose(
        m.body_inertia[ids[0], 2], 2 / 3 * arm.masses[0] * arm.lengths[0] ** 2
    )
    for k in range(1, 4):
        it = arm.masses[k] * arm.lengths[k] ** 2 / 12
        np.testing.assert_allclose(
            sorted(m.body_inertia[ids[k]]), sorted([arm.axial_inertia, it, it])
        )
    np.testing.assert_allclose(m.dof_armature, arm.motor.armature, rtol=1e-15)
    np.testing.assert_allclose(m.dof_damping, arm.motor.damping, rtol=1e-15)
    np.testing.assert_allclose(m.actuator_gear[:, 0], arm.motor.gain, rtol=1e-15)
    np.testing.assert_allclose(m.actuator_ctrlrange, [[-24, 24]] * 4)
    caps = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in mjcf.COLLISION_GEOMS]
    np.testing.assert_allclose(m.geom_size[caps, 0], arm.capsule_radius)


def test_other_params_change_the_model():
    """A different parameter set gives a different MJCF (nothing is hard-coded)."""
    arm = ArmParams(masses=(1.0, 0.6, 0.4, 0.3), viscous_friction=(0.1, 0, 0, 0))
    m = mujoco.MjModel.from_xml_string(mjcf.standalone_scene_xml(arm))
    upper = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf.BODY_NAMES[1])
    assert m.body_mass[upper] == pytest.approx(0.6)
    assert m.dof_damping[0] == pytest.approx(arm.motor.damping[0] + 0.1)


def test_random_voltages_raise_no_warning():
    """Stepping the scene with pseudo-random in-range voltages triggers no MuJoCo warning."""
    m = mujoco.MjModel.from_xml_string(mjcf.standalone_scene_xml())
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    rng = np.random.default_rng(1)
    lo, hi = m.actuator_ctrlrange.T
    for _ in range(200):
        d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(m, d, 25)
        assert all(w.number == 0 for w in d.warning), [w.number for w in d.warning]
    assert np.all(np.isfinite(d.qpos))
