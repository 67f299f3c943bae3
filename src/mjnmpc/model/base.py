"""The seam between the planner and its model of the robot: `RobotModel`, what the NMPC needs
of it. `mjnmpc.model.ArmModel` (the paper arm's closed form) and `mjnmpc.model.mjcf_model.MjcfModel`
(the twin derived from any MJCF arm) implement it; `mjnmpc.model.robot_model` picks the one a
description calls for."""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["RobotModel", "Chain", "PREDICTORS"]

PREDICTORS = ("rk4", "eq12")  # the one-period predictors of Eq. (7): RK4, or the paper's Eq. (12)


class Chain(NamedTuple):
    """A model's kinematic tree at symbolic joint positions (world frame, SX), optional
    (``chain(q)``, `MjcfTwin.chain`, `ArmModel.chain`): what
    `mjnmpc.control.backends.chain_stage` differentiates by the tree's structure. Its points
    are those of ``tool_and_capsules``."""

    kinds: tuple[str, ...]  # per DOF: "hinge" or "slide"
    parent: tuple[int, ...]  # per DOF: its parent DOF, -1 at the base (parents first)
    axes: list[Any]  # per DOF: its unit axis z_j (3x1)
    origins: list[Any]  # per DOF: a point o_j of its axis (3x1) [m]
    site: tuple[int, Any]  # (DOF the tool is fixed to or -1, its position) [m]
    capsules: list[tuple[int, Any, Any]]  # per capsule: (DOF or -1, end a, end b) [m]


@runtime_checkable
class RobotModel(Protocol):
    """What the NMPC needs of the planner's model (CasADi SX inside, numpy outside).

    Attributes:
        nq: Joints (= actuators); the state is x = (q, qd), 2 nq long.
        capsule_radii: (K,) radii of the planner's capsules [m].
        ctrl_range: (nq, 2) actuator bounds (Eq. 13).
        max_joint_speed: (nq,) or None: the robot's own Eq. (14) bounds.
        hinge: (nq,) bool: which joints turn (deg/s bounds apply to them).
        key: Identifies the model for caches.
        home: (nq,) where inverse kinematics starts by default.
    """

    nq: int
    capsule_radii: np.ndarray
    ctrl_range: np.ndarray
    max_joint_speed: np.ndarray | None
    hinge: np.ndarray
    key: str
    home: np.ndarray

    def tool_and_capsules(self, q: Any) -> Any:
        """The tool point (3x1 SX) and the capsule axes [(a, b), ...] (3x1 SX each) at ``q``."""

    def step_fn(self, predictor: str, dt: float, substeps: int = 1) -> Any:
        """``(x, u) -> x_next`` over one period ``dt`` (Eq. 7 by RK4, or Eq. 12)."""

    def hold(self, q: Any) -> np.ndarray:
        """Actuator commands that hold the arm against gravity at ``q`` (the safe fallback)."""

    def fk_np(self, q: Any) -> np.ndarray:
        """Tool positions (..., 3) for joint positions (..., nq)."""

    def capsule_points(self, q: Any) -> np.ndarray:
        """Capsule axis end points (..., K, 2, 3) for joint positions (..., nq)."""

    def clearance_np(self, q: Any, centre: Any, radius: Any) -> float:
        """Minimum signed capsule-sphere distance at ``q`` [m]."""

    def inverse_kinematics(
        self,
        target: Any,
        q0: Any | None = None,
        *,
        posture: ArrayLike | None = None,
        iterations: int = 200,
        tol: float = 1e-10,
        bounds: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint positions that put the tool at ``target`` (`ModelBase.inverse_kinematics`)."""
