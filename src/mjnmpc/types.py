"""Small value types shared by the plant, the controllers and the loop."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Measurement", "ControlInfo"]


@dataclass(frozen=True)
class Measurement:
    """What a controller sees at a sample.

    Attributes:
        t: Time [s].
        q: Joint angles [rad].
        qd: Joint velocities [rad/s].
        ee: End-effector position [m] (MuJoCo's site).
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    ee: np.ndarray


@dataclass
class ControlInfo:
    """What a controller reports about its last command.

    Attributes:
        solve_time: Wall time of the decision [s].
        iterations: Solver iterations (0 if not an optimiser).
        status: Solver status text.
        success: Whether the solver converged.
        fallback: Whether the command is the fallback, not a fresh solution.
        Q: Tracking weight per prediction step.
        R: Obstacle weight per prediction step.
        extras: Anything else.
    """

    solve_time: float = 0.0
    iterations: int = 0
    status: str = ""
    success: bool = True
    fallback: bool = False
    Q: np.ndarray = field(default_factory=lambda: np.zeros(1))
    R: np.ndarray = field(default_factory=lambda: np.zeros(1))
    extras: dict = field(default_factory=dict)
