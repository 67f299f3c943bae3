"""What the replay adds to MuJoCo's scene: the colours, the desired path as a polyline, the
closest link-obstacle pair (MuJoCo's ``mj_geomDistance``), the run's contacts from its log, the
lines and spheres drawn into an `mujoco.MjvScene`, and the marks drawn over the image (rings and
lines at projected points, seen even where the arm stands in front of them)."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from mjnmpc._mujoco import mujoco

__all__ = [
    "Contact",
    "Pair",
    "add_line",
    "add_sphere",
    "closest_pair",
    "contact_spans",
    "distance_pairs",
    "draw_ring",
    "draw_segment",
    "project",
    "recolour",
    "simplify",
]

Colour = Sequence[float]  # RGBA in [0, 1] for the scene's geoms, RGB in [0, 255] on the image
MAX_TRAIL_SEGMENTS = 300  # trail decimated to this many line segments over the whole run
OBSTACLE_RGB = (0.85, 0.15, 0.15)  # every obstacle geom


class Contact(NamedTuple):
    """A stretch of the run with a link touching an obstacle, as the video shows it.

    Attributes:
        start: [s] the first contact bin's time.
        end: [s] the end of the last contact bin.
        deepest: [s] the bin of least signed distance.
        point: (3,) [m] the middle of the closest pair then (None: no distance pairs).
        normal: (3,) unit vector along the pair then (None: no distance pairs).
    """

    start: float
    end: float
    deepest: float
    point: np.ndarray | None
    normal: np.ndarray | None


def recolour(model: mujoco.MjModel) -> None:
    """Links in greys, obstacles in red: geoms named ``obstacle*`` are obstacles; the others on
    a moving body are the arm's (each keeps its lightness, so the links stay distinct); the
    world's other geoms (the floor, a user scene's fixtures) keep their colours."""
    for g in range(model.ngeom):
        if model.geom(g).name.startswith("obstacle"):
            model.geom_rgba[g, :3] = OBSTACLE_RGB
        elif model.geom_bodyid[g] != 0:
            r, gr, b = model.geom_rgba[g, :3]
            model.geom_rgba[g, :3] = 0.35 + 0.6 * (0.299 * r + 0.587 * gr + 0.114 * b)
            model.geom_matid[g] = -1  # a material's colour would win over the geom's


def simplify(points: np.ndarray, tol: float) -> np.ndarray:
    """The polyline through ``points`` (N, 3) [m] with fewest vertices within ``tol`` [m] of it
    (Ramer-Douglas-Peucker), at most MAX_TRAIL_SEGMENTS segments."""
    p = np.asarray(points, float).reshape(-1, 3)
    if len(p) > 4 * MAX_TRAIL_SEGMENTS:  # a first decimation bounds the work
        step = len(p) // (4 * MAX_TRAIL_SEGMENTS)
        p = p[np.unique(np.r_[np.arange(0, len(p), step), len(p) - 1])]
    if len(p) < 3:
        return p
    keep = np.zeros(len(p), bool)
    keep[[0, -1]] = True
    stack = [(0, len(p) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = p[i], p[j]
        ab = b - a
        n2 = float(ab @ ab)
        seg = p[i + 1 : j] - a
        if n2 > 0:
            seg = seg - np.outer(np.clip(seg @ ab / n2, 0, 1), ab)
        d = np.linalg.norm(seg, axis=1)
        k = int(np.argmax(d))
        if d[k] > tol:
            keep[i + 1 + k] = True
            stack += [(i, i + 1 + k), (i + 1 + k, j)]
    out = p[keep]
    step = max(1, int(np.ceil((len(out) - 1) / MAX_TRAIL_SEGMENTS)))
    return out[np.unique(np.r_[np.arange(0, len(out), step), len(out) - 1])]


def distance_pairs(model: mujoco.MjModel) -> np.ndarray:
    """(P, 2) geom ids of the link-obstacle pairs the plant measures: its geom-to-geom
    ``mjSENS_GEOMDIST`` sensors (`mjnmpc.sim.plant.build_spec` adds one per pair)."""
    geom = mujoco.mjtObj.mjOBJ_GEOM
    rows = [
        (int(model.sensor_objid[s]), int(model.sensor_refid[s]))
        for s in range(model.nsensor)
        if model.sensor_type[s] == mujoco.mjtSensor.mjSENS_GEOMDIST
        and model.sensor_objtype[s] == geom
        and model.sensor_reftype[s] == geom
    ]
    return np.asarray(rows, int).reshape(-1, 2)


class Pair(NamedTuple):
    """The closest link-obstacle pair.

    Attributes:
        distance: [m] signed (< 0: penetration).
        points: (2, 3) [m] the link's point and the obstacle's.
        link: The link's geom id.
        obstacle: The obstacle's geom id.
    """

    distance: float
    points: np.ndarray
    link: int
    obstacle: int

    def normal(self, data: mujoco.MjData) -> np.ndarray:
        """The pair's unit direction (link to obstacle); for coincident points (touching), from
        the obstacle geom's centre (in ``data``) to them."""
        d = self.points[1] - self.points[0]
        if float(np.linalg.norm(d)) < 1e-9:
            d = self.points.mean(axis=0) - data.geom_xpos[self.obstacle]
        return d / max(float(np.linalg.norm(d)), 1e-12)


def closest_pair(
    model: mujoco.MjModel, data: mujoco.MjData, pairs: np.ndarray, distmax: float
) -> Pair | None:
    """The pair of ``pairs`` (P, 2 geom ids) of least signed distance in the state of ``data``
    (poses computed), if closer than ``distmax`` [m] (`mujoco.mj_geomDistance`)."""
    fromto = np.zeros(6)
    best: Pair | None = None
    for g1, g2 in pairs:
        d = mujoco.mj_geomDistance(model, data, int(g1), int(g2), distmax, fromto)
        if d < (distmax if best is None else best.distance):
            best = Pair(float(d), fromto.reshape(2, 3).copy(), int(g1), int(g2))
    return best


def contact_spans(t: np.ndarray, clearance: np.ndarray) -> list[tuple[int, int]]:
    """``[(first, last)]`` bin indices of each run of consecutive bins with a signed distance
    <= 0 (a link touching an obstacle)."""
    touch = np.asarray(clearance, float) <= 0
    if not touch.any():
        return []
    edges = np.diff(np.r_[0, touch.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def add_line(
    scene: mujoco.MjvScene, a: Sequence[float], b: Sequence[float], rgba: Colour, width: float
) -> None:
    """A line from ``a`` to ``b`` [m], ``width`` [px] wide, into ``scene`` (if it has room)."""
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        g,
        mujoco.mjtGeom.mjGEOM_LINE,
        np.zeros(3),
        np.zeros(3),
        np.eye(3).ravel(),
        np.asarray(rgba, np.float32),
    )
    mujoco.mjv_connector(
        g, mujoco.mjtGeom.mjGEOM_LINE, width, np.asarray(a, float), np.asarray(b, float)
    )
    scene.ngeom += 1


def add_sphere(
    scene: mujoco.MjvScene,
    centre: Sequence[float],
    radius: float,
    rgba: Colour,
    emission: float = 0.0,
) -> None:
    """A sphere of ``radius`` [m] at ``centre`` [m] into ``scene`` (if it has room);
    ``emission`` lifts its shading towards its flat colour."""
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        g,
        mujoco.mjtGeom.mjGEOM_SPHERE,
        np.array([radius, radius, radius]),
        np.asarray(centre, float),
        np.eye(3).ravel(),
        np.asarray(rgba, np.float32),
    )
    g.emission = emission
    scene.ngeom += 1


# -- marks drawn on the image, over the scene ----------------------------------------------------


def project(glcam: Any, points: np.ndarray, width: int, height: int) -> np.ndarray | None:
    """(N, 2) pixel coordinates (x right, y down, from the top-left corner) of ``points`` (N, 3)
    [m] seen by ``glcam`` (an `mujoco.MjvGLCamera`: the average of the scene's two eyes,
    `mujoco.mjv_averageCamera`, for a mono image); None if a point lies behind the camera's near
    plane."""
    pos, fwd, up = (np.asarray(v, float) for v in (glcam.pos, glcam.forward, glcam.up))
    rel = np.asarray(points, float).reshape(-1, 3) - pos
    depth = rel @ fwd
    if np.any(depth <= glcam.frustum_near):
        return None
    near = glcam.frustum_near
    half_h = (glcam.frustum_top - glcam.frustum_bottom) / 2 / near
    mid_y = (glcam.frustum_top + glcam.frustum_bottom) / 2 / near
    half_w = half_h * width / height
    x = rel @ np.cross(fwd, up) / depth - glcam.frustum_center / near
    y = rel @ up / depth - mid_y
    return np.stack([(x / half_w + 1) / 2 * width, (1 - y / half_h) / 2 * height], axis=1)


@functools.lru_cache(maxsize=16)
def _ring(radius: float, thickness: float) -> tuple[np.ndarray, np.ndarray]:
    r = int(np.ceil(radius + thickness))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    keep = np.abs(np.hypot(dy, dx) - radius) <= thickness / 2
    return dy[keep], dx[keep]


def _paint(img: np.ndarray, ys: np.ndarray, xs: np.ndarray, rgb: Colour) -> None:
    h, w = img.shape[:2]
    inside = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
    img[ys[inside], xs[inside]] = rgb


def draw_ring(
    img: np.ndarray, centre: np.ndarray, radius: float, thickness: float, rgb: Colour
) -> None:
    """A ring of ``radius`` and ``thickness`` [px] around ``centre`` (x, y) [px] on ``img``."""
    dy, dx = _ring(float(radius), float(thickness))
    cx, cy = (int(round(v)) for v in centre)
    _paint(img, cy + dy, cx + dx, rgb)


def draw_segment(img: np.ndarray, a: np.ndarray, b: np.ndarray, width: float, rgb: Colour) -> None:
    """A line ``width`` [px] wide from ``a`` to ``b`` (x, y) [px] on ``img``."""
    n = int(np.ceil(np.hypot(*(np.asarray(b) - np.asarray(a))))) + 1
    n = min(n, 4 * sum(img.shape[:2]))  # a point far outside the image: bounded work
    s = np.linspace(0.0, 1.0, n)[:, None]
    p = np.rint(np.asarray(a) + s * (np.asarray(b) - np.asarray(a))).astype(int)
    dy, dx = _ring(0.0, float(width))
    _paint(img, (p[:, 1, None] + dy).ravel(), (p[:, 0, None] + dx).ravel(), rgb)
