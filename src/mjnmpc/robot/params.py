"""The paper's robot, once: Tables I-III as frozen, validated dataclasses.

Everything else -- the MJCF in ``models/``, the CasADi model, the NMPC bounds -- is derived from
`ArmParams`. Units are SI throughout; angles are radians except where a name says ``deg``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

from mjnmpc.errors import ConfigError

__all__ = ["ArmParams", "MotorParams", "PAPER_ARM", "N_JOINTS", "FUZZY_BOUNDARY", "PLANT_TIMESTEP"]

N_JOINTS = 4
FUZZY_BOUNDARY = 0.2  # [m] Section V: the boundary region around obstacles (metrics, plots, video)
# [s] MuJoCo's RK4 step, chosen by measurement (#15; `mjnmpc validate`'s timestep row): with the
# paper's motors (mechanical time constant 3.3 s; 0.1 s at the smallest J_m the sweeps use, where
# RK4 is stable up to ~0.28 s) collision-free closed loops agree with a 1 ms step to 1 nm, and run
# ~6x faster. The clearance is checked once a step: every 0.4-1.8 mm of link travel at the
# paper's speeds (0.04-0.18 mm at 1 ms); set plant.timestep = 0.001 where that matters.
PLANT_TIMESTEP = 0.01


def _vec(
    name: str,
    value: Sequence[float],
    *,
    positive: bool = False,
    nonnegative: bool = False,
    n: int = N_JOINTS,
) -> tuple[float, ...]:
    """Validate a length-``n`` vector of finite floats and return it as a tuple."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(name, value, f"a list of {n} numbers") from None
    if arr.ndim != 1 or arr.shape[0] != n:
        raise ConfigError(name, value, f"a list of exactly {n} numbers")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, value, "finite numbers (no NaN or inf)")
    if positive and np.any(arr <= 0):
        raise ConfigError(name, value, "numbers > 0")
    if nonnegative and np.any(arr < 0):
        raise ConfigError(name, value, "numbers >= 0")
    return tuple(float(x) for x in arr)


def _scalar(name: str, value: float, *, positive: bool = False, nonnegative: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(name, value, "a number") from None
    if not math.isfinite(x):
        raise ConfigError(name, value, "a finite number")
    if positive and x <= 0:
        raise ConfigError(name, value, "a number > 0")
    if nonnegative and x < 0:
        raise ConfigError(name, value, "a number >= 0")
    return x


@dataclass(frozen=True)
class MotorParams:
    """Armature-controlled DC servomotors, one per joint (Table III, Eqs. 4-7).

    Attributes:
        R_a: Armature resistance [ohm].
        K_E: Back-EMF constant [V s/rad].
        K_T: Torque constant [N m/A].
        B_m: Motor-shaft viscous damping [N m s/rad].
        J_m: Rotor inertia [kg m^2].
        r: Gear ratio r = theta/theta_m (Eq. 5), e.g. 0.01 for 1:100 [-].
        V_max: Voltage limit, |V_t| <= V_max (Eq. 13) [V].
    """

    R_a: tuple[float, ...] = (6.51, 6.51, 6.51, 6.51)
    K_E: tuple[float, ...] = (0.7, 0.7, 0.7, 0.7)
    K_T: tuple[float, ...] = (0.5, 0.5, 0.5, 0.5)
    B_m: tuple[float, ...] = (64e-4, 64e-4, 64e-4, 64e-4)
    J_m: tuple[float, ...] = (0.2, 0.2, 0.2, 0.2)
    r: tuple[float, ...] = (1 / 100, 1 / 100, 1 / 10, 1 / 10)
    V_max: tuple[float, ...] = (24.0, 24.0, 24.0, 24.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(
                self,
                f.name,
                _vec(
                    f"motor.{f.name}",
                    getattr(self, f.name),
                    positive=f.name != "B_m",
                    nonnegative=True,
                ),
            )

    # Joint-side equivalents of Eq. (7) divided by r^2 (L_a neglected, Eq. 6).
    @property
    def armature(self) -> np.ndarray:
        """Reflected rotor inertia J_m / r^2 [kg m^2]."""
        return np.asarray(self.J_m) / np.asarray(self.r) ** 2

    @property
    def damping(self) -> np.ndarray:
        """Back-EMF plus viscous damping (B_m + K_E K_T / R_a) / r^2 [N m s/rad]."""
        km = np.asarray(self.K_E) * np.asarray(self.K_T) / np.asarray(self.R_a)
        return (np.asarray(self.B_m) + km) / np.asarray(self.r) ** 2

    @property
    def gain(self) -> np.ndarray:
        """Joint torque per volt K_T / (r R_a) [N m/V]."""
        return np.asarray(self.K_T) / (np.asarray(self.r) * np.asarray(self.R_a))

    @property
    def no_load_speed(self) -> np.ndarray:
        """Steady joint speed at +V_max with no load, r K_T V / R_a / (B_m + K_E K_T / R_a) [rad/s]."""
        km = np.asarray(self.K_E) * np.asarray(self.K_T) / np.asarray(self.R_a)
        return (
            np.asarray(self.r)
            * np.asarray(self.K_T)
            * np.asarray(self.V_max)
            / np.asarray(self.R_a)
            / (np.asarray(self.B_m) + km)
        )


@dataclass(frozen=True)
class ArmParams:
    """The 4-DOF spatial arm of Fig. 1 (Tables I and II) with its motors (Table III).

    Conventions (Table I, Eq. 1): the world frame is the DH base frame, at the shoulder, z up.
    Joint 1 turns about z; joints 2-4 turn about the horizontal axis -y of the turned frame, so
    that positive theta_2..4 raise the arm. At theta = 0, links 2-4 lie along +x. Link 1 is the
    vertical column of length l_1 below the shoulder (d_1 = 0 in Table I), so the floor is at
    z = -l_1.

    Attributes:
        lengths: Link lengths l_1..l_4 [m] (Table II).
        masses: Link masses m_1..m_4 [kg] (Table II).
        motor: The DC servomotors (Table III).
        viscous_friction: D_v of Eq. (3), joint side [N m s/rad]. The paper gives no value: 0.
        dry_friction: D_d of Eq. (3), joint side [N m]. The paper gives no value: 0.
        capsule_radius: Radius of the collision capsules on links 2-4 [m]. Not in the paper.
        axial_inertia: Inertia of each rod of links 2-4 about its own axis [kg m^2]; the appendix
            assumes 0, MuJoCo needs a positive value. Included exactly in the derived model.
        max_joint_speed_deg: Eq. (14) bound |theta_dot| <= this [deg/s].
        gravity: Gravitational acceleration [m/s^2].
    """

    lengths: tuple[float, ...] = (1.0, 0.5, 0.4, 0.3)
    masses: tuple[float, ...] = (1.0, 0.5, 0.4, 0.3)
    motor: MotorParams = field(default_factory=MotorParams)
    viscous_friction: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    dry_friction: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    capsule_radius: float = 0.03
    axial_inertia: float = 1e-6
    max_joint_speed_deg: float = 400.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        object.__setattr__(self, "lengths", _vec("arm.lengths", self.lengths, positive=True))
        object.__setattr__(self, "masses", _vec("arm.masses", self.masses, positive=True))
        object.__setattr__(
            self,
            "viscous_friction",
            _vec("arm.viscous_friction", self.viscous_friction, nonnegative=True),
        )
        object.__setattr__(
            self, "dry_friction", _vec("arm.dry_friction", self.dry_friction, nonnegative=True)
        )
        for name in ("capsule_radius", "axial_inertia", "max_joint_speed_deg", "gravity"):
            object.__setattr__(
                self,
                name,
                _scalar(
                    f"arm.{name}", getattr(self, name), positive=name != "gravity", nonnegative=True
                ),
            )
        if not isinstance(self.motor, MotorParams):
            raise ConfigError("arm.motor", self.motor, "a MotorParams")
        if self.capsule_radius >= min(self.lengths[1:]) / 2:
            raise ConfigError(
                "arm.capsule_radius",
                self.capsule_radius,
                f"a number < {min(self.lengths[1:]) / 2} (half the shortest link)",
            )

    @property
    def reach(self) -> float:
        """Distance from the shoulder to the end-effector when stretched, l_2 + l_3 + l_4 [m]."""
        return float(sum(self.lengths[1:]))

    @property
    def max_joint_speed(self) -> float:
        """Eq. (14) bound [rad/s]."""
        return math.radians(self.max_joint_speed_deg)

    def with_mass_scale(self, scale: float) -> ArmParams:
        """A copy with every link mass multiplied by ``scale`` (for model-mismatch studies)."""
        scale = _scalar("mass_scale", scale, positive=True)
        return replace(self, masses=tuple(m * scale for m in self.masses))


PAPER_ARM = ArmParams()
