"""References: the point the tool should be at, at t, along a path.

Every kind has the interface the loop, the controllers and the figures use:

* ``position_at(t)`` [m]: shape (3,) for a scalar t [s], (n, 3) for an array;
* ``waypoints``: points to draw, (N, 3) [m] -- a polyline's vertices, a curve's dense sampling
  (a closed path's last point joins its first; ``waypoints[0]`` is ``position_at(0)``);
* ``closed``, ``length`` [m], ``period`` (one traversal [s]) and ``speed`` [m/s] (None where
  the path sets its own times);
* for the scenario's checks: ``max_speed`` [m/s], ``max_acceleration`` [m/s^2] (None for a
  polyline: its corners ask for an unbounded one) and ``samples()``, points along the path.

The kinds: `PathReference` (a polyline at constant speed or with a time per segment: waypoints
and rectangles), `CircleReference`, `SplineReference` (a cubic spline of the chord-length
parameter through given points, periodic when closed) -- both traversed at constant speed
along their arc length -- and `TrajectoryReference`, a time-stamped trajectory (cubic in t)
read from a CSV file by `mjnmpc.world.trajectory.read_trajectory_csv`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.errors import ConfigError

__all__ = [
    "Reference",
    "PathReference",
    "CircleReference",
    "SplineReference",
    "rectangle",
    "circle_axes",
]

N_DRAW = 400  # points a curve's `waypoints` has (for the figures and the video)
N_CHECK = 2000  # points `samples()` gives (for the reach checks)
_GAUSS = np.polynomial.legendre.leggauss(5)  # arc length: 5-point Gauss-Legendre per piece
_AXES = {"yz": (1, 2), "xz": (0, 2), "xy": (0, 1)}


def rectangle(centre: ArrayLike, size: Sequence[float], plane: str = "yz") -> np.ndarray:
    """Corners of an axis-aligned rectangle [m], counter-clockwise seen from +normal.

    Args:
        centre: Centre [m].
        size: (width, height) along the plane's first and second axis [m].
        plane: ``"yz"``, ``"xz"`` or ``"xy"``.
    """
    if plane not in _AXES:
        raise ConfigError("path.rectangle.plane", plane, f"one of {sorted(_AXES)}")
    c = np.asarray(centre, dtype=float)
    w, h = (float(x) for x in size)
    if not (w > 0 and h > 0):
        raise ConfigError("path.rectangle.size", list(size), "two numbers > 0 [m]")
    i, j = _AXES[plane]
    corners = []
    for du, dv in ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)):
        p = c.copy()
        p[i] += du * w
        p[j] += dv * h
        corners.append(p)
    return np.array(corners)


class Reference:
    """What every reference offers (see the module docstring); subclasses fill it in."""

    closed: bool = False
    speed: float | None = None
    if TYPE_CHECKING:  # every kind has them (a field or a property)

        @property
        def waypoints(self) -> np.ndarray:
            """(n, 3) the drawn path's points [m] (a curve's: sampled)."""

        @property
        def length(self) -> float:
            """[m]"""

    @property
    def period(self) -> float:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    def position_at(self, t: ArrayLike) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    @property
    def max_speed(self) -> float:
        """Largest tool speed the path asks for [m/s]."""
        raise NotImplementedError  # pragma: no cover

    @property
    def max_acceleration(self) -> float | None:
        """Largest tool acceleration the path asks for [m/s^2]; None if unbounded (corners)."""
        return None

    def samples(self, n: int = N_CHECK) -> np.ndarray:
        """(n, 3) points along one traversal, evenly spaced in time [m]."""
        return self.position_at(np.linspace(0.0, self.period, n))

    def distance_to_path(self, p: ArrayLike) -> np.ndarray:
        """Distance [m] from point(s) ``p`` to the drawn path (``waypoints`` as a polyline)."""
        w = np.asarray(self.waypoints, dtype=float)
        pts = np.vstack([w, w[:1]]) if self.closed else w
        return _polyline_distance(pts, p)


def _polyline_distance(pts, p) -> np.ndarray:
    p = np.atleast_2d(np.asarray(p, dtype=float))
    a, b = pts[:-1], pts[1:]
    ab = b - a
    t = np.einsum("snk,sk->sn", p[None, :, :] - a[:, None, :], ab) / np.sum(ab * ab, 1)[:, None]
    t = np.clip(t, 0, 1)
    proj = a[:, None, :] + t[..., None] * ab[:, None, :]
    return np.linalg.norm(p[None] - proj, axis=2).min(axis=0)


def _arc_time(t, period: float, closed: bool) -> np.ndarray:
    """Time folded into one traversal: before 0 the start, after the end the end (open) or
    around again (closed)."""
    t = np.asarray(t, dtype=float)
    tt = np.mod(t, period) if closed else np.clip(t, 0.0, period)
    return np.where(t < 0, 0.0, tt)


def _check_speed(speed) -> float:
    if speed is None or not np.isfinite(speed) or speed <= 0:
        raise ConfigError("path.speed", speed, "a finite number > 0 [m/s]")
    return float(speed)


@dataclass(frozen=True)
class PathReference(Reference):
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
    _pts: np.ndarray = field(
        init=False, repr=False, compare=False
    )  # the vertices, the first again when closed [m]
    _seg: np.ndarray = field(init=False, repr=False, compare=False)  # segment lengths [m]
    _t: np.ndarray = field(init=False, repr=False, compare=False)  # the time at each vertex [s]
    # for `position_at`: the inner vertices' times [s]; per segment the vertex-to-vertex
    # vectors [m] and times [s]
    _inner: np.ndarray = field(init=False, repr=False, compare=False)
    _step: np.ndarray = field(init=False, repr=False, compare=False)
    _dt: np.ndarray = field(init=False, repr=False, compare=False)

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
            times = seg / _check_speed(self.speed)
        else:
            times = np.asarray(self.segment_times, dtype=float)
            if times.shape != seg.shape or not np.all(np.isfinite(times)) or np.any(times <= 0):
                raise ConfigError(
                    "path.segment_times",
                    list(self.segment_times),
                    f"{len(seg)} finite numbers > 0 [s]",
                )
        object.__setattr__(self, "waypoints", w)
        object.__setattr__(self, "_pts", pts)
        object.__setattr__(self, "_seg", seg)
        t = np.concatenate([[0.0], np.cumsum(times)])
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_inner", t[1:-1])
        object.__setattr__(self, "_step", pts[1:] - pts[:-1])
        object.__setattr__(self, "_dt", t[1:] - t[:-1])

    @property
    def period(self) -> float:
        """Time for one traversal [s]."""
        return float(self._t[-1])

    @property
    def length(self) -> float:
        """Path length [m]."""
        return float(np.linalg.norm(np.diff(self._pts, axis=0), axis=1).sum())

    @property
    def max_speed(self) -> float:
        return float(np.max(self._seg / np.diff(self._t)))

    def samples(self, n: int = N_CHECK) -> np.ndarray:
        """The vertices: a segment is inside any ball or half-space its two ends are in."""
        return self.waypoints

    def position_at(self, t: ArrayLike) -> np.ndarray:
        """Reference point(s) [m] at time(s) ``t`` [s]: shape (3,) or (len(t), 3).

        Before t = 0 the first vertex; after the end an open path stays at its last vertex and
        a closed path goes round again.
        """
        tt = _arc_time(t, self.period, self.closed)
        # the segment k in [0, n - 1]: how many inner vertices are <= tt (clip(searchsorted(_t,
        # tt, "right") - 1, 0, n - 1) in one call); the differences _t[k + 1] - _t[k] and
        # _pts[k + 1] - _pts[k] precomputed (the same subtractions, done once)
        k = np.searchsorted(self._inner, tt, side="right")
        frac = (tt - self._t[k]) / self._dt[k]
        return self._pts[k] + frac[..., None] * self._step[k]

    def distance_to_path(self, p: ArrayLike) -> np.ndarray:
        """Distance [m] from point(s) ``p`` to the polyline (not to the moving reference)."""
        return _polyline_distance(self._pts, p)


class _ArcLengthCurve(Reference):
    """A smooth curve traversed at constant ``speed`` along its arc length s in [0, length]."""

    speed: float

    def _at_arc(self, s: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    @property
    def period(self) -> float:
        return self.length / self.speed

    @property
    def max_speed(self) -> float:
        return float(self.speed)

    def position_at(self, t: ArrayLike) -> np.ndarray:
        """Reference point(s) [m] at time(s) ``t`` [s]: shape (3,) or (len(t), 3); before 0
        the start, after one traversal the end (open) or around again (closed)."""
        return self._at_arc(self.speed * _arc_time(t, self.period, self.closed))

    @property
    def waypoints(self) -> np.ndarray:
        """(N_DRAW, 3) points evenly spaced along the curve [m] (a closed curve's end, equal to
        its start, left out)."""
        s = np.linspace(
            0.0, self.length, N_DRAW + (0 if self.closed else 1), endpoint=not self.closed
        )
        return self._at_arc(s)


def circle_axes(
    plane: str | None = None, normal: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The circle's in-plane axes (u, v), orthonormal, with u x v = +normal.

    ``plane`` ``"yz"``/``"xz"``/``"xy"``: u, v are the plane's first and second axes, as for
    the rectangle (so ``"xz"`` is normal = [0, -1, 0]). ``normal``: v is world z projected on
    the plane (world y if the normal is vertical) and u = v x normal, so that normal = [1, 0, 0]
    is the same circle as plane ``"yz"``.
    """
    if normal is None:
        i, j = _AXES[plane or "yz"]
        u, v = np.zeros(3), np.zeros(3)
        u[i], v[j] = 1.0, 1.0
        return u, v
    n = np.asarray(normal, dtype=float)
    norm = float(np.linalg.norm(n))
    if not np.isfinite(norm) or norm < 1e-9:
        raise ConfigError(
            "path.circle.normal",
            list(np.asarray(normal).tolist()),
            "a non-zero vector [nx, ny, nz]",
        )
    n = n / norm
    up = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.999 else np.array([0.0, 1.0, 0.0])
    v = up - np.dot(up, n) * n
    v /= np.linalg.norm(v)
    return np.cross(v, n), v


@dataclass(frozen=True)
class CircleReference(_ArcLengthCurve):
    """A circle at constant speed: from its lowest point (centre - radius v) towards +u, i.e.
    counter-clockwise seen from +normal (axes: `circle_axes`). Closed by definition.

    Attributes:
        centre: [m]. radius: [m], > 0. plane, normal: its plane (see `circle_axes`).
        speed: Along the circle [m/s].
    """

    centre: tuple[float, float, float]
    radius: float
    plane: str | None = None
    normal: tuple[float, float, float] | None = None
    speed: float = 0.03
    closed: bool = field(default=True, init=False)
    _c: np.ndarray = field(init=False, repr=False, compare=False)  # centre [m]
    _u: np.ndarray = field(init=False, repr=False, compare=False)  # in-plane axes
    _v: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ConfigError("path.circle.radius", self.radius, "a finite number > 0 [m]")
        _check_speed(self.speed)
        u, v = circle_axes(self.plane, self.normal)
        object.__setattr__(self, "_c", np.asarray(self.centre, dtype=float))
        object.__setattr__(self, "_u", u)
        object.__setattr__(self, "_v", v)

    @property
    def length(self) -> float:
        return float(2 * np.pi * self.radius)

    @property
    def max_acceleration(self) -> float:
        return float(self.speed**2 / self.radius)

    def _at_arc(self, s):
        th = np.asarray(s, dtype=float) / self.radius - np.pi / 2
        return self._c + self.radius * (
            np.cos(th)[..., None] * self._u + np.sin(th)[..., None] * self._v
        )


def _gauss_pieces(nodes: np.ndarray, speed_fn) -> np.ndarray:
    """Integral of ``speed_fn`` over each piece [nodes[k], nodes[k+1]] (5-point Gauss)."""
    x, w = _GAUSS
    mid, half = (nodes[1:] + nodes[:-1]) / 2, (nodes[1:] - nodes[:-1]) / 2
    pts = mid[:, None] + half[:, None] * x[None, :]
    return half * (speed_fn(pts.ravel()).reshape(pts.shape) @ w)


@dataclass(frozen=True)
class SplineReference(_ArcLengthCurve):
    """A smooth curve through ``points``: a cubic spline p(u) of the chord-length parameter u
    (``scipy.interpolate.CubicSpline``; periodic when closed, not-a-knot ends when open),
    traversed at constant ``speed`` along its arc length. The arc length is integrated by
    Gauss-Legendre on 64 pieces per span and inverted by a cubic spline with the exact du/ds
    at both ends, so the speed is constant to about 1e-6.

    Attributes:
        points: (N, 3) [m], N >= 2 (>= 3 when closed), consecutive points distinct.
        closed: Whether the curve returns smoothly to its first point.
        speed: Along the curve [m/s].
    """

    points: np.ndarray
    closed: bool = False
    speed: float = 0.03
    _cs: Any = field(init=False, repr=False, compare=False)  # p(u), the chord-length spline
    _u_of_s: Any = field(init=False, repr=False, compare=False)  # u(s), the arc length's inverse
    _length: float = field(init=False, repr=False, compare=False)  # [m]
    _kappa: float = field(init=False, repr=False, compare=False)  # the largest curvature [1/m]

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        p = np.asarray(self.points, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < (3 if self.closed else 2):
            raise ConfigError(
                "path.spline",
                np.asarray(self.points).tolist(),
                f"a list of >= {3 if self.closed else 2} points [x, y, z]"
                f"{' (closed)' if self.closed else ''}",
            )
        _check_speed(self.speed)
        knots = np.vstack([p, p[:1]]) if self.closed else p
        chord = np.linalg.norm(np.diff(knots, axis=0), axis=1)
        if np.any(chord <= 1e-12):
            k = int(np.argmax(chord <= 1e-12))
            raise ConfigError(
                f"path.spline[{(k + 1) % len(p)}]",
                knots[k + 1].tolist(),
                "a point that differs from the one before it",
            )
        u = np.concatenate([[0.0], np.cumsum(chord)])
        cs = CubicSpline(u, knots, axis=0, bc_type="periodic" if self.closed else "not-a-knot")
        grid = np.unique(np.concatenate([np.linspace(a, b, 65) for a, b in zip(u[:-1], u[1:])]))
        pieces = _gauss_pieces(grid, lambda x: np.linalg.norm(cs(x, 1), axis=1))
        arc = np.concatenate([[0.0], np.cumsum(pieces)])
        if np.any(pieces <= 0):  # a cusp: the curve stops somewhere
            raise ConfigError(
                "path.spline", p.tolist(), "points a smooth curve passes without stopping"
            )
        d1, d2 = cs(grid, 1), cs(grid, 2)
        kappa = np.linalg.norm(np.cross(d1, d2), axis=1) / np.linalg.norm(d1, axis=1) ** 3
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "_cs", cs)
        # u(s) is smooth and strictly increasing, du/ds = 1/|p'(u)|: given at both ends
        ends = 1.0 / np.linalg.norm(cs(grid[[0, -1]], 1), axis=1)
        u_of_s = CubicSpline(arc, grid, bc_type=((1, ends[0]), (1, ends[1])))
        if np.any(u_of_s(arc, 1) <= 0):  # pragma: no cover - a curve that nearly stops
            raise ConfigError(
                "path.spline", p.tolist(), "points a smooth curve passes without stopping"
            )
        object.__setattr__(self, "_u_of_s", u_of_s)
        object.__setattr__(self, "_length", float(arc[-1]))
        object.__setattr__(self, "_kappa", float(kappa.max()))

    @property
    def length(self) -> float:
        return self._length

    @property
    def max_curvature(self) -> float:
        """Largest curvature along the curve [1/m] (sampled at 64 points per span)."""
        return self._kappa

    @property
    def max_acceleration(self) -> float:
        return self._kappa * self.speed**2

    def _at_arc(self, s):
        s = np.clip(np.asarray(s, dtype=float), 0.0, self._length)
        return self._cs(self._u_of_s(s))
