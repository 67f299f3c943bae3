"""The controller interface: anything with ``reset(task)`` and ``compute(measurement)``.

A user's controller subclasses `Controller` (or just has the same methods and a ``period``)
and plugs in with ``mjnmpc run SCENARIO --controller package.module:Class`` or through the
``mjnmpc.controllers`` entry-point group.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

from mjnmpc.errors import ConfigError
from mjnmpc.model.base import RobotModel
from mjnmpc.robot.description import RobotDescription
from mjnmpc.robot.params import ArmParams
from mjnmpc.types import ControlInfo, Measurement
from mjnmpc.world.obstacles import SphereObstacle
from mjnmpc.world.paths import Reference

__all__ = ["Controller", "Task"]


@dataclass(frozen=True)
class Task:
    """What the controller is asked to do.

    Attributes:
        arm: The paper arm's parameters as the planner knows them (may differ from the
            plant's); None for other robots.
        reference: The path and its timing.
        obstacles: Sphere obstacles (the planner's view).
        settings: The scenario's ``[controller]`` table, for controllers that read options.
        model: The planner's model of the robot (`mjnmpc.robot.description.RobotModel`: dimensions,
            CasADi kinematics and dynamics); built from ``arm`` when not given.
        robot: The robot as the planner knows it (`mjnmpc.robot.description.RobotDescription`).
    """

    arm: ArmParams | None
    reference: Reference
    obstacles: tuple[SphereObstacle, ...]
    settings: dict
    model: RobotModel | None = None
    robot: RobotDescription | None = None

    def planner_model(self) -> RobotModel:
        """``model``, or the paper arm's closed form for ``arm``."""
        if self.model is not None:
            return self.model
        from mjnmpc.model import robot_model
        from mjnmpc.robot.catalog import paper_robot

        if self.arm is None:
            raise ConfigError("Task.model", None, "a planner model, or the paper arm's Task.arm")
        return robot_model(paper_robot(self.arm))  # memoised: not rebuilt at every reset


class Controller(abc.ABC):
    """Base class of controllers. ``period`` is the sampling period T [s]."""

    period: float = 0.5

    def __init__(self, settings: dict | None = None) -> None:
        self.settings = dict(settings or {})
        self.last_info = ControlInfo()

    @abc.abstractmethod
    def reset(self, task: Task) -> None:
        """Prepare for a new run of ``task``."""

    @abc.abstractmethod
    def compute(self, measurement: Measurement) -> np.ndarray:
        """The motor voltages [V] to hold until the next sample."""
