"""A time-stamped trajectory (`TrajectoryReference`: cubic in t) and its CSV file
(`read_trajectory_csv`), streamed: a row is float64 x 4 however many there are."""

from __future__ import annotations

import math
import re
from array import array
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.errors import ConfigError, first_line
from mjnmpc.world.paths import N_DRAW, Reference, _gauss_pieces

__all__ = ["MAX_CSV_BYTES", "MAX_CSV_ROWS", "TrajectoryReference", "read_trajectory_csv"]


@dataclass(frozen=True)
class TrajectoryReference(Reference):
    """A time-stamped trajectory: a cubic spline in t through (times, points) (not-a-knot
    ends); before t = 0 the first point, after the last time the last point (it holds).

    Attributes:
        times: (N,) [s], starting at 0, strictly increasing, N >= 2.
        points: (N, 3) [m].
        source: Where they came from (a CSV file), for messages.
        lines: The file's line number of each row (for messages), (N,) integers.
    """

    times: np.ndarray
    points: np.ndarray
    source: str | None = None
    lines: np.ndarray | None = field(default=None, repr=False)
    _cs: Any = field(init=False, repr=False, compare=False)  # the cubic spline in t
    _max_speed: float = field(init=False, repr=False, compare=False)  # [m/s]
    _max_acceleration: float = field(init=False, repr=False, compare=False)  # [m/s^2]
    closed = False  # class attributes, not fields: a trajectory holds its last point
    speed = None  # its times set the speed

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        t = np.asarray(self.times, dtype=float)
        p = np.asarray(self.points, dtype=float)
        if t.ndim != 1 or len(t) < 2 or p.shape != (len(t), 3):
            raise ConfigError("path.csv", self.source, "at least 2 rows t, x, y, z")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise ConfigError("path.csv", self.source, "finite numbers")
        if t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise ConfigError("path.csv", self.source, "times starting at 0, strictly increasing")
        cs = CubicSpline(t, p, axis=0)
        vmax, amax = _trajectory_extent(cs, t)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "_cs", cs)
        object.__setattr__(self, "_max_speed", vmax)
        object.__setattr__(self, "_max_acceleration", amax)

    @property
    def period(self) -> float:
        """The trajectory's duration (its last time) [s]."""
        return float(self.times[-1])

    @cached_property
    def length(self) -> float:
        """Arc length [m] (computed on first use: it is not needed to run)."""
        return _trajectory_length(self._cs, self.times)

    @property
    def max_speed(self) -> float:
        return self._max_speed

    @property
    def max_acceleration(self) -> float:
        return self._max_acceleration

    def position_at(self, t: ArrayLike) -> np.ndarray:
        """Reference point(s) [m] at time(s) ``t`` [s]: shape (3,) or (len(t), 3)."""
        return self._cs(np.clip(np.asarray(t, dtype=float), 0.0, self.period))

    @property
    def waypoints(self) -> np.ndarray:
        """(N_DRAW + 1, 3) points evenly spaced in time [m]."""
        return self.position_at(np.linspace(0.0, self.period, N_DRAW + 1))


_NODES = 17  # samples per interval of a trajectory (both ends): its speed, acceleration, length


_CHUNK = 4096  # intervals evaluated at once: what their samples take is bounded by it


def _intervals(t: np.ndarray):
    """``(i, a, b)`` chunks of the intervals [t_i, t_i+1]: at most `_CHUNK` of them at once,
    so that what is evaluated on them takes bounded memory whatever the number of rows."""
    for i in range(0, len(t) - 1, _CHUNK):
        b = t[i + 1 : i + _CHUNK + 1]
        yield i, t[i : i + len(b)], b


def _trajectory_extent(cs, t: np.ndarray) -> tuple[float, float]:
    """Largest speed [m/s] and acceleration [m/s^2] of the cubic spline ``cs`` of times ``t``.
    The speed is sampled at `_NODES` evenly spaced points of each interval, from the spline's
    coefficients (the velocity 3 c0 s^2 + 2 c1 s + c2 of the local time s); the acceleration
    is linear in s on an interval, so its largest norm is at a knot: exact."""
    k = np.arange(_NODES)
    vmax = amax = 0.0
    for i, a, b in _intervals(t):
        c = cs.c[:, i : i + len(a)]  # (4, n, 3): c0 s^3 + c1 s^2 + c2 s + c3
        s = (k[None, :] * ((b - a) / (_NODES - 1))[:, None])[..., None]  # (n, nodes, 1)
        v = (3.0 * c[0][:, None] * s + 2.0 * c[1][:, None]) * s + c[2][:, None]
        vmax = max(vmax, float(np.sqrt(np.max(np.einsum("nkd,nkd->nk", v, v)))))
        acc = cs(np.append(a, b[-1]), 2)
        amax = max(amax, float(np.sqrt(np.max(np.einsum("nd,nd->n", acc, acc)))))
    return vmax, amax


def _trajectory_length(cs, t: np.ndarray) -> float:
    """Arc length [m] of the spline ``cs`` of times ``t``: 5-point Gauss on 16 equal pieces of
    each interval, a chunk of intervals at a time."""
    k = np.arange(_NODES)
    length = 0.0
    for _, a, b in _intervals(t):
        nodes = k[None, :] * ((b - a) / (_NODES - 1))[:, None] + a[:, None]  # as np.linspace
        nodes[:, -1] = b
        nodes = np.concatenate([nodes[:, :-1].ravel(), b[-1:]])
        length += float(_gauss_pieces(nodes, lambda x: np.linalg.norm(cs(x, 1), axis=1)).sum())
    return length


# A CSV trajectory's bounds: an hour (the longest run) sampled at 1 ms is 3.6 M rows; the file
# a few tens of bytes per row. Past them the file is no trajectory of a run (and would be read
# into memory whole).
MAX_CSV_ROWS = 4_000_000


MAX_CSV_BYTES = 256 << 20


def read_trajectory_csv(path: str | Path, field_: str = "path.csv") -> TrajectoryReference:
    """A `TrajectoryReference` from a CSV file of rows ``t, x, y, z`` [s, m].

    A header line is optional (its names, in any order: t, x, y, z; a unit after a name, as in
    ``t [s]``, is ignored); blank lines, lines starting with ``#`` and a ``# comment`` after a
    row are skipped; a UTF-8 byte-order mark is accepted. Numbers are plain decimals
    (``0.7``, ``-1e-3``; not ``0.7_0``). The file is streamed: its rows take float64 x 4 each,
    at most `MAX_CSV_ROWS` of them. Every error is one line naming the file's line."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(field_, str(path), "an existing CSV file (relative to the scenario file)")
    if path.stat().st_size > MAX_CSV_BYTES:
        raise ConfigError(field_, str(path), f"a CSV file of at most {MAX_CSV_BYTES >> 20} MB")
    rows, lines = array("d"), array("i")  # t, x, y, z per row; the row's line in the file
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:  # -sig: a BOM is no text
            _read_rows(fh, rows, lines, field_, str(path))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(
            field_, str(path), f"a readable UTF-8 CSV file ({first_line(exc)})"
        ) from None
    if len(lines) < 2:
        raise ConfigError(field_, str(path), "at least 2 rows t, x, y, z")
    a = np.frombuffer(rows, dtype=float).reshape(-1, 4)  # no copy
    return TrajectoryReference(
        a[:, 0].copy(), a[:, 1:], source=str(path), lines=np.frombuffer(lines, dtype=np.int32)
    )


def _read_rows(lines_in, rows: array, lines: array, field_: str, source: str) -> None:
    """Rows of ``lines_in`` (an open text file) appended to ``rows`` (4 floats each) and their
    line numbers to ``lines``; a header sets the column order. One-line errors."""
    order, header, last_t = None, False, -math.inf
    for lineno, line in enumerate(lines_in, 1):
        if "#" in line:
            line = line.split("#", 1)[0]
        s = line.strip()
        if not s:
            continue
        values = _numbers(s)
        if values is None:
            if len(lines) or header:
                raise ConfigError(
                    f"{field_} line {lineno}", s, "a row of 4 numbers t, x, y, z [s, m]"
                )
            order, header = _header(s, f"{field_} line {lineno}"), True
            continue
        if order is not None and len(values) == 4:
            values = [values[i] for i in order]
        if (  # the common row is checked here; any other in full, with its one-line error
            last_t == -math.inf
            or len(values) != 4
            or not values[0] > last_t
            or not math.isfinite(values[0] + values[1] + values[2] + values[3])
        ):
            _check_row(values, last_t, s, f"{field_} line {lineno}")
        if len(lines) >= MAX_CSV_ROWS:
            raise ConfigError(field_, source, f"at most {MAX_CSV_ROWS} rows t, x, y, z")
        rows.extend(values)
        lines.append(lineno)
        last_t = values[0]


def _numbers(s: str) -> list[float] | None:
    """The comma-separated cells of ``s`` as numbers, or None if one is not a plain decimal
    (``float`` alone would also take ``0.7_0`` and non-ASCII digits)."""
    if "_" in s or not s.isascii():
        return None
    try:
        return [float(c) for c in s.split(",")]
    except ValueError:
        return None


def _check_row(values: list[float], last_t: float, s: str, where: str) -> None:
    """A row of 4 finite numbers, its time 0 for the first row, else after ``last_t``."""
    if len(values) != 4 or not all(map(math.isfinite, values)):
        raise ConfigError(where, s, "a row of 4 finite numbers t, x, y, z [s, m]")
    if last_t == -math.inf and values[0] != 0.0:
        raise ConfigError(where, s, "a first time t = 0 [s]")
    if values[0] <= last_t:
        raise ConfigError(
            where, s, f"a time t > {last_t!r} s (the row before; strictly increasing)"
        )


def _header(s: str, where: str) -> list[int]:
    """The column order a header line gives (names t, x, y, z in any order, units ignored)."""
    names = [(re.match(r"[A-Za-z]+", c.strip()) or [""])[0].lower() for c in s.split(",")]
    if sorted(names) != ["t", "x", "y", "z"]:
        raise ConfigError(where, s, "a header naming the columns t, x, y, z (or no header)")
    return [names.index(k) for k in "txyz"]
