"""The planner's models of the robot (CasADi), behind the `mjnmpc.model.base.RobotModel` seam:
the paper arm's closed form (`ArmModel`), the twin derived from any MJCF arm
(`mjnmpc.model.mjcf_twin`) and the model of an arm held by the plant's joint loop
(`mjnmpc.model.loop_model`). `robot_model` builds the one a `RobotDescription` calls for."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports
from mjnmpc.errors import ConfigError
from mjnmpc.model.base import PREDICTORS, RobotModel

__all__ = ["ArmModel", "PREDICTORS", "RobotModel", "robot_model"]
# ArmModel loads CasADi on first use: the model's light names (PREDICTORS) do not
__getattr__, __dir__ = lazy_exports(__name__, {"ArmModel": "mjnmpc.model.arm4dof"})

if TYPE_CHECKING:
    from mjnmpc.model.arm4dof import ArmModel
    from mjnmpc.robot.description import RobotDescription

_MODELS: dict = {}  # built models by description key: sweeps and compare reuse them


def robot_model(robot: RobotDescription) -> RobotModel:
    """The planner's model of ``robot`` (a `mjnmpc.robot.description.RobotDescription`), memoised:
    the paper arm's closed form, the derived twin of an MJCF arm whose motors drive it
    (``motor``), or the loop's model of an arm the plant's joint loop holds (``loop``)."""
    if not hasattr(robot, "key") or not hasattr(robot, "arm"):  # not a description: one line
        raise ConfigError("robot", type(robot).__name__, "a RobotDescription (mjnmpc.paper_robot)")
    key = robot.key
    model: RobotModel
    if key not in _MODELS:
        if robot.arm is not None:
            from mjnmpc.model.arm4dof import ArmModel

            model = ArmModel(robot.arm)
        elif getattr(robot, "drive", None) is not None and robot.drive.is_loop:
            from mjnmpc.model.loop_model import LoopModel

            model = LoopModel.from_description(robot)
        else:
            from mjnmpc.model.mjcf_model import MjcfModel

            model = MjcfModel.from_description(robot)
        if len(_MODELS) >= 16:
            _MODELS.pop(next(iter(_MODELS)))
        _MODELS[key] = model
    return _MODELS[key]
