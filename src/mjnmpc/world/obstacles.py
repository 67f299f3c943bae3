"""Obstacles as the planner and the plant share them: spheres, optionally moving."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.errors import ConfigError

__all__ = ["SphereObstacle"]


def _point(field: str, value, n: int = 3) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field, value, f"a list of {n} numbers") from None
    if arr.shape != (n,):
        raise ConfigError(field, value, f"a list of {n} numbers")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(field, value, "finite numbers (no NaN or inf)")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class SphereObstacle:
    """A sphere moving at constant velocity (moving obstacles are the paper's future work).

    Attributes:
        centre: Centre at t = 0 [m].
        radius: Radius [m], > 0.
        velocity: Constant velocity [m/s].
        name: Label used in logs and the MJCF geom name.
    """

    centre: tuple[float, ...]
    radius: float
    velocity: tuple[float, ...] = (0.0, 0.0, 0.0)
    name: str = "obstacle"

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _point(f"{self.name}.centre", self.centre))
        object.__setattr__(self, "velocity", _point(f"{self.name}.velocity", self.velocity))
        try:
            r = float(self.radius)
        except (TypeError, ValueError):
            raise ConfigError(f"{self.name}.radius", self.radius, "a number > 0") from None
        if not np.isfinite(r) or r <= 0:
            raise ConfigError(f"{self.name}.radius", self.radius, "a finite number > 0 [m]")
        object.__setattr__(self, "radius", r)

    def centre_at(self, t: ArrayLike) -> np.ndarray:
        """Centre [m] at time(s) ``t`` [s]; shape (3,) or (len(t), 3)."""
        t = np.asarray(t, dtype=float)
        return np.asarray(self.centre) + t[..., None] * np.asarray(self.velocity)

    @property
    def moving(self) -> bool:
        return bool(np.any(np.asarray(self.velocity) != 0))
