"""The planner's model of an MJCF arm: the derived twin (`mjnmpc.model.mjcf_twin`) behind the
`mjnmpc.robot.description.RobotModel` seam, with the predictors of Eq. (7) and the safe hold."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.model.mjcf_twin import MjcfTwin, derive_twin
from mjnmpc.model.predictors import ModelBase

__all__ = ["MjcfModel"]


class MjcfModel(ModelBase):
    """`RobotModel` of an MJCF arm.

    Args:
        twin: The derived twin.
        home: The IK's default start (the scene's ``home`` keyframe).
        max_joint_speed: Optional (nq,) Eq. (14) bounds of the robot [rad/s or m/s].
        key: Identifies the model for caches.

    Attributes:
        position_limits: (nq, 2) joint ranges [rad or m], +-inf where a joint is not limited;
            None if none is. The planner keeps the predicted joints inside them by a soft
            penalty (`mjnmpc.control.problem.limit_stage`).
    """

    gravity_fn: Any

    def __init__(
        self,
        twin: MjcfTwin,
        *,
        max_joint_speed: ArrayLike | None = None,
        key: str = "",
        home: ArrayLike | None = None,
    ) -> None:
        self.twin = twin
        self.nq = twin.nq
        self.hinge = np.array([t == "hinge" for t in twin.joint_types])
        self.capsule_radii = np.asarray(twin.capsule_radii, dtype=float)
        self.ctrl_range = np.asarray(twin.ctrl_range, dtype=float)
        self.max_joint_speed = (
            None if max_joint_speed is None else np.asarray(max_joint_speed, float)
        )
        self.armature = np.asarray(twin.armature, dtype=float)
        # the joint ranges the planner keeps to (softly: `mjnmpc.control.problem.limit_stage`);
        # None where no joint is limited
        ranges = np.asarray(twin.joint_ranges, dtype=float)
        self.position_limits = ranges if np.isfinite(ranges).any() else None
        self.key = key or f"mjcf-{id(twin)}"
        self.home = np.zeros(self.nq) if home is None else np.asarray(home, dtype=float)
        for name in (
            "fk_fn",
            "jacobian_fn",
            "capsules_fn",
            "mass_fn",
            "bias_fn",
            "gravity_fn",
            "qdd_fn",
            "ode_fn",
        ):
            setattr(self, name, getattr(twin, name))
        self._batch: dict = {}

    @classmethod
    def from_description(cls, robot: Any) -> MjcfModel:
        """The planner's twin of ``robot`` (a `RobotDescription`): its scene compiled with the
        friction the planner knows, without the plant-only mass mismatch."""
        view = robot.planner_view()
        model = view.compiled()  # the scene read once, with the planner's friction
        return cls(
            derive_twin(model, view.site, source="robot.mjcf", capsules=view.capsule_geoms),
            max_joint_speed=view.max_joint_speed,
            key=view.key,
            home=view.home,
        )

    # -- the robot seam -----------------------------------------------------------------------
    def tool_and_capsules(self, q: Any) -> Any:
        """The tool site and the capsule axes, as SX (from one `MjcfTwin.chain`: the frames
        built once for both)."""
        ch = self.twin.chain(q)
        return ch.site[1], [(a, b) for _, a, b in ch.capsules]

    def chain(self, q: Any) -> Any:
        """The kinematic structure (`MjcfTwin.chain`), for the stage's structured Hessian."""
        return self.twin.chain(q)

    def eq12_step_expr(self, q: Any, v: Any, dt: float) -> Any:
        """Eq. (12) read quasi-statically, as for the paper's arm:
        damping (q(k+1) - q(k))/T = gear u - G(q(k))."""
        damping = ca.DM(np.maximum(np.asarray(self.twin.damping, dtype=float), 1e-12))
        return q + dt * (ca.DM(self.twin.gear) * v - self.gravity_fn(q)) / damping

    def hold(self, q: Any) -> np.ndarray:
        """Commands that cancel gravity at ``q``, G / gear, within the actuator bounds."""
        u = np.asarray(self.gravity_fn(q)).ravel() / np.asarray(self.twin.gear)
        return np.clip(u, self.ctrl_range[:, 0], self.ctrl_range[:, 1])

    def _mapped(self, name: str, q) -> tuple[np.ndarray, tuple]:
        q = np.asarray(q, dtype=float)
        lead = q.shape[:-1]
        flat = q.reshape(-1, self.nq)
        n = len(flat)
        key = (name, n)
        if key not in self._batch:
            self._batch = {k: v for k, v in self._batch.items() if k[0] != name}
            self._batch[key] = getattr(self, name).map(n)
        return np.asarray(self._batch[key](flat.T)), lead

    def fk_np(self, q: Any) -> np.ndarray:
        """Tool positions (..., 3) for joint positions (..., nq)."""
        out, lead = self._mapped("fk_fn", q)
        return out.T.reshape(*lead, 3)

    def capsule_points(self, q: Any) -> np.ndarray:
        """Capsule axis end points (..., K, 2, 3) for joint positions (..., nq)."""
        out, lead = self._mapped("capsules_fn", q)  # 3 x (2K n), column blocks per point
        k = len(self.capsule_radii)
        pts = out.reshape(3, -1, 2 * k).transpose(1, 2, 0)  # (n, 2K, 3)
        return pts.reshape(*lead, k, 2, 3)

    def clearance_np(self, q: Any, centre: Any, radius: Any) -> float:
        """Minimum signed capsule-sphere distance at ``q`` [m]."""
        from mjnmpc.robot.geometry import segments_clearance

        return segments_clearance(self.capsule_points(q), self.capsule_radii, centre, radius)
