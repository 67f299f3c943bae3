"""`ArmModel`: the analytic twin of the MuJoCo arm, as CasADi Functions callable with numpy."""

from __future__ import annotations

import hashlib
from typing import Any

import casadi as ca
import numpy as np

from mjnmpc.errors import ConfigError
from mjnmpc.model import dynamics, kinematics
from mjnmpc.model.base import PREDICTORS, Chain
from mjnmpc.model.predictors import ModelBase
from mjnmpc.robot.geometry import capsule_clearance, joint_points_np
from mjnmpc.robot.params import PAPER_ARM, ArmParams

__all__ = ["ArmModel", "PREDICTORS"]


class ArmModel(ModelBase):
    """Kinematics (Eq. 1), dynamics (Eqs. 2, 7) and one-step predictors (Eq. 12, RK4) of the
    paper's arm in closed form: the ``arm4dof`` implementation of `mjnmpc.robot.description.RobotModel`.

    Every ``*_fn`` attribute is a `casadi.Function` over SX, usable inside an NLP; the methods of
    the same name without ``_fn`` (`ModelBase`) take and return numpy arrays.

    Args:
        arm: Robot parameters.
    """

    def __init__(self, arm: ArmParams = PAPER_ARM) -> None:
        if not isinstance(arm, ArmParams):
            raise ConfigError("arm", arm, "an ArmParams")
        self.arm = arm
        # -- the robot seam (mjnmpc.robot.description.RobotModel) --
        self.nq = 4
        self.hinge = np.ones(4, dtype=bool)
        self.position_limits = None  # the paper gives no joint ranges (Table I)
        self.capsule_radii = np.full(3, arm.capsule_radius)  # links 2-4
        vmax = np.asarray(arm.motor.V_max)
        self.ctrl_range = np.stack([-vmax, vmax], axis=1)  # Eq. (13)
        self.max_joint_speed: np.ndarray | None = (
            None  # the controller's max_joint_speed_deg (Eq. 14)
        )
        self.armature = np.asarray(arm.motor.armature)
        self.home = np.array([0.0, 0.6, -1.0, 0.2])  # elbow up, the IK's default start
        self.key = "arm4dof-" + hashlib.sha256(repr(arm).encode()).hexdigest()[:16]
        q = ca.SX.sym("q", 4)
        qd = ca.SX.sym("qd", 4)
        v = ca.SX.sym("v", 4)
        self.fk_fn = ca.Function("fk", [q], [kinematics.end_effector(arm, q)], ["q"], ["p"])
        self.points_fn = ca.Function(
            "points", [q], [kinematics.joint_points(arm, q)], ["q"], ["points"]
        )
        self.jacobian_fn = ca.Function(
            "ee_jacobian", [q], [ca.jacobian(kinematics.end_effector(arm, q), q)], ["q"], ["J"]
        )
        # The reference derivation (kinetic and potential energy of every rigid body)...
        self.lagrangian_mass_fn = ca.Function("M_lagrange", [q], [dynamics.mass_matrix(arm, q)])
        self.lagrangian_bias_fn = ca.Function(
            "bias_lagrange", [q, qd], [dynamics.bias_forces(arm, q, qd)]
        )
        # ...and the closed form used everywhere else (equal to it, tested; ~10x cheaper).
        m = ca.cse(dynamics.mass_matrix_closed_form(arm, q))
        self.mass_fn = ca.Function("M", [q], [m], ["q"], ["M"])
        g = dynamics.gravity_forces_closed_form(arm, q)
        self.gravity_fn = ca.Function("G", [q], [g], ["q"], ["G"])
        c = ca.cse(dynamics.coriolis_forces(arm, q, qd, closed_form=True))
        self.coriolis_fn = ca.Function("C", [q, qd], [c], ["q", "qd"], ["C"])
        self.bias_fn = ca.Function("bias", [q, qd], [c + g], ["q", "qd"], ["bias"])
        qdd = ca.cse(dynamics.joint_acceleration(arm, q, qd, v, m=m, bias=c + g))
        self.qdd_fn = ca.Function("qdd", [q, qd, v], [qdd], ["q", "qd", "v"], ["qdd"])
        x = ca.vertcat(q, qd)
        self.ode_fn = ca.Function("ode", [x, v], [ca.vertcat(qd, qdd)], ["x", "v"], ["xdot"])
        self.appendix_mass_fn = ca.Function(
            "M_appendix", [q], [dynamics.appendix_mass_matrix(arm, q)]
        )
        self.appendix_gravity_fn = ca.Function(
            "G_appendix", [q], [dynamics.appendix_gravity(arm, q)]
        )
        self.appendix_coriolis_fn = ca.Function(
            "C_appendix", [q, qd], [dynamics.appendix_coriolis(arm, q, qd)]
        )

    # -- the robot seam -----------------------------------------------------------------------
    def tool_and_capsules(self, q: Any) -> Any:
        """The end-effector (Eq. 1) and the capsule axes of links 2-4 (shoulder-elbow,
        elbow-wrist, wrist-end-effector), as SX."""
        pts = self.points_fn(q)
        return pts[:, 3], [(pts[:, k], pts[:, k + 1]) for k in range(3)]

    def chain(self, q: Any) -> Chain:
        """The kinematic tree of Table I (`Chain`): joint 1 about the base's z, joints 2-4
        about the rotated -y, (sin q1, -cos q1, 0), through the shoulder, elbow and wrist
        (positive angles raise the arm, `mjnmpc.model.kinematics`); the points of
        `tool_and_capsules`."""
        pts = self.points_fn(q)
        pitch = ca.vertcat(ca.sin(q[0]), -ca.cos(q[0]), 0)
        return Chain(
            kinds=("hinge",) * 4,
            parent=(-1, 0, 1, 2),
            axes=[ca.SX(ca.DM([0, 0, 1])), pitch, pitch, pitch],
            origins=[pts[:, 0], pts[:, 0], pts[:, 1], pts[:, 2]],
            site=(3, pts[:, 3]),
            capsules=[
                (1, pts[:, 0], pts[:, 1]),
                (2, pts[:, 1], pts[:, 2]),
                (3, pts[:, 2], pts[:, 3]),
            ],
        )

    def hold(self, q: Any) -> np.ndarray:
        """Gravity-compensating voltages V = G(theta) / (K_T/(r R_a)) [V]."""
        return np.asarray(self.gravity_fn(q)).ravel() / self.arm.motor.gain

    def fk_np(self, q: Any) -> np.ndarray:
        """End-effector positions (..., 3) for joint angles (..., 4), vectorised numpy."""
        return joint_points_np(self.arm, q)[..., 3, :]

    def capsule_points(self, q: Any) -> np.ndarray:
        """Capsule axis end points (..., 3, 2, 3) for joint angles (..., 4)."""
        pts = joint_points_np(self.arm, q)
        return np.stack([pts[..., :-1, :], pts[..., 1:, :]], axis=-2)

    def clearance_np(self, q: Any, centre: Any, radius: Any) -> float:
        """Minimum signed capsule-sphere distance at ``q`` [m]."""
        return float(capsule_clearance(self.arm, joint_points_np(self.arm, q), centre, radius))

    # -- numpy conveniences ------------------------------------------------------------------
    def points(self, q: Any) -> np.ndarray:
        """Shoulder, elbow, wrist and end-effector positions, shape (4, 3) [m]."""
        return np.asarray(self.points_fn(q)).T

    # -- predictors (the rest in `Predictors`) -----------------------------------------------
    def eq12_step_expr(self, q: Any, v: Any, dt: float) -> Any:
        """The paper's Eq. (12): theta(k+1) = f_d(theta(k), V(k)) with theta_dot ~ dtheta / T.

        With theta the only state, Eq. (7)'s inertia term cannot be kept, so this is its
        quasi-static reading: (B_m + K_E K_T/R_a)/r^2 (theta(k+1) - theta(k))/T
        = K_T/(r R_a) V - G(theta(k)) (C, D and the rotor inertia neglected).
        """
        mot = self.arm.motor
        damping = ca.DM(mot.damping) + ca.DM(self.arm.viscous_friction)
        return q + dt * (ca.DM(mot.gain) * v - self.gravity_fn(q)) / damping
