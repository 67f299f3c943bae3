"""Signed distances between link capsules and spheres, as CasADi expressions.

They equal MuJoCo's ``mj_geomDistance`` for capsule-sphere pairs (``tests/test_model.py``).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

__all__ = [
    "point_segment_distance",
    "segment_projection",
    "capsule_sphere_distance",
    "soft_min",
    "soft_min_weights",
]


def point_segment_distance(p: Any, a: Any, b: Any) -> Any:
    """Euclidean distance [m] from point ``p`` to the segment ``a``-``b`` (3-vectors).

    The clamp of the projection parameter makes this C^1 (distance to a convex set), which is
    what a derivative-based solver needs; the norm is only non-smooth on the segment itself.
    """
    _, _, x = segment_projection(p, a, b)
    return ca.norm_2(p - x)


def segment_projection(p: Any, a: Any, b: Any) -> tuple[Any, Any, Any]:
    """The point of the segment ``a``-``b`` nearest to ``p``: ``(s, t, x)`` with s the
    projection parameter on the line, t = s clamped to [0, 1] and x = a + t (b - a)."""
    ab = b - a
    s = ca.dot(p - a, ab) / ca.dot(ab, ab)
    t = ca.fmin(ca.fmax(s, 0), 1)
    return s, t, a + t * ab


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


def soft_min_weights(values: Any, sharpness: float) -> Any:
    """The gradient of `soft_min` in ``values``: the weights w = softmax(-k v) (they sum to 1).
    Its Hessian is k (w w' - diag(w)), which `mjnmpc.control.backends.chain_stage` uses."""
    v = ca.vertcat(*values) if isinstance(values, (list, tuple)) else values
    ex = ca.exp(-sharpness * (v - ca.mmin(v)))
    return ex / ca.sum1(ex)
