"""The robot layer: an arm's description (joints, actuators, tool, collision capsules), the
paper arm's parameters and generated MJCF, the bundled robots, numpy geometry and inverse
kinematics. MuJoCo and numpy; no CasADi."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "RobotDescription": "mjnmpc.robot.description",
    "DEFAULT_SITE": "mjnmpc.robot.description",
    "bundled_robots": "mjnmpc.robot.catalog",
    "paper_robot": "mjnmpc.robot.catalog",
    "mjcf_robot": "mjnmpc.robot.catalog",
    "robot_named": "mjnmpc.robot.catalog",
    "model_files": "mjnmpc.robot.catalog",
    "ArmParams": "mjnmpc.robot.params",
    "MotorParams": "mjnmpc.robot.params",
    "PAPER_ARM": "mjnmpc.robot.params",
    "joint_points_np": "mjnmpc.robot.geometry",
    "capsule_clearance": "mjnmpc.robot.geometry",
    "point_segment_distance_np": "mjnmpc.robot.geometry",
    "segments_clearance": "mjnmpc.robot.geometry",
    "Candidate": "mjnmpc.robot.ik",
    "ik_candidates": "mjnmpc.robot.ik",
    "choose_start": "mjnmpc.robot.ik",
}
__all__ = [
    "ArmParams",
    "Candidate",
    "DEFAULT_SITE",
    "MotorParams",
    "PAPER_ARM",
    "RobotDescription",
    "bundled_robots",
    "capsule_clearance",
    "choose_start",
    "ik_candidates",
    "joint_points_np",
    "mjcf_robot",
    "model_files",
    "paper_robot",
    "point_segment_distance_np",
    "robot_named",
    "segments_clearance",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.robot.catalog import (
        bundled_robots,
        mjcf_robot,
        model_files,
        paper_robot,
        robot_named,
    )
    from mjnmpc.robot.description import DEFAULT_SITE, RobotDescription
    from mjnmpc.robot.geometry import (
        capsule_clearance,
        joint_points_np,
        point_segment_distance_np,
        segments_clearance,
    )
    from mjnmpc.robot.ik import Candidate, choose_start, ik_candidates
    from mjnmpc.robot.params import PAPER_ARM, ArmParams, MotorParams
