"""The world layer: obstacles (spheres, boxes, meshes) and the paths the tool follows. numpy,
trimesh and MuJoCo specs; nothing of the robot's planner."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "SphereObstacle": "mjnmpc.world.obstacles",
    "Reference": "mjnmpc.world.paths",
    "PathReference": "mjnmpc.world.paths",
    "CircleReference": "mjnmpc.world.paths",
    "SplineReference": "mjnmpc.world.paths",
    "TrajectoryReference": "mjnmpc.world.trajectory",
    "rectangle": "mjnmpc.world.paths",
    "circle_axes": "mjnmpc.world.paths",
    "read_trajectory_csv": "mjnmpc.world.trajectory",
    "ShapeObstacle": "mjnmpc.world.shapes",
    "SphereCover": "mjnmpc.world.shapes",
    "parse_shape": "mjnmpc.world.shapes",
    "SHAPE_KEYS": "mjnmpc.world.shapes",
    "COVER_VERSION": "mjnmpc.world.shapes",
}
__all__ = [
    "COVER_VERSION",
    "CircleReference",
    "PathReference",
    "Reference",
    "SHAPE_KEYS",
    "ShapeObstacle",
    "SphereCover",
    "SphereObstacle",
    "SplineReference",
    "TrajectoryReference",
    "circle_axes",
    "parse_shape",
    "read_trajectory_csv",
    "rectangle",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.world.obstacles import SphereObstacle
    from mjnmpc.world.paths import (
        CircleReference,
        PathReference,
        Reference,
        SplineReference,
        circle_axes,
        rectangle,
    )
    from mjnmpc.world.shapes import (
        COVER_VERSION,
        SHAPE_KEYS,
        ShapeObstacle,
        SphereCover,
        parse_shape,
    )
    from mjnmpc.world.trajectory import TrajectoryReference, read_trajectory_csv
