"""Obstacle slots: the NLP is compiled once per problem shape with a fixed number of obstacle
slots, and each sample fills them with the obstacles that can matter over the horizon.

Why this is exact enough. Eq. (11)'s obstacle term depends on the pair distances only through
D_o, a soft minimum over the link-obstacle pairs (`mjnmpc.model.distance.soft_min`,
-log(sum exp(-k d)) / k with k = ``Do_sharpness``). Let d_min(j) be the smallest pair distance
at prediction step j over *all* obstacles. If every pair left out at step j is at least
``band`` farther than d_min(j), leaving the m omitted pairs out changes D_o(j) by at most

    log(1 + m exp(-k band)) / k  <=  m exp(-k band) / k          [m],

so ``band = log(m_max / (k tol)) / k`` keeps that change below ``tol`` (`SLOT_TOLERANCE`,
0.1 mm) for up to m_max omitted pairs: with the paper's k = 100 1/m and a thousand obstacles of
three capsules, band = 0.13 m. The tolerance is small against the soft minimum's own bias,
log(pairs) / k (6.6 cm for 256 spheres and three capsules): compiling every obstacle in moves
D_o by far more than the slots' omissions do. Hard constraints cannot change either: an omitted pair is farther
than the nearest one, which is in a slot and bounded. The obstacles are chosen on a predicted
trajectory (the previous plan, shifted) and checked again on the solution's; if an omitted
obstacle comes within the band on the solution, it is added and the NLP solved again, so the
solution that is applied always satisfies the bound (moving obstacles are evaluated at each
prediction step's own time). When more obstacles qualify than there are slots, the controller
says so in one line and recompiles with more slots; it never drops one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.robot.geometry import point_segment_distance_np

__all__ = [
    "ObstacleArrays",
    "SLOT_TOLERANCE",
    "band_for",
    "pair_distances",
    "select",
    "DUMMY_CENTRE",
    "EMPTY_RADIUS",
    "stage_variants",
]

SLOT_TOLERANCE = 1e-4  # [m] bound on the change of every D_o(k+j) from the omitted obstacles
# An empty slot holds a sphere 1 km away (every coordinate 1e3 m; a scene's are at most 100 m)
# with radius -1 m. Its terms of D_o and of its derivatives are exactly zero for Do_sharpness >=
# `mjnmpc.control.problem.MIN_SHARPNESS` (exp(-k d) underflows: it is >= 1.5 km from anything
# within 100 m), and the radius marks it: every obstacle's radius is > 0 (`SphereObstacle`), and
# a radius does not move, so a moving obstacle, however far it goes, is never taken for an
# empty slot. The condensed backend skips the work of the empty slots after the last occupied
# one (`CondensedSqp`'s stage variants).
DUMMY_CENTRE = 1e3  # [m]
EMPTY_RADIUS = -1.0  # [m]


def band_for(sharpness: float, n_pairs: int, tol: float = SLOT_TOLERANCE) -> float:
    """The distance band [m] that bounds the soft minimum's change by ``tol`` for ``n_pairs``
    omitted pairs (module docstring)."""
    return max(math.log(max(n_pairs, 1) / (sharpness * tol)), 0.0) / sharpness


class ObstacleArrays:
    """The spheres of a task as arrays, for vectorised centres and distances.

    Args:
        obstacles: `mjnmpc.world.obstacles.SphereObstacle`s (constant velocity).
    """

    def __init__(self, obstacles: Sequence) -> None:
        self.n = len(obstacles)
        self.centres = np.array([o.centre for o in obstacles], dtype=float).reshape(-1, 3)
        self.velocities = np.array([o.velocity for o in obstacles], dtype=float).reshape(-1, 3)
        self.radii = np.array([o.radius for o in obstacles], dtype=float)
        self.moving = bool(np.any(self.velocities != 0))
        self._still: dict[int, np.ndarray] = {}  # read-only views, by number of times

    def centres_at(self, ts: ArrayLike) -> np.ndarray:
        """Centres (len(ts), n, 3) [m] at times ``ts`` [s] (read-only when none moves)."""
        ts = np.asarray(ts, dtype=float)
        if not self.moving:  # the same view at every sample
            view = self._still.get(len(ts))
            if view is None:
                view = self._still[len(ts)] = np.broadcast_to(self.centres, (len(ts), self.n, 3))
            return view
        return self.centres[None] + ts[:, None, None] * self.velocities[None]


def pair_distances(
    segments: ArrayLike, capsule_radii: ArrayLike, centres: ArrayLike, radii: ArrayLike
) -> np.ndarray:
    """Signed capsule-sphere distances [m]: ``segments`` (S, K, 2, 3) capsule axes at S steps,
    ``centres`` (S, n, 3) sphere centres at the same steps -> (S, K, n). The models' own
    point-segment distance (`clearance_np`'s), broadcast over steps, capsules and spheres."""
    segments = np.asarray(segments, dtype=float)
    d = point_segment_distance_np(
        np.asarray(centres, dtype=float)[:, None, :, :],
        segments[:, :, None, 0, :],
        segments[:, :, None, 1, :],
    )
    return d - np.asarray(capsule_radii)[None, :, None] - np.asarray(radii)[None, None, :]


def select(dist: np.ndarray, band: float) -> np.ndarray:
    """Indices of the obstacles that can matter, nearest first: those with a pair within
    ``band`` of the step's smallest pair distance at some step. ``dist`` is (S, K, n)."""
    per_obs = dist.min(axis=1)  # (S, n)
    near = per_obs - per_obs.min(axis=1, keepdims=True)  # (S, n), >= 0
    need = np.flatnonzero((near < band).any(axis=0))
    return need[np.argsort(per_obs.min(axis=0)[need], kind="stable")]


def stage_variants(k: int) -> tuple[int, ...]:
    """The occupied-slot counts the condensed backend compiles a stage for, with ``k`` slots:
    2 and k (a stage whose last occupied slot is the first or second runs the 2-slot code, any
    other the k-slot one). The paper's scenes have one or two obstacles. Each further variant
    costs compile time for scenes with 3 to k - 1 obstacles near: on paper-workspace at Np =
    Nc = 5 with 8 slots, (1, 2, 4, 8) built in 6.8 s and (2, 8) in 5.0 s (-O1, cold) for the same
    0.37 ms a solve; (1, 8) left the 2-sphere scene at 0.46 ms, as with no variants."""
    return tuple(sorted({min(2, k), k}))
