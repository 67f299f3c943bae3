"""Obstacles of any shape: boxes and meshes (STL/OBJ/PLY, loaded and checked with trimesh).

The plant gets the shape itself as a MuJoCo geom, so its distances and collisions are MuJoCo's
own. MuJoCo collides with a mesh's **convex hull**: a concave part (a bowl, an L-bracket) behaves
as if filled in. The planner sees a **conservative sphere cover of that hull** instead, so the
NMPC's Eq. (11) distance term applies unchanged:

* the hull's surface is split into small triangles; a sphere that holds a triangle's three
  vertices holds the triangle, so covering every triangle this way covers every point of the
  surface;
* sphere centres are chosen from a grid inside the hull, each with its *depth* d_c (distance to
  the hull's boundary): a sphere of radius r about c reaches at most r - d_c beyond the hull. A
  greedy set cover picks at most ``max_spheres`` centres, bisecting on the largest such overshoot,
  then each radius shrinks to what its triangles need;
* hence, for anything outside the hull, the distance to the cover is never larger than the
  distance to the hull (the cover is conservative), and smaller by at most
  ``slack`` = max_k (r_k - d_k);
* more spheres give a tighter cover and a slower solve (three capsule pairs per sphere per step).

Covers are cached by a hash of the mesh file's bytes and the cover settings
(``cache_dir()/covers``), so a scanned part is covered once.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjnmpc.errors import ConfigError
from mjnmpc.files import atomic_write
from mjnmpc.world.obstacles import SphereObstacle, _point

__all__ = ["ShapeObstacle", "SphereCover", "parse_shape", "SHAPE_KEYS", "COVER_VERSION"]

SHAPE_KEYS = {"mesh", "box", "pos", "quat", "scale", "max_spheres"}
COVER_VERSION = 1  # bump when the cover algorithm changes (invalidates the cache)
MESH_SUFFIXES = (".stl", ".obj", ".ply")
MAX_EXTENT = 5.0  # [m] larger than any work cell of this arm: probably millimetres
MAX_MESH_BYTES = 64 << 20  # [bytes] a mesh file: a binary STL of 1.3 M triangles; trimesh reads
#                            it into ~10x that (640 MB), the most a scenario may cost to load
MAX_MESH_FACES = 1_000_000  # triangles of a mesh (an OBJ or PLY packs more per byte than STL)
MAX_COVER_TRIANGLES = 4096  # surface triangles the cover handles one by one; past this they are
#                             grouped (below), so its memory, candidates x groups, stays bounded
#                             whatever the mesh's triangle count (an 82k-triangle STL needed 2.7 GiB)


@dataclass(frozen=True)
class SphereCover:
    """Spheres whose union contains a shape's convex hull surface."""

    centres: np.ndarray  # (K, 3) [m]
    radii: np.ndarray  # (K,) [m]
    slack: float  # [m] the cover extends at most this far beyond the hull


@dataclass(frozen=True)
class ShapeObstacle:
    """A static box or mesh obstacle, in world coordinates.

    Attributes:
        name: Label (``obstacles[i]``).
        kind: ``"box"`` or ``"mesh"``.
        vertices, faces: The triangle mesh in the world frame [m] (pose and scale applied).
        half_sizes, pos, quat: The box (for MuJoCo's native box geom); ``quat`` is w, x, y, z.
        source: The mesh file, if any.
        watertight: Whether trimesh found the mesh watertight (MuJoCo uses the hull either way).
        max_spheres: Size bound of the planner's cover.
        key: Content hash of the shape and cover settings (the cover cache's key).
    """

    name: str
    kind: str
    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    half_sizes: tuple | None = None
    pos: tuple = (0.0, 0.0, 0.0)
    quat: tuple = (1.0, 0.0, 0.0, 0.0)
    source: str | None = None
    watertight: bool = True
    max_spheres: int = 8
    key: str = ""

    def cover(self) -> SphereCover:
        """The planner's sphere cover (cached on disk by `key`, and on this object)."""
        cached = self.__dict__.get("_cover")
        if cached is None:
            cached = self._load_or_compute_cover()
            object.__setattr__(self, "_cover", cached)  # frozen: only this memo is set later
        return cached

    def _load_or_compute_cover(self) -> SphereCover:
        from mjnmpc.cache import cache_dir

        path = cache_dir() / "covers" / f"{self.key}.npz"
        if path.is_file():
            try:
                with np.load(path) as f:
                    return SphereCover(f["centres"], f["radii"], float(f["slack"]))
            except Exception:
                pass  # a damaged cache file: recompute
        cov = sphere_cover(self.vertices, self.faces, self.max_spheres)

        def write(tmp):
            with open(tmp, "wb") as fh:
                np.savez(fh, centres=cov.centres, radii=cov.radii, slack=cov.slack)

        try:
            atomic_write(path, write)
        except OSError:
            pass  # an unwritable cache costs only the recomputation
        return cov

    def planner_spheres(self) -> list[SphereObstacle]:
        cov = self.cover()
        return [
            SphereObstacle(tuple(c), float(r), name=f"{self.name}.cover[{k}]")
            for k, (c, r) in enumerate(zip(cov.centres, cov.radii))
        ]

    def add_to_spec(self, spec: Any, geom_name: str) -> None:
        """Add the shape to a `mujoco.MjSpec` as a static geom named ``geom_name``."""
        from mjnmpc._mujoco import mujoco

        rgba = [0.75, 0.2, 0.15, 1.0]
        if self.kind == "box":
            assert self.half_sizes is not None  # a box has them
            spec.worldbody.add_geom(
                name=geom_name,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=list(self.half_sizes),
                pos=list(self.pos),
                quat=list(self.quat),
                rgba=rgba,
                contype=0,
                conaffinity=1,
            )
        else:
            mesh = spec.add_mesh(name=f"{geom_name}_mesh")
            mesh.uservert = self.vertices.ravel().tolist()
            mesh.userface = self.faces.ravel().astype(int).tolist()
            spec.worldbody.add_geom(
                name=geom_name,
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=f"{geom_name}_mesh",
                rgba=rgba,
                contype=0,
                conaffinity=1,
            )


def _rotation(quat) -> np.ndarray:
    w, x, y, z = quat
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def sphere_cover(vertices: np.ndarray, faces: np.ndarray, max_spheres: int) -> SphereCover:
    """A cover of the convex hull's surface by at most ``max_spheres`` spheres (module doc)."""
    import trimesh

    hull = trimesh.Trimesh(vertices, faces, process=True).convex_hull
    extent = float(np.max(hull.extents))
    groups = _surface_groups(hull, extent)
    cand, depth = _inner_candidates(hull, extent)
    # reach[c, t]: the radius candidate c needs to hold group t (a sphere holding a group's
    # vertices holds its triangles: each lies in the convex hull of its own three vertices)
    reach = _reach(groups, cand)
    need = reach - depth[:, None]  # the slack candidate c has if it must hold t
    chosen, slack = _least_slack(need, max_spheres)
    # each triangle to the chosen sphere that holds it with the least radius; shrink radii
    sub = need[chosen] <= slack
    r_need = np.where(sub, reach[chosen], np.inf)
    owner = np.argmin(r_need, axis=0)
    centres, radii, worst = [], [], 0.0
    for k, c in enumerate(chosen):
        mine = owner == k
        if not mine.any():
            continue
        r = float(reach[c, mine].max()) * (1 + 1e-9) + 1e-12  # rounding must not uncover a vertex
        centres.append(cand[c])
        radii.append(r)
        worst = max(worst, r - float(depth[c]))
    return SphereCover(np.array(centres), np.array(radii), worst)


def _surface_groups(hull: Any, extent: float) -> Any:
    """The hull's surface as groups of points a sphere must hold: small triangles (a sphere
    holding a triangle's three vertices holds the triangle), (T, 3, 3); a fine hull's triangles
    grouped by the cell of a 16^3 grid, a list of (m_g, 3)."""
    from trimesh import remesh

    if len(hull.faces) <= MAX_COVER_TRIANGLES:
        v, f = remesh.subdivide_to_size(
            hull.vertices, hull.faces, max_edge=extent / 10, max_iter=20
        )
        return v[f]  # (T, 3, 3): each triangle is a group of its three vertices
    return _vertex_groups(hull.vertices[hull.faces], hull.bounds, 16)


def _inner_candidates(hull: Any, extent: float) -> tuple[np.ndarray, np.ndarray]:
    """Candidate centres: a grid inside the hull (and its centroids), with their depth (the
    distance to the boundary) [m]."""
    normals = np.asarray(hull.face_normals)
    offsets = np.einsum("ij,ij->i", normals, hull.vertices[hull.faces[:, 0]])
    lo, hi = hull.bounds
    axes = [np.linspace(lo[i], hi[i], 11)[1:-1] for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    grid = np.vstack([grid, hull.centroid, hull.vertices.mean(axis=0)])
    # in chunks of grid points: a hull of 82k faces would make this one 480 MB array
    step = max(1, (1 << 20) // max(len(normals), 1))
    depth = np.concatenate(
        [
            np.min(offsets[None, :] - grid[a : a + step] @ normals.T, axis=1)
            for a in range(0, len(grid), step)
        ]
    )
    inside = depth > 1e-9 * extent
    return grid[inside], depth[inside]


def _least_slack(need: np.ndarray, max_spheres: int) -> tuple[list[int], float]:
    """The candidates of a greedy cover with at most ``max_spheres`` spheres and the least
    slack it achieves (bisection to 2^-16 of the first bracket)."""

    def greedy(slack: float) -> list[int] | None:
        covers = need <= slack
        left = np.ones(need.shape[1], dtype=bool)
        chosen: list[int] = []
        while left.any():
            gain = (covers & left).sum(axis=1)
            c = int(np.argmax(gain))
            if gain[c] == 0 or len(chosen) == max_spheres:
                return None
            chosen.append(c)
            left &= ~covers[c]
        return chosen

    s_lo, s_hi = 0.0, float(need.min(axis=0).max())
    while greedy(s_hi) is None:
        s_hi *= 2.0
    for _ in range(16):
        mid = 0.5 * (s_lo + s_hi)
        if greedy(mid) is None:
            s_lo = mid
        else:
            s_hi = mid
    chosen = greedy(s_hi)
    assert chosen is not None
    return chosen, s_hi


def _vertex_groups(tri: np.ndarray, bounds, cells: int) -> list[np.ndarray]:
    """Triangles (T, 3, 3) grouped by the grid cell of their centroid: a list of each group's
    vertices (m_g, 3). At most cells^3 groups, however many triangles."""
    lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
    span = np.where(hi - lo > 0, hi - lo, 1.0)
    cell = np.clip(((tri.mean(axis=1) - lo) / span * cells).astype(int), 0, cells - 1)
    ids = (cell[:, 0] * cells + cell[:, 1]) * cells + cell[:, 2]
    order = np.argsort(ids, kind="stable")
    ids, tri = ids[order], tri[order]
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    # each group's distinct vertices (a vertex is shared by about six triangles)
    return [
        np.unique(tri[a:b].reshape(-1, 3), axis=0)
        for a, b in zip(starts, np.r_[starts[1:], len(ids)])
    ]


def _reach(groups, cand: np.ndarray) -> np.ndarray:
    """(C, G): the largest distance from candidate c to a vertex of group g [m], in chunks of
    candidates so that the temporaries stay near 30 MB."""
    if isinstance(groups, np.ndarray):  # (T, 3, 3) triangles
        flat, owner, n = groups.reshape(-1, 3), np.repeat(np.arange(len(groups)), 3), len(groups)
    else:
        flat = np.concatenate(groups)
        owner = np.repeat(np.arange(len(groups)), [len(g) for g in groups])
        n = len(groups)
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    out = np.empty((len(cand), n))
    step = max(1, (1 << 20) // max(len(flat), 1))
    for a in range(0, len(cand), step):
        d = np.linalg.norm(flat[None, :, :] - cand[a : a + step, None, :], axis=2)
        out[a : a + step] = np.maximum.reduceat(d, starts, axis=1)
    return out


def _read_mesh(p: Path, where: str):
    """The mesh file as trimesh reads it, unprocessed (so that NaN or inf vertices are seen
    before trimesh's processing drops their faces), or a one-line `ConfigError`."""
    import io

    import trimesh

    size = p.stat().st_size
    if size > MAX_MESH_BYTES:
        raise ConfigError(
            f"{where}.mesh",
            str(p),
            f"a mesh file of at most {MAX_MESH_BYTES >> 20} MB (it has {size / 2**20:.0f} MB)",
        )
    data = p.read_bytes()
    kind = p.suffix.lower()[1:]
    binary_stl = (
        kind == "stl"
        and len(data) >= 84
        and 84 + 50 * int.from_bytes(data[80:84], "little") == len(data)
    )
    if kind == "obj" or (kind == "stl" and not binary_stl):
        # text formats: a name or comment in another encoding must not matter (trimesh then
        # needs charset_normalizer, and says so instead of reading the numbers)
        data = data.decode("latin-1").encode("ascii", "replace")
    try:
        mesh = trimesh.load(io.BytesIO(data), file_type=kind, force="mesh", process=False)
    except Exception as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        if isinstance(exc, ImportError):  # trimesh guessing an encoding: the file is no mesh
            first = "it is not one"
        raise ConfigError(
            f"{where}.mesh", str(p), f"a valid {kind.upper()} mesh file ({first})"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ConfigError(f"{where}.mesh", str(p), "a mesh with at least one triangle")
    if len(mesh.faces) > MAX_MESH_FACES:
        raise ConfigError(
            f"{where}.mesh",
            str(p),
            f"a mesh of at most {MAX_MESH_FACES} triangles (it has {len(mesh.faces)})",
        )
    if not np.all(np.isfinite(mesh.vertices)):
        raise ConfigError(f"{where}.mesh", str(p), "finite vertex coordinates (it has NaN or inf)")
    faces = np.asarray(mesh.faces)
    if faces.min() < 0 or faces.max() >= len(mesh.vertices):
        raise ConfigError(f"{where}.mesh", str(p), "faces that index its vertices")
    return data, trimesh.Trimesh(mesh.vertices, faces, process=True)


def _num(field_, value, *, lo=0.0):
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value <= lo
    ):
        raise ConfigError(field_, value, f"a finite number > {lo}")
    return float(value)


def parse_shape(entry: dict, where: str, base_dir: Path | None) -> ShapeObstacle:
    """A `ShapeObstacle` from a scenario ``[[obstacles]]`` table with ``mesh`` or ``box``."""
    if ("mesh" in entry) == ("box" in entry):
        raise ConfigError(
            where, sorted(entry), "exactly one of 'mesh' or 'box' (or a sphere: centre, radius)"
        )
    pos, q, ms, s = _placement(entry, where)
    h = hashlib.sha256(repr((COVER_VERSION, pos, tuple(q), tuple(s), ms)).encode())
    source, watertight, half = None, True, None
    if "box" in entry:
        mesh, half = _box(entry, where, s)
        h.update(repr(("box", half)).encode())
        kind, scale_in_mesh = "box", np.ones(3)
    else:
        mesh, data, source = _mesh_file(entry, where, base_dir)
        watertight = bool(mesh.is_watertight)
        h.update(b"mesh" + data)
        kind, scale_in_mesh = "mesh", s
    v = np.asarray(mesh.vertices, dtype=float) * scale_in_mesh
    _check_size(v, kind, entry, where)
    _check_volume(v, mesh.faces, where, source)
    world = v @ _rotation(q).T + np.asarray(pos)
    return ShapeObstacle(
        name=where,
        kind=kind,
        vertices=world,
        faces=np.asarray(mesh.faces),
        half_sizes=half,
        pos=pos,
        quat=tuple(float(x) for x in q),
        source=source,
        watertight=watertight,
        max_spheres=ms,
        key=h.hexdigest()[:24],
    )


def _placement(entry: dict, where: str) -> tuple[tuple, np.ndarray, int, np.ndarray]:
    """``pos`` [m], the unit ``quat``, ``max_spheres`` and the scale factors (3,) of a shape."""
    pos = _point(f"{where}.pos", entry.get("pos", (0.0, 0.0, 0.0)))
    q = np.asarray(_point(f"{where}.quat", entry.get("quat", (1.0, 0.0, 0.0, 0.0)), 4))
    if np.linalg.norm(q) < 1e-9:
        raise ConfigError(f"{where}.quat", q.tolist(), "a non-zero quaternion [w, x, y, z]")
    q = q / np.linalg.norm(q)
    ms = entry.get("max_spheres", 8)
    if isinstance(ms, bool) or not isinstance(ms, int) or not 1 <= ms <= 64:
        raise ConfigError(f"{where}.max_spheres", ms, "an integer in [1, 64]")
    scale = entry.get("scale", 1.0)
    if isinstance(scale, list):
        s = np.asarray(_point(f"{where}.scale", scale))
        if np.any(s <= 0):
            raise ConfigError(f"{where}.scale", scale, "positive factors")
    else:
        s = np.full(3, _num(f"{where}.scale", scale))
    return pos, q, ms, s


def _box(entry: dict, where: str, s: np.ndarray) -> tuple[Any, tuple[float, ...]]:
    """A box's mesh and its half sizes [m], scaled."""
    import trimesh

    half = _point(f"{where}.box", entry["box"])
    if min(half) <= 0:
        raise ConfigError(f"{where}.box", list(half), "half sizes [hx, hy, hz] > 0 [m]")
    half = tuple(float(x) * float(si) for x, si in zip(half, s))
    return trimesh.creation.box(extents=2 * np.asarray(half)), half


def _mesh_file(entry: dict, where: str, base_dir: Path | None) -> tuple[Any, bytes, str]:
    """A mesh file's mesh (relative to ``base_dir``), its bytes and its path, checked: a known
    suffix, existing, readable, without degenerate faces."""
    path = entry["mesh"]
    if not isinstance(path, str) or not path:
        raise ConfigError(f"{where}.mesh", path, "a path to an STL, OBJ or PLY file")
    p = Path(path)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise ConfigError(f"{where}.mesh", path, f"a file ending in one of {list(MESH_SUFFIXES)}")
    if not p.is_file():
        raise ConfigError(f"{where}.mesh", str(p), "an existing STL, OBJ or PLY file")
    data, mesh = _read_mesh(p, where)
    if len(mesh.faces) == 0:
        raise ConfigError(f"{where}.mesh", str(p), "a mesh with at least one triangle")
    areas = mesh.area_faces
    bad = int(np.sum(areas <= 1e-12 * max(float(areas.max()), 1e-30)))
    if bad:
        raise ConfigError(
            f"{where}.mesh", str(p), f"a mesh without degenerate (zero-area) faces (found {bad})"
        )
    return mesh, data, str(p)


def _check_size(v: np.ndarray, kind: str, entry: dict, where: str) -> None:
    """A shape spans at most `MAX_EXTENT` and at least 1 mm: else its scale is not metres."""
    extent = float(np.max(v.max(axis=0) - v.min(axis=0)))
    if extent > MAX_EXTENT:
        if kind == "box":
            raise ConfigError(
                f"{where}.box",
                list(entry["box"]),
                f"a box spanning at most {MAX_EXTENT:g} m with its scale (it spans {extent:.3g} m)",
            )
        raise ConfigError(
            f"{where}.scale",
            entry.get("scale", 1.0),
            f"a scale giving metres (the shape spans {extent:.3g} m; a mesh in "
            f"millimetres needs scale = 0.001)",
        )
    if extent < 1e-3:
        raise ConfigError(
            f"{where}.scale",
            entry.get("scale", 1.0),
            f"a scale giving metres (the shape spans only {extent:.3g} m)",
        )


def _check_volume(v: np.ndarray, faces: Any, where: str, source: str | None) -> None:
    """A shape encloses a volume (its convex hull is not flat)."""
    import trimesh

    try:
        hull = trimesh.Trimesh(v, faces, process=True).convex_hull
        if hull.volume <= 1e-12:
            raise ValueError("flat")
    except Exception:
        raise ConfigError(
            f"{where}.mesh", source, "a mesh that encloses a volume (it is flat)"
        ) from None
