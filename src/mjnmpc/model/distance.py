"""Signed distances between link capsules and spheres, as CasADi expressions.

They equal MuJoCo's ``mj_geomDistance`` for capsule-sphere pairs (``tests/test_model.py``).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

__all__ = ["point_segment_distance", "capsule_sphere_distance", "soft_min"]


def point_segment_distance(p: Any, a: Any, b: Any) -> Any:
    """Euclidean distance [m] from point ``p`` to the segment ``a``-``b`` (3-vectors).

    The clamp of the projection parameter makes this C^1 (distance to a convex set), which is
    what a derivative-based solver needs; the norm is only non-smooth on the segment itself.
    """
    ab = b - a
    t = ca.dot(p - a, ab) / ca.dot(ab, ab)
    t = ca.fmin(ca.fmax(t, 0), 1)
    return ca.norm_2(p - (a + t * ab))


def capsule_sphere_distance(
    a: Any, b: Any, capsule_radius: Any, centre: Any, sphere_radius: Any
) -> Any:
    """Signed distance [m] between a capsule (axis ``a``-``b``) and a sphere; < 0 is penetration."""
    return point_segment_distance(centre, a, b) - capsule_radius - sphere_radius


def soft_min(values: Any, sharpness: float) -> Any:
    """A smooth lower bound of ``min(values)``: -log(sum exp(-k v)) / k, within log(n)/k [m]."""
    v = ca.vertcat(*values) if isinstance(values, (list, tuple)) else values
    lo = ca.mmin(v)
    return lo - ca.log(ca.sum1(ca.exp(-sharpness * (v - lo)))) / sharpness
