"""Collision capsules fitted around an arm's links, for the planner (numpy and scipy; no CasADi).

Each link's geometry is the union of convex pieces, one per collision geom (MuJoCo collides with
a mesh's convex hull; boxes, cylinders, spheres, ellipsoids and capsules are convex), each given
as balls (points with radii) whose hull is, or holds, the piece: a mesh its hull's vertices, a box
its corners, a cylinder two circumscribed 32-gons, a sphere itself, a capsule its two end balls,
an ellipsoid 400 surface samples scaled by 1.02. A capsule holds a ball (p, r) iff
dist(p, axis) + r <= R, and a capsule is convex, so a capsule that holds the balls holds their
hull: every fitted capsule encloses its geometry by construction (nothing sticks out).

The fit, for one axis (a point c and a unit direction u): with t_i, rho_i each ball's axial and
radial coordinates and a radius R >= max(rho_i + r_i), the axis segment must meet every
[t_i - h_i, t_i + h_i], h_i = sqrt((R - r_i)^2 - rho_i^2); the shortest such segment runs from
max(t_i - h_i) back to min(t_i + h_i), and the volume pi R^2 L + 4/3 pi R^3 is then minimised over
R (a bounded 1-D search) and over the axis (2 angles and 2 offsets, Nelder-Mead from the
principal axis).

A link whose one capsule sticks out more than `SPLIT_ABOVE` (hands, heads, L-shaped links) is cut
by planes across its principal axis into 2, then 3 slabs, one capsule each. A slab's balls are
the hull vertices inside it plus the points where hull edges cross its planes, so enclosure still
holds. A split is kept if it cuts the worst outward gap by at least 20 %. (The floor of the gap
is set by the hemispherical ends against flat faces: 20-35 mm on typical mesh links.)

Reported per link: the worst outward gap (how far the capsules stick out past the link: the
largest distance from a sample of their surface to the geometry) and the volume ratio (capsules'
volume over the pieces' hull volumes). Fits are cached by the hash of the balls.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Capsule", "LinkFit", "fit_link", "fit_links", "link_geoms", "SPLIT_ABOVE"]

SPLIT_ABOVE = 0.03  # [m] worst outward gap of one capsule above which a link is split
MAX_CAPSULES = 3  # per link
CYLINDER_SIDES = 32
FIT_VERSION = 1  # bump when the fit changes: cached fits are then made again


@dataclass(frozen=True)
class Capsule:
    """A capsule in its body's frame: axis from ``a`` to ``b`` [m], ``radius`` [m]."""

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class LinkFit:
    """The capsules of one link and how well they fit.

    Attributes:
        body: The link (a MuJoCo body name).
        capsules: Its capsules, in the body's frame.
        source: ``"collision"`` (its collision geoms) or ``"visual"`` (it had none).
        gap: Worst outward gap [m]: how far the capsules stick out past the geometry.
        volume_ratio: The capsules' volume over the geometry's (overlapping pieces counted
            twice, so the ratio is understated where they overlap).
    """

    body: str
    capsules: tuple[Capsule, ...]
    source: str
    gap: float
    volume_ratio: float


class _Piece:
    """A convex piece in the body frame: balls (n, 4) that it is the hull of, and its hull."""

    def __init__(self, balls: np.ndarray, round_: bool) -> None:
        from scipy.spatial import ConvexHull

        self.balls = balls
        self.round = round_  # spheres and capsules: the balls are kept whole when slabbed
        pts = balls[:, :3]
        if round_:  # a polytope close to the balls, for gaps and volumes
            pts = np.vstack([c + r * _sphere_points(150) for c, r in zip(pts, balls[:, 3])])
        hull = ConvexHull(pts)
        self.hull = ConvexHull(pts[hull.vertices])
        self.volume = float(hull.volume)
        if not round_:
            keep = self.hull.points
            self.balls = np.c_[keep, np.zeros(len(keep))]


def _sphere_points(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (a Fibonacci sphere)."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = np.pi * (1 + 5**0.5) * i
    return np.c_[np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)]


def _geom_piece(model: Any, g: int) -> _Piece:
    """Geom ``g`` of a compiled model as a convex piece in its body's frame."""
    from mjnmpc._mujoco import mujoco

    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, np.asarray(model.geom_quat[g], dtype=float))
    rot = flat.reshape(3, 3)
    kind, s = int(model.geom_type[g]), model.geom_size[g]
    T = mujoco.mjtGeom
    radii = None
    if kind == T.mjGEOM_MESH:
        k = int(model.geom_dataid[g])
        a, n = model.mesh_vertadr[k], model.mesh_vertnum[k]
        local = model.mesh_vert[a : a + n].astype(float)
    elif kind == T.mjGEOM_BOX:
        local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s
    elif kind == T.mjGEOM_CYLINDER:
        ang = np.linspace(0, 2 * np.pi, CYLINDER_SIDES, endpoint=False)
        rr = s[0] / np.cos(np.pi / CYLINDER_SIDES)  # the circumscribed polygon holds the circle
        ring = np.c_[rr * np.cos(ang), rr * np.sin(ang)]
        local = np.r_[
            np.c_[ring, np.full(CYLINDER_SIDES, -s[1])], np.c_[ring, np.full(CYLINDER_SIDES, s[1])]
        ]
    elif kind == T.mjGEOM_SPHERE:
        local, radii = np.zeros((1, 3)), np.array([s[0]])
    elif kind == T.mjGEOM_CAPSULE:
        local, radii = np.array([[0, 0, -s[1]], [0, 0, s[1]]]), np.full(2, s[0])
    elif kind == T.mjGEOM_ELLIPSOID:
        local = _sphere_points(400) * s * 1.02  # 1.02 covers the facets between the samples
    else:
        raise ValueError(f"geom type {kind} cannot be fitted")
    centres = local @ rot.T + model.geom_pos[g]
    balls = np.c_[centres, np.zeros(len(centres)) if radii is None else radii]
    return _Piece(balls, radii is not None)


def link_geoms(model: Any, body: int, visual: bool = True) -> tuple[list[int], str]:
    """The geoms a link is fitted around: its collision geoms (contype or conaffinity nonzero,
    not planes, heightfields or SDFs), else (``visual``) its visual ones; and which
    (``collision``/``visual``)."""
    from mjnmpc._mujoco import mujoco

    T = mujoco.mjtGeom
    fittable = {
        int(t)
        for t in (
            T.mjGEOM_MESH,
            T.mjGEOM_BOX,
            T.mjGEOM_CYLINDER,
            T.mjGEOM_SPHERE,
            T.mjGEOM_CAPSULE,
            T.mjGEOM_ELLIPSOID,
        )
    }
    mine = [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body and int(model.geom_type[g]) in fittable
    ]
    col = [g for g in mine if model.geom_contype[g] or model.geom_conaffinity[g]]
    if col or not visual:
        return col, "collision"
    return mine, "visual"


# -- the fit -------------------------------------------------------------------------------------
def _frame(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = u / np.linalg.norm(u)
    h = np.zeros(3)
    h[np.argmin(np.abs(u))] = 1.0
    e1 = np.cross(u, h)
    e1 /= np.linalg.norm(e1)
    return u, e1, np.cross(u, e1)


def _best_on_axis(balls: np.ndarray, c: np.ndarray, u: np.ndarray):
    """The least-volume capsule on the line (c, u) that holds the balls: (volume, R, ta, tb).

    The volume is minimised over R on a grid, refined twice around its best point (vectorised:
    a bounded scalar search per axis costs ten times more in calls)."""
    d = balls[:, :3] - c
    t = d @ u
    rho2 = np.maximum(np.einsum("ij,ij->i", d, d) - t * t, 0.0)
    r = balls[:, 3]
    r_min = float(np.max(np.sqrt(rho2) + r))
    lo, hi = r_min, r_min + float(np.ptp(t)) + 1e-9

    def volumes(R: np.ndarray):
        h = np.sqrt(np.maximum((R[:, None] - r) ** 2 - rho2, 0.0))
        ta, tb = np.min(t + h, axis=1), np.max(t - h, axis=1)
        return np.pi * R * R * np.maximum(tb - ta, 0.0) + 4 / 3 * np.pi * R**3, ta, tb

    for _ in range(3):
        R = np.linspace(lo, hi, 25)
        v, ta, tb = volumes(R)
        i = int(np.argmin(v))
        step = R[1] - R[0]
        lo, hi = max(r_min, R[i] - step), R[i] + step
    R_best, ta, tb = float(R[i]), float(ta[i]), float(tb[i])
    if tb < ta:  # one ball does: the segment shrinks to a point
        ta = tb = (ta + tb) / 2
    return float(v[i]), R_best, ta, tb


def _fit_capsule(balls: np.ndarray, optimise: bool = True):
    """(a, b, R, volume) of a near least-volume capsule that holds every ball."""
    from scipy.optimize import minimize

    pts = balls[:, :3]
    c0 = pts.mean(axis=0)
    if len(pts) >= 3:
        u0 = np.linalg.eigh(np.cov((pts - c0).T) + 1e-12 * np.eye(3))[1][:, -1]
    elif len(pts) == 2 and np.ptp(pts, axis=0).any():
        u0 = pts[1] - pts[0]
    else:
        u0 = np.array([0.0, 0.0, 1.0])
    u0, e1, e2 = _frame(u0)

    def unpack(x):
        u = u0 + x[0] * e1 + x[1] * e2
        return c0 + x[2] * e1 + x[3] * e2, u / np.linalg.norm(u)

    x = np.zeros(4)
    if optimise and len(pts) > 2:
        scale = float(np.max(np.ptp(pts, axis=0))) + 1e-3
        # the search runs on the balls that support the hull in 256 directions (the volume is
        # then exact for those; the final capsule holds every ball)
        few = balls
        if len(balls) > 200:
            dirs = _sphere_points(256)
            few = balls[np.unique(np.argmax(pts @ dirs.T + balls[:, 3:4], axis=0))]
        start = _best_on_axis(few, *unpack(x))[0]
        res = minimize(
            lambda y: _best_on_axis(few, *unpack(y))[0],
            x,
            method="Nelder-Mead",
            options={
                "xatol": 1e-4,
                "fatol": 1e-9 * scale**3,
                "maxiter": 300,
                "initial_simplex": np.vstack([x, np.diag([0.3, 0.3, 0.1 * scale, 0.1 * scale])]),
            },
        )
        if res.fun < start:
            x = res.x
    c, u = unpack(x)
    v, R, ta, tb = _best_on_axis(balls, c, u)
    return c + ta * u, c + tb * u, R, v


# -- gaps: how far the capsules stick out --------------------------------------------------------
def _distance_to_pieces(P: np.ndarray, pieces: list[_Piece]) -> np.ndarray:
    """Distance from points to the union of the pieces' hulls [m] (0 inside one), by MuJoCo's
    own convex distance (``mj_geomDistance``, GJK) from a point probe to each hull as a mesh."""
    from mjnmpc._mujoco import mujoco

    spec = mujoco.MjSpec()
    for k, pc in enumerate(pieces):
        spec.add_mesh(name=f"p{k}", uservert=pc.hull.points.ravel().tolist())
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"p{k}", contype=0, conaffinity=0
        )
    spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1e-9, 0, 0], contype=0, conaffinity=0
    )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    probe = model.ngeom - 1
    out = np.empty(len(P))
    for i, p in enumerate(P):
        data.geom_xpos[probe] = p
        out[i] = max(
            0.0,
            min(mujoco.mj_geomDistance(model, data, probe, g, 10.0, None) for g in range(probe)),
        )
    return out


def _surface(a, b, R: float, n: int) -> np.ndarray:
    """Points on a capsule's surface: two hemispheres and rings along the cylinder."""
    u = b - a
    L = float(np.linalg.norm(u))
    u, e1, e2 = _frame(u if L > 1e-12 else np.array([0.0, 0.0, 1.0]))
    sp = _sphere_points(n)
    caps = np.where((sp @ u)[:, None] < 0, a, b) + R * sp
    ang = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    ring = np.outer(np.cos(ang), e1) + np.outer(np.sin(ang), e2)
    ts = np.linspace(0, 1, max(2, int(12 * L / max(R, 1e-3)) + 2))
    rings = (a + ts[:, None, None] * (b - a) + R * ring[None]).reshape(-1, 3)
    return np.vstack([caps, rings])


def _segment_distance(P: np.ndarray, a, b) -> np.ndarray:
    u = b - a
    L2 = float(u @ u)
    t = np.clip(((P - a) @ u) / L2, 0, 1) if L2 > 0 else np.zeros(len(P))
    return np.linalg.norm(P - (a + t[:, None] * u), axis=1)


def _gap(caps, pieces: list[_Piece], samples: int = 500) -> float:
    """Worst outward gap of capsules [(a, b, R)] over their union's surface [m]."""
    S = np.vstack([_surface(a, b, R, samples // len(caps) + 100) for a, b, R in caps])
    if len(caps) > 1:  # a surface point inside another capsule is not on the union's surface
        inner = np.zeros(len(S), bool)
        for a, b, R in caps:
            inner |= _segment_distance(S, a, b) < R - 1e-6
        S = S[~inner]
    return float(_distance_to_pieces(S, pieces).max()) if len(S) else 0.0


# -- splitting ------------------------------------------------------------------------------------
def _hull_edges(h) -> tuple[np.ndarray, np.ndarray]:
    s = h.simplices
    e = np.sort(np.vstack([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]]]), axis=1)
    e = np.unique(e, axis=0)
    return h.points[e[:, 0]], h.points[e[:, 1]]


def _slab(pieces: list[_Piece], u: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Balls whose hull holds the part of the pieces between the planes u.x = lo and u.x = hi."""
    out = []
    for pc in pieces:
        if pc.round:  # a ball cut by a plane is held if the whole ball is
            t = pc.balls[:, :3] @ u
            out.append(pc.balls[(t + pc.balls[:, 3] >= lo) & (t - pc.balls[:, 3] <= hi)])
            continue
        P = pc.hull.points
        t = P @ u
        inside = (t >= lo) & (t <= hi)
        out.append(np.c_[P[inside], np.zeros(int(inside.sum()))])
        A, B = _hull_edges(pc.hull)
        ta, tb = A @ u, B @ u
        for plane in (lo, hi):
            cross = (ta - plane) * (tb - plane) < 0
            if cross.any():
                s = (plane - ta[cross]) / (tb[cross] - ta[cross])
                X = A[cross] + s[:, None] * (B[cross] - A[cross])
                out.append(np.c_[X, np.zeros(len(X))])
    out = [o for o in out if len(o)]
    return np.vstack(out) if out else np.zeros((0, 4))


def _split(pieces: list[_Piece], balls: np.ndarray, u: np.ndarray, k: int):
    """k capsules, one per slab across ``u``, the cuts chosen from a grid by total volume."""
    t = balls[:, :3] @ u
    tmin, tmax = float((t - balls[:, 3]).min()), float((t + balls[:, 3]).max())
    if k == 2:
        grid = [(f,) for f in np.linspace(0.2, 0.8, 7)]
    else:
        grid = [
            (f, g)
            for f in np.linspace(0.15, 0.55, 5)
            for g in np.linspace(0.45, 0.85, 5)
            if g > f + 0.1
        ]

    def capsules(cuts, optimise):
        edges = [tmin] + [tmin + c * (tmax - tmin) for c in cuts] + [tmax]
        caps, vol = [], 0.0
        for lo, hi in zip(edges[:-1], edges[1:]):
            bb = _slab(pieces, u, lo - 1e-9, hi + 1e-9)
            if len(bb):
                a, b, R, v = _fit_capsule(bb, optimise)
                caps.append((a, b, R))
                vol += v
        return caps, vol

    best = min(grid, key=lambda cuts: capsules(cuts, False)[1])
    return capsules(best, True)


def fit_link(
    model: Any, body: int, *, split_above: float = SPLIT_ABOVE, visual: bool = True
) -> LinkFit | None:
    """The capsules of link ``body`` of a compiled model (None if it has no geometry; visual
    geoms only with ``visual``)."""
    geoms, source = link_geoms(model, body, visual)
    if not geoms:
        return None
    pieces = [_geom_piece(model, g) for g in geoms]
    balls = np.vstack([p.balls for p in pieces])
    volume = sum(p.volume for p in pieces)
    a, b, R, v = _fit_capsule(balls)
    best = ([(a, b, R)], _gap([(a, b, R)], pieces), v)
    if best[1] > split_above:
        u = b - a
        if np.linalg.norm(u) < 1e-9:
            u = np.linalg.eigh(np.cov(balls[:, :3].T))[1][:, -1]
        u = u / np.linalg.norm(u)
        for k in range(2, MAX_CAPSULES + 1):
            caps, vol = _split(pieces, balls, u, k)
            gap = _gap(caps, pieces)
            if gap < 0.8 * best[1]:
                best = (caps, gap, vol)
            if best[1] <= split_above:
                break
    caps, gap, vol = best
    return LinkFit(
        body=model.body(body).name,
        capsules=tuple(
            Capsule(tuple(map(float, a)), tuple(map(float, b)), float(R))  # type: ignore[arg-type]
            for a, b, R in caps
        ),
        source=source,
        gap=float(gap),
        volume_ratio=float(vol / volume) if volume > 0 else float("inf"),
    )


def _fit_key(model: Any, bodies: list[int], split_above: float, visual: bool) -> str:
    """Identifies a fit: the geometry of the links (the geoms' types, sizes, poses, meshes)."""
    h = hashlib.sha256(repr((FIT_VERSION, split_above)).encode())
    for b in bodies:
        geoms, source = link_geoms(model, b, visual)
        h.update(f"{model.body(b).name}|{source}".encode())
        for g in geoms:
            for arr in (
                model.geom_type[g],
                model.geom_size[g],
                model.geom_pos[g],
                model.geom_quat[g],
            ):
                h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
            k = int(model.geom_dataid[g])
            if int(model.geom_type[g]) == 7 and k >= 0:  # mjGEOM_MESH: its vertices
                a, n = model.mesh_vertadr[k], model.mesh_vertnum[k]
                h.update(np.ascontiguousarray(model.mesh_vert[a : a + n], dtype=float).tobytes())
    return h.hexdigest()[:24]


def _to_json(fits: list[LinkFit]) -> list[dict]:
    return [
        {
            "body": f.body,
            "source": f.source,
            "gap": f.gap,
            "volume_ratio": f.volume_ratio,
            "capsules": [[list(c.a), list(c.b), c.radius] for c in f.capsules],
        }
        for f in fits
    ]


def _from_json(rows: list[dict]) -> list[LinkFit]:
    return [
        LinkFit(
            body=r["body"],
            capsules=tuple(Capsule(tuple(a), tuple(b), float(R)) for a, b, R in r["capsules"]),
            source=r["source"],
            gap=float(r["gap"]),
            volume_ratio=float(r["volume_ratio"]),
        )
        for r in rows
    ]


def fit_links(
    model: Any,
    bodies: list[int],
    *,
    split_above: float = SPLIT_ABOVE,
    visual: bool = True,
    cache: bool = True,
) -> list[LinkFit]:
    """`fit_link` for each of ``bodies`` that has geometry, fitted once and cached (in
    `mjnmpc.cache.cache_dir`, by the hash of the links' geometry)."""
    from mjnmpc.cache import cache_dir

    path = None
    if cache:
        path = cache_dir() / "capsules" / f"{_fit_key(model, bodies, split_above, visual)}.json"
        try:
            return _from_json(json.loads(path.read_text()))
        except (OSError, ValueError, KeyError, TypeError):
            pass
    fits = [
        f for f in (fit_link(model, b, split_above=split_above, visual=visual) for b in bodies) if f
    ]
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".tmp{id(fits)}")
            tmp.write_text(json.dumps(_to_json(fits)))
            tmp.replace(path)
        except OSError:  # a read-only cache: fit again next time
            pass
    return fits
