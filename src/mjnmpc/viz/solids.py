"""Every obstacle geom of a run in world coordinates (`obstacle_solids`: spheres, boxes, meshes,
other primitives, read from the ``plant.mjb.gz`` saved with the run), and how the figures draw
them: in 3-D as a surface, in 2-D as the outline of the projection."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mjnmpc.runlog.read import load_log, plant_model
from mjnmpc.viz.views import AXES, View

__all__ = ["Solid", "obstacle_solids", "solid_points", "draw_solid_2d", "draw_solid_3d"]

OBSTACLE_COLOUR = "C3"


class Solid(NamedTuple):
    """An obstacle geom in world coordinates, as drawn.

    Attributes:
        name: The geom's name (``obstacle_0``, ``obstacle_shape_1``, ...).
        kind: ``sphere``, ``box``, ``mesh`` or another MuJoCo primitive's name.
        centre: (3,) [m] the geom's position.
        radius: [m] a sphere's radius (nan for other kinds).
        vertices: (N, 3) [m] the surface's vertices (empty for a sphere).
        faces: (F, 3) vertex indices of its triangles (empty for a sphere).
        velocity: (3,) [m/s] a moving sphere's velocity (zeros otherwise).
    """

    name: str
    kind: str
    centre: np.ndarray
    radius: float
    vertices: np.ndarray
    faces: np.ndarray
    velocity: np.ndarray

    def outline(self, view: View) -> np.ndarray:
        """The (M, 2) polygon of this solid's projection in ``view`` (its convex hull)."""
        from scipy.spatial import ConvexHull

        if self.kind == "sphere":
            a = np.linspace(0, 2 * np.pi, 64, endpoint=False)
            return view.project(self.centre) + self.radius * np.stack([np.cos(a), np.sin(a)], 1)
        p = view.project(self.vertices)
        try:
            return p[ConvexHull(p).vertices]
        except Exception:  # a flat or degenerate shape seen edge-on: its extreme points
            return p[[np.argmin(p[:, 0]), np.argmax(p[:, 0])]]


def _box_mesh(
    centre: np.ndarray, rot: np.ndarray, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    verts = centre + (signs * half) @ rot.T
    faces = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ]
    )
    return verts, faces


def _primitive_points(gtype: int, size: np.ndarray) -> np.ndarray:
    """Surface points of a convex MuJoCo primitive in its own frame (for other geom types)."""
    from mjnmpc._mujoco import mujoco

    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24, endpoint=False), np.linspace(0, np.pi, 13))
    ball = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], -1).reshape(-1, 3)
    ring = np.stack([np.cos(u[0]), np.sin(u[0]), np.zeros_like(u[0])], -1)
    G = mujoco.mjtGeom
    if gtype == G.mjGEOM_ELLIPSOID:
        return ball * size[:3]
    if gtype == G.mjGEOM_CYLINDER:
        r, h = size[0], size[1]
        return np.vstack([ring * r + [0, 0, h], ring * r - [0, 0, h]])
    if gtype == G.mjGEOM_CAPSULE:
        r, h = size[0], size[1]
        return np.vstack([ball * r + [0, 0, h], ball * r - [0, 0, h]])
    return np.zeros((0, 3))


def _solids_from_model(model: Any, log: Mapping[str, np.ndarray]) -> list[Solid]:
    from scipy.spatial import ConvexHull

    from mjnmpc._mujoco import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    G = mujoco.mjtGeom
    centres = np.asarray(log.get("obstacle_centres", np.zeros((0, 3))), float).reshape(-1, 3)
    vels = np.asarray(log.get("obstacle_velocities", np.zeros_like(centres)), float).reshape(-1, 3)
    solids = []
    for g in range(model.ngeom):
        name = model.geom(g).name
        if not name.startswith("obstacle"):
            continue
        gtype, size = int(model.geom_type[g]), model.geom_size[g]
        pos, rot = data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy()
        empty, nofaces = np.zeros((0, 3)), np.zeros((0, 3), int)
        vel = np.zeros(3)
        if name.startswith("obstacle_") and name[9:].isdigit() and int(name[9:]) < len(centres):
            i = int(name[9:])  # a logged sphere: its logged centre at t = 0 and its velocity
            pos, vel = centres[i], vels[i]
        if gtype == G.mjGEOM_SPHERE:
            solids.append(Solid(name, "sphere", pos, float(size[0]), empty, nofaces, vel))
            continue
        if gtype == G.mjGEOM_BOX:
            verts, faces = _box_mesh(pos, rot, size)
            kind = "box"
        elif gtype == G.mjGEOM_MESH:
            mid = int(model.geom_dataid[g])
            a, n = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
            verts = pos + model.mesh_vert[a : a + n] @ rot.T
            faces = model.mesh_face[fa : fa + fn].astype(int)
            kind = "mesh"
        else:
            pts = _primitive_points(gtype, size)
            if not len(pts):  # a plane or height field named obstacle*: nothing to outline
                continue
            verts = pos + pts @ rot.T
            faces = ConvexHull(verts).simplices
            kind = G(gtype).name.removeprefix("mjGEOM_").lower()
        solids.append(Solid(name, kind, pos, float("nan"), verts, faces, vel))
    return solids


def obstacle_solids(
    log_dir: str | Path, log: Mapping[str, np.ndarray] | None = None
) -> list[Solid]:
    """Every obstacle geom of a run, in world coordinates at t = 0.

    From the plant model saved with the run (``plant.mjb.gz``): its geoms named ``obstacle*``
    (spheres, boxes, meshes, other primitives). A log without it (or from another MuJoCo
    version) gives the logged spheres and, for its shapes, the planner's sphere covers.
    """
    log_dir = Path(log_dir)
    log = load_log(log_dir) if log is None else log
    if (log_dir / "plant.mjb.gz").is_file():
        import warnings

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model = plant_model(log_dir, log)
        if not any(issubclass(w.category, RuntimeWarning) for w in caught):
            return _solids_from_model(model, log)
    empty, nofaces = np.zeros((0, 3)), np.zeros((0, 3), int)
    c = np.asarray(log.get("obstacle_centres", np.zeros((0, 3))), float).reshape(-1, 3)
    v = np.asarray(log.get("obstacle_velocities", np.zeros_like(c)), float).reshape(-1, 3)
    r = np.asarray(log.get("obstacle_radii", np.zeros(0)), float).ravel()
    solids = [
        Solid(f"obstacle_{i}", "sphere", c[i], float(r[i]), empty, nofaces, v[i])
        for i in range(len(r))
    ]
    cc = np.asarray(log.get("cover_centres", np.zeros((0, 3))), float).reshape(-1, 3)
    cr = np.asarray(log.get("cover_radii", np.zeros(0)), float).ravel()
    solids += [
        Solid(f"obstacle_cover_{i}", "sphere", cc[i], float(cr[i]), empty, nofaces, np.zeros(3))
        for i in range(len(cr))
    ]
    return solids


def solid_points(s: Solid) -> np.ndarray:
    """Points [m] whose bounding box holds ``s`` (a sphere: its six extreme points)."""
    if s.kind == "sphere":
        return s.centre + s.radius * np.vstack([AXES, -AXES])
    return s.vertices


def draw_solid_3d(ax: Any, s: Solid, **kw: Any) -> Any:
    """``s`` as a surface on the 3-D axes ``ax`` (its artist, gid ``obstacle:NAME``)."""
    gid = f"obstacle:{s.name}"
    if s.kind == "sphere":
        u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
        c, r = s.centre, s.radius
        art = ax.plot_surface(
            c[0] + r * np.cos(u) * np.sin(v),
            c[1] + r * np.sin(u) * np.sin(v),
            c[2] + r * np.cos(v),
            color=OBSTACLE_COLOUR,
            alpha=0.5,
            lw=0,
            **kw,
        )
    else:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        art = Poly3DCollection(
            s.vertices[s.faces],
            facecolor=OBSTACLE_COLOUR,
            alpha=0.45,
            edgecolor="darkred",
            linewidths=0.2,
            **kw,
        )
        ax.add_collection3d(art)
    art.set_gid(gid)
    return art


def draw_solid_2d(ax: Any, s: Solid, view: View) -> Any:
    """The outline of ``s`` in ``view`` on the 2-D axes ``ax`` (a patch, gid ``obstacle:NAME``)."""
    import matplotlib.pyplot as plt

    patch = plt.Polygon(
        s.outline(view),
        closed=True,
        facecolor=OBSTACLE_COLOUR,
        alpha=0.4,
        edgecolor="darkred",
        lw=0.6,
    )
    patch.set_gid(f"obstacle:{s.name}")
    ax.add_patch(patch)
    return patch
