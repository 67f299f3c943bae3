"""Vectorised numpy forward kinematics (Eq. 1) and capsule distances, for logging and checks."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.robot.params import ArmParams

__all__ = [
    "joint_points_np",
    "capsule_clearance",
    "point_segment_distance_np",
    "segments_clearance",
]


def joint_points_np(arm: ArmParams, q: ArrayLike) -> np.ndarray:
    """Shoulder, elbow, wrist, end-effector [m] for joint angles ``q`` (..., 4): shape (..., 4, 3)."""
    q = np.asarray(q, dtype=float)
    l2, l3, l4 = arm.lengths[1:]
    a2 = q[..., 1]
    a3 = a2 + q[..., 2]
    a4 = a3 + q[..., 3]
    r = np.stack(
        [
            np.zeros_like(a2),
            l2 * np.cos(a2),
            l2 * np.cos(a2) + l3 * np.cos(a3),
            l2 * np.cos(a2) + l3 * np.cos(a3) + l4 * np.cos(a4),
        ],
        axis=-1,
    )
    z = np.stack(
        [
            np.zeros_like(a2),
            l2 * np.sin(a2),
            l2 * np.sin(a2) + l3 * np.sin(a3),
            l2 * np.sin(a2) + l3 * np.sin(a3) + l4 * np.sin(a4),
        ],
        axis=-1,
    )
    c1 = np.cos(q[..., 0])[..., None]
    s1 = np.sin(q[..., 0])[..., None]
    return np.stack([c1 * r, s1 * r, z], axis=-1)


def point_segment_distance_np(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Distance [m] from points ``p`` to segments ``a``-``b`` (broadcasting over leading axes)."""
    p, a, b = np.asarray(p, dtype=float), np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def capsule_clearance(
    arm: ArmParams, points: ArrayLike, centre: ArrayLike, radius: ArrayLike
) -> np.ndarray:
    """Minimum signed distance [m] between the link capsules at ``points`` (..., 4, 3) and a sphere."""
    c = np.asarray(centre, dtype=float)
    pts = np.asarray(points, dtype=float)
    d = [point_segment_distance_np(c, pts[..., k, :], pts[..., k + 1, :]) for k in range(3)]
    return np.min(np.stack(d, -1), -1) - arm.capsule_radius - np.asarray(radius, dtype=float)


def segments_clearance(
    segments: ArrayLike, radii: ArrayLike, centre: ArrayLike, radius: ArrayLike
) -> float:
    """Minimum signed distance [m] between capsules (axes ``segments`` (K, 2, 3), ``radii``
    (K,)) and a sphere."""
    segs = np.asarray(segments, dtype=float)
    d = point_segment_distance_np(np.asarray(centre, dtype=float), segs[:, 0], segs[:, 1])
    return float(np.min(d - np.asarray(radii)) - np.asarray(radius, dtype=float))
