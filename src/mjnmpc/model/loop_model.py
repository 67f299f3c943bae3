"""The planner's model of an arm held by the plant's joint-impedance loop (a ``loop`` drive,
`mjnmpc.robot.actuators`): the commands are the loop's set-points r [rad or m].

The plant compensates the arm's own dynamics at every physics step, so each joint's
acceleration is exactly a = omega^2 (r - q) - 2 zeta omega qd, and MuJoCo integrates it as
qd+ = qd + h a, q+ = q + h qd+ (semi-implicit Euler, h the physics step). Over a period of k
steps with r held, that is the linear map x+ = A^k x + (sum_i A^i) B r per joint, which
`LoopModel.step_fn` builds exactly: no substeps, no stiffness, and the same for every arm
whatever its inertias, damping and actuators. The tool, the capsules, M and C + G are the
derived twin's (`mjnmpc.model.mjcf_twin`), for the cost, `mjnmpc validate` and the torque check.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.errors import ConfigError
from mjnmpc.model.base import PREDICTORS
from mjnmpc.model.mjcf_model import MjcfModel
from mjnmpc.model.mjcf_twin import MjcfTwin, derive_twin

__all__ = ["LoopModel", "loop_matrices"]


def loop_matrices(omega: float, zeta: float, h: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(A^k, sum_i A^i B) of one joint's loop over ``steps`` physics steps of ``h`` [s]:
    (q, qd) after the period = A^k (q, qd) + (sum_i A^i B) r."""
    w2, c = omega * omega, 2 * zeta * omega
    # v+ = v + h (w2 (r - q) - c v); q+ = q + h v+
    A = np.array([[1 - h * h * w2, h - c * h * h], [-h * w2, 1 - c * h]])
    B = np.array([h * h * w2, h * w2])
    Ak, Bk = np.eye(2), np.zeros(2)
    for _ in range(steps):
        Ak, Bk = A @ Ak, A @ Bk + B
    return Ak, Bk


class LoopModel(MjcfModel):
    """`RobotModel` of a loop-driven MJCF arm (see the module's notes).

    Args:
        twin: The derived twin (kinematics, capsules, M, C + G).
        drive: The arm's `mjnmpc.robot.actuators.Drive` (omega, zeta, the physics step, the
            set-point range).
        max_joint_speed: As `MjcfModel`.
        key: As `MjcfModel`.
        home: As `MjcfModel`.
    """

    def __init__(
        self,
        twin: MjcfTwin,
        drive: Any,
        *,
        max_joint_speed: ArrayLike | None = None,
        key: str = "",
        home: ArrayLike | None = None,
    ) -> None:
        super().__init__(twin, max_joint_speed=max_joint_speed, key=key, home=home)
        self.drive = drive
        self.ctrl_range = np.asarray(drive.setpoint_range, dtype=float)
        # the set-points are bounded a margin inside the ranges (Eq. 13 on the commands), which
        # keeps the loop's joints inside them (tests/test_loop_drive.py): no soft limits on top
        self.position_limits = None
        w, z, n = float(drive.omega), float(drive.zeta), self.nq
        x, r = ca.SX.sym("x", 2 * n), ca.SX.sym("r", n)
        acc = w * w * (r - x[:n]) - 2 * z * w * x[n:]
        self.ode_fn = ca.Function(
            "loop_ode", [x, r], [ca.vertcat(x[n:], acc)], ["x", "ctrl"], ["xdot"]
        )
        q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
        self.qdd_fn = ca.Function(
            "loop_qdd", [q, qd, r], [w * w * (r - q) - 2 * z * w * qd], ["q", "qd", "ctrl"], ["qdd"]
        )

    @classmethod
    def from_description(cls, robot: Any) -> LoopModel:
        view = robot.planner_view()
        model = view.compiled()
        return cls(
            derive_twin(model, view.site, source="robot.mjcf", capsules=view.capsule_geoms),
            view.drive,
            max_joint_speed=view.max_joint_speed,
            key=view.key,
            home=view.home,
        )

    def _steps(self, dt: float) -> int:
        h = float(self.drive.timestep)
        k = round(dt / h)
        if k < 1 or abs(k * h - dt) > 1e-9 * max(dt, 1.0):
            raise ConfigError(
                "controller.period", dt, f"a whole multiple of plant.timestep = {h} s"
            )
        return k

    def step_fn(self, predictor: str, dt: float, substeps: int = 1) -> ca.Function:
        """``(x, r) -> x_next`` over one period ``dt`` [s]: the loop's exact discrete law
        (``rk4``; ``substeps`` does not matter), or for ``eq12`` the same from rest (the velocity
        returned is the difference quotient, as for the paper's Eq. 12)."""
        if predictor not in PREDICTORS:
            raise ConfigError("predictor", predictor, f"one of {list(PREDICTORS)}")
        key = ("loop", predictor, float(dt))
        if key not in self._step_cache:
            n = self.nq
            Ak, Bk = loop_matrices(
                self.drive.omega, self.drive.zeta, self.drive.timestep, self._steps(dt)
            )
            x, r = ca.SX.sym("x", 2 * n), ca.SX.sym("v", n)
            q, v = x[:n], x[n:]
            if predictor == "rk4":
                qn = Ak[0, 0] * q + Ak[0, 1] * v + Bk[0] * r
                vn = Ak[1, 0] * q + Ak[1, 1] * v + Bk[1] * r
            else:
                qn = Ak[0, 0] * q + Bk[0] * r
                vn = (qn - q) / dt
            self._step_cache[key] = ca.Function(
                f"loop_step_{predictor}", [x, r], [ca.vertcat(qn, vn)], ["x", "v"], ["x_next"]
            )
        return self._step_cache[key]

    def hold(self, q: Any) -> np.ndarray:
        """Set-points that hold the arm where it is: its position, inside the set-point range."""
        return np.clip(np.asarray(q, dtype=float), self.ctrl_range[:, 0], self.ctrl_range[:, 1])

    def eq12_step_expr(self, q: Any, v: Any, dt: float) -> Any:
        Ak, Bk = loop_matrices(
            self.drive.omega, self.drive.zeta, self.drive.timestep, self._steps(dt)
        )
        return Ak[0, 0] * q + Bk[0] * v
