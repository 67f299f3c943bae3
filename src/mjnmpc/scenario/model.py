"""The frozen `Scenario`: what `mjnmpc.scenario.parse.parse_scenario` makes of a validated file."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjnmpc.robot.description import RobotDescription
from mjnmpc.robot.params import ArmParams
from mjnmpc.world.obstacles import SphereObstacle
from mjnmpc.world.paths import Reference

if TYPE_CHECKING:
    from mjnmpc.control.config import NmpcConfig

__all__ = ["Scenario"]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. ``raw`` is the dictionary it came from (after overrides)."""

    name: str
    description: str
    duration: float
    initial_joints: np.ndarray
    reference: Reference
    obstacles: tuple[SphereObstacle, ...]
    controller: dict
    plant_arm: ArmParams | None  # the paper arm's parameters (None for MJCF robots)
    planner_arm: ArmParams | None
    timestep: float
    mjcf: str | None
    raw: dict = field(repr=False)
    shapes: tuple = ()  # `mjnmpc.world.shapes.ShapeObstacle`s: boxes and meshes
    robot: RobotDescription | None = None  # the plant's robot
    planner_robot: RobotDescription | None = None  # the robot as the planner knows it
    # set when initial_joints was left out and found by IK: that posture's clearance [m]
    start_clearance: float | None = None
    # the folder its relative files (meshes, an MJCF robot, a CSV path) resolve against
    base_dir: Path | None = None
    # the fixed and fuzzy controllers' settings, built once from `controller` (None: a plug-in)
    nmpc_config: NmpcConfig | None = None
    warnings: tuple[str, ...] = ()  # the `ScenarioWarning`s parsing issued

    @property
    def planner_obstacles(self) -> tuple[SphereObstacle, ...]:
        """What the planner sees: the spheres, plus each shape's conservative sphere cover."""
        return self.obstacles + tuple(s for sh in self.shapes for s in sh.planner_spheres())

    @property
    def period(self) -> float:
        return float(self.controller.get("period", 0.5))
