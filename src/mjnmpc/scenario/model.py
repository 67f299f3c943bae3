"""The frozen `Scenario`: what `mjnmpc.scenario.parse.parse_scenario` makes of a validated file."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjnmpc.fields import FrozenDict
from mjnmpc.robot.description import RobotDescription
from mjnmpc.robot.params import ArmParams
from mjnmpc.world.obstacles import SphereObstacle
from mjnmpc.world.paths import Reference

if TYPE_CHECKING:
    from mjnmpc.control.config import NmpcConfig

__all__ = ["Scenario"]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario, frozen all the way down.

    ``raw`` is the dictionary it came from (after overrides) and ``controller`` the
    ``[controller]`` table the controller gets (the keys the file gave and ``kind``; its
    ``options`` the validated options with their defaults): both read-only (`FrozenDict`:
    assigning raises `TypeError`; ``mjnmpc.override`` makes a changed copy). `nmpc_config`, the
    solver's settings, is derived from ``controller``: one container.
    """

    name: str
    description: str
    duration: float
    initial_joints: np.ndarray
    reference: Reference
    obstacles: tuple[SphereObstacle, ...]
    controller: FrozenDict
    plant_arm: ArmParams | None  # the paper arm's parameters (None for MJCF robots)
    planner_arm: ArmParams | None
    timestep: float
    mjcf: str | None
    raw: FrozenDict = field(repr=False)
    shapes: tuple = ()  # `mjnmpc.world.shapes.ShapeObstacle`s: boxes and meshes
    robot: RobotDescription | None = None  # the plant's robot
    planner_robot: RobotDescription | None = None  # the robot as the planner knows it
    # set when initial_joints was left out and found by IK: that posture's clearance [m]
    start_clearance: float | None = None
    # the folder its relative files (meshes, an MJCF robot, a CSV path) resolve against
    base_dir: Path | None = None
    warnings: tuple[str, ...] = ()  # the `ScenarioWarning`s parsing issued

    @property
    def planner_obstacles(self) -> tuple[SphereObstacle, ...]:
        """What the planner sees: the spheres, plus each shape's conservative sphere cover."""
        return self.obstacles + tuple(s for sh in self.shapes for s in sh.planner_spheres())

    @property
    def period(self) -> float:
        """The controller's sampling period T [s]."""
        return float(self.controller.get("period", 0.5))

    @cached_property
    def nmpc_config(self) -> NmpcConfig | None:
        """The NMPC solver's settings, built once from ``controller``'s options (None for a
        controller whose options are not the NMPC's)."""
        from mjnmpc.control.config import NmpcConfig, NmpcOptions

        options = self.controller.options
        return NmpcConfig.from_options(options) if isinstance(options, NmpcOptions) else None
