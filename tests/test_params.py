"""Parameter validation: bad values name the field."""

import dataclasses

import numpy as np
import pytest

from mjnmpc import PAPER_ARM, ArmParams, ConfigError, MotorParams


def test_paper_values_are_tables_ii_and_iii():
    """The defaults are the paper's Tables II and III."""
    assert PAPER_ARM.lengths == (1.0, 0.5, 0.4, 0.3)
    assert PAPER_ARM.masses == (1.0, 0.5, 0.4, 0.3)
    m = PAPER_ARM.motor
    assert m.R_a == (6.51,) * 4 and m.K_E == (0.7,) * 4 and m.K_T == (0.5,) * 4
    assert m.r == (0.01, 0.01, 0.1, 0.1) and m.V_max == (24.0,) * 4
    assert PAPER_ARM.reach == pytest.approx(1.2)


def test_joint_side_motor_constants():
    """Eq. (7)/r^2: armature J_m/r^2, damping (B_m + K_E K_T/R_a)/r^2, gain K_T/(r R_a)."""
    m = PAPER_ARM.motor
    np.testing.assert_allclose(m.armature, [2000, 2000, 20, 20])
    np.testing.assert_allclose(m.damping[0], (64e-4 + 0.35 / 6.51) * 1e4)
    np.testing.assert_allclose(m.gain[2], 0.5 / (0.1 * 6.51))
    np.testing.assert_allclose(m.no_load_speed[:2], 0.30638, rtol=1e-4)


def test_negative_mass_names_the_field():
    """A negative mass is rejected with the field's name."""
    with pytest.raises(ConfigError, match=r"arm\.masses"):
        ArmParams(masses=(1.0, -0.5, 0.4, 0.3))


def test_zero_gear_ratio_names_the_field():
    """A zero gear ratio is rejected with the field's name."""
    with pytest.raises(ConfigError, match=r"motor\.r.*> 0"):
        MotorParams(r=(0.01, 0.0, 0.1, 0.1))


def test_wrong_length_vector_names_the_field():
    """A vector of the wrong length is rejected with the field's name."""
    with pytest.raises(ConfigError, match=r"arm\.lengths.*exactly 4"):
        ArmParams(lengths=(1.0, 0.5, 0.4))


def test_nan_is_rejected():
    """NaN is not a parameter."""
    with pytest.raises(ConfigError, match="finite"):
        MotorParams(K_T=(0.5, float("nan"), 0.5, 0.5))


def test_params_are_frozen():
    """Parameters cannot be changed after construction."""
    with pytest.raises(dataclasses.FrozenInstanceError):
        PAPER_ARM.capsule_radius = 0.1  # type: ignore[misc]
