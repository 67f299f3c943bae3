"""The two 2-D views of a run's workspace, chosen from the path's own plane (`choose_views`): a
plane fitted to the desired path by SVD; the in-plane view, and the edge-on view that shows how
far the obstacles stand off the plane."""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["View", "choose_views", "path_points", "SNAP_DEG"]

SNAP_DEG = 10.0  # a fitted direction within this angle of a coordinate axis is that axis
AXES = np.eye(3)


class View(NamedTuple):
    """A 2-D projection of the workspace.

    Attributes:
        name: ``"in-plane"`` (the path's own plane) or ``"edge-on"``.
        axes: (2, 3) orthonormal directions drawn horizontally and vertically.
        labels: The axis labels, e.g. ``("x [m]", "y [m]")``.
    """

    name: str
    axes: np.ndarray
    labels: tuple[str, str]

    def project(self, points: ArrayLike) -> np.ndarray:
        """(..., 3) points [m] -> (..., 2) coordinates in this view [m]."""
        return np.asarray(points, dtype=float) @ self.axes.T

    @property
    def title(self) -> str:
        names = [lab.split(" [")[0] for lab in self.labels]
        pair = "–".join(names) if all(len(n) == 1 for n in names) else ""
        return f"{self.name} ({pair})" if pair else self.name


def _snap(v: np.ndarray) -> tuple[np.ndarray, int | None]:
    """``v`` as a coordinate axis if within SNAP_DEG of one (and which), else itself, signed so
    that its largest component is positive."""
    i = int(np.argmax(np.abs(v)))
    if abs(v[i]) >= np.cos(np.radians(SNAP_DEG)):
        return AXES[i].copy(), i
    return v * np.sign(v[i]), None


def _label(v: np.ndarray, i: int | None) -> str:
    if i is not None:
        return f"{'xyz'[i]} [m]"
    return f"({v[0]:+.2f}, {v[1]:+.2f}, {v[2]:+.2f}) · p [m]"


def choose_views(path: ArrayLike) -> tuple[View, View]:
    """The two 2-D views of a path (N, 3) [m]: in its plane, and edge-on. (`plot_log` passes
    the desired path with its waypoints, `path_points`, so a short run along one side of a
    rectangle still finds the rectangle's plane.)

    A plane is fitted to the path by SVD (its normal: the direction of least spread). A fitted
    direction within 10° of a coordinate axis is snapped to it, so the views of the usual
    axis-aligned paths are coordinate planes with labelled axes. The in-plane view spans the
    two directions of most spread (an x–y path is seen from above; a straight line in the
    vertical plane through it); the edge-on view spans the normal and one in-plane direction,
    with z vertical where it can be (a vertical plane is then seen from the side, a horizontal
    one along its longer side).
    """
    p = np.asarray(path, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    spread = p - p.mean(0) if len(p) else np.zeros((1, 3))
    if len(p) < 2 or np.abs(spread).max() < 1e-9:  # a point: the paper's y–z and x–z
        vt = AXES[[1, 2, 0]]
    else:
        _, sv, vt = np.linalg.svd(spread, full_matrices=True)
        if sv[1] <= 1e-3 * sv[0]:  # a straight line: the vertical plane through it (a side
            # view); for a vertical line, the plane through it and x
            u1 = vt[0]
            up = AXES[2] if abs(u1[2]) < np.cos(np.radians(SNAP_DEG)) else AXES[0]
            u2 = up - (up @ u1) * u1
            u2 /= np.linalg.norm(u2)
            vt = np.stack([u1, u2, np.cross(u1, u2)])
    normal, k_n = _snap(vt[2])
    if k_n is not None:  # an axis-aligned plane: the two other coordinate axes, in x, y, z order
        plane = [i for i in range(3) if i != k_n]
        a, b = plane
        in_plane = View("in-plane", AXES[plane], (_label(AXES[a], a), _label(AXES[b], b)))
        extent = np.ptp(p, axis=0) if len(p) else np.zeros(3)
        # edge-on: the normal and an in-plane axis along which the path extends (not a line's
        # cross direction): the one that puts z vertical, else the longer one
        flat = extent < 1e-3 * max(float(extent.max()), 1e-12)
        cands = sorted(plane, key=lambda i: (bool(flat[i]), 2 not in (i, k_n), -extent[i], i))
        a, b = sorted((cands[0], k_n))
        edge = View("edge-on", AXES[[a, b]], (_label(AXES[a], a), _label(AXES[b], b)))
        return in_plane, edge
    (u1, k1), (u2, k2) = _snap(vt[0]), _snap(vt[1])
    if k1 is None or k2 is None or k1 == k2:  # keep the fitted, orthonormal directions
        u1, k1 = vt[0] * np.sign(vt[0][np.argmax(np.abs(vt[0]))]), None
        u2 = np.cross(normal, u1)
        k2 = None
    if abs(u1[2]) > abs(u2[2]):  # the more vertical direction drawn vertically
        (u1, k1), (u2, k2) = (u2, k2), (u1, k1)
    in_plane = View("in-plane", np.stack([u1, u2]), (_label(u1, k1), _label(u2, k2)))
    edge = View("edge-on", np.stack([u1, normal]), (_label(u1, k1), _label(normal, None)))
    return in_plane, edge


def path_points(log: Mapping[str, np.ndarray]) -> np.ndarray:
    """The points a run's path plane is fitted to: the desired path as run, and its waypoints."""
    wp = np.asarray(log.get("waypoints", np.zeros((0, 3))), float)
    wp = wp.reshape(-1, 3) if wp.size % 3 == 0 else np.zeros((0, 3))
    return np.vstack([np.asarray(log["ref_fine"], float).reshape(-1, 3), wp])
