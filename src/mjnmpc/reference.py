"""Reference generation along a polyline path: the point the end-effector should be at, at t."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjnmpc.errors import ConfigError

__all__ = ["PathReference", "rectangle"]


def rectangle(centre, size, plane: str = "yz") -> np.ndarray:
    """Corners of an axis-aligned rectangle [m], counter-clockwise seen from +normal.

    Args:
        centre: Centre [m].
        size: (width, height) along the plane's first and second axis [m].
        plane: ``"yz"``, ``"xz"`` or ``"xy"``.
    """
    axes = {"yz": (1, 2), "xz": (0, 2), "xy": (0, 1)}
    if plane not in axes:
        raise ConfigError("path.rectangle.plane", plane, f"one of {sorted(axes)}")
    c = np.asarray(centre, dtype=float)
    w, h = (float(x) for x in size)
    if not (w > 0 and h > 0):
        raise ConfigError("path.rectangle.size", list(size), "two numbers > 0 [m]")
    i, j = axes[plane]
    corners = []
    for du, dv in ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)):
        p = c.copy()
        p[i] += du * w
        p[j] += dv * h
        corners.append(p)
    return np.array(corners)


@dataclass(frozen=True)
class PathReference:
    """A polyline traversed at constant speed, or with a given time per segment.

    Attributes:
        waypoints: (N, 3) vertices [m], N >= 2.
        closed: Whether the last vertex joins the first.
        speed: Speed along the path [m/s] (used when ``segment_times`` is None).
        segment_times: Time for each segment [s] (N-1 values, N if closed).
    """

    waypoints: np.ndarray
    closed: bool = False
    speed: float | None = 0.03
    segment_times: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2:
            raise ConfigError("path.waypoints", self.waypoints, "a list of >= 2 points [x, y, z]")
        if not np.all(np.isfinite(w)):
            raise ConfigError("path.waypoints", w.tolist(), "finite numbers")
        pts = np.vstack([w, w[:1]]) if self.closed else w
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(seg <= 0):
            raise ConfigError("path.waypoints", w.tolist(), "consecutive points that differ")
        if self.segment_times is None:
            if self.speed is None or not np.isfinite(self.speed) or self.speed <= 0:
                raise ConfigError("path.speed", self.speed, "a finite number > 0 [m/s]")
            times = seg / float(self.speed)
        else:
            times = np.asarray(self.segment_times, dtype=float)
            if times.shape != seg.shape or not np.all(np.isfinite(times)) or np.any(times <= 0):
                raise ConfigError("path.segment_times", list(self.segment_times),
                                  f"{len(seg)} finite numbers > 0 [s]")
        object.__setattr__(self, "waypoints", w)
        object.__setattr__(self, "_pts", pts)
        object.__setattr__(self, "_t", np.concatenate([[0.0], np.cumsum(times)]))

    @property
    def period(self) -> float:
        """Time for one traversal [s]."""
        return float(self._t[-1])

    @property
    def length(self) -> float:
        """Path length [m]."""
        return float(np.linalg.norm(np.diff(self._pts, axis=0), axis=1).sum())

    def position_at(self, t) -> np.ndarray:
        """Reference point(s) [m] at time(s) ``t`` [s]: shape (3,) or (len(t), 3).

        Before t = 0 the first vertex; after the end an open path stays at its last vertex and
        a closed path goes round again.
        """
        t = np.asarray(t, dtype=float)
        tt = np.mod(t, self.period) if self.closed else np.clip(t, 0.0, self.period)
        tt = np.where(t < 0, 0.0, tt)
        k = np.clip(np.searchsorted(self._t, tt, side="right") - 1, 0, len(self._t) - 2)
        frac = (tt - self._t[k]) / (self._t[k + 1] - self._t[k])
        a, b = self._pts[k], self._pts[k + 1]
        return a + frac[..., None] * (b - a)

    def distance_to_path(self, p) -> np.ndarray:
        """Distance [m] from point(s) ``p`` to the polyline (not to the moving reference)."""
        p = np.atleast_2d(np.asarray(p, dtype=float))
        a, b = self._pts[:-1], self._pts[1:]
        ab = b - a
        t = np.einsum("snk,sk->sn", p[None, :, :] - a[:, None, :], ab) / np.sum(ab * ab, 1)[:, None]
        t = np.clip(t, 0, 1)
        proj = a[:, None, :] + t[..., None] * ab[:, None, :]
        return np.linalg.norm(p[None] - proj, axis=2).min(axis=0)
