"""What a valid scenario probably did not mean: `ScenarioWarning`, the motors' `tool_capacity`
and the checks of `path_warnings`."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.robot.description import RobotDescription
from mjnmpc.world.paths import PathReference, Reference

__all__ = ["ScenarioWarning", "ToolCapacity", "tool_capacity", "path_warnings"]


class ScenarioWarning(UserWarning):
    """A valid scenario that probably does not do what was meant (one line): its path leaves
    the reachable workspace, asks for more tool speed or acceleration than the motors give, or
    repeats because ``duration`` is longer than one traversal."""


# -- what the motors can give ------------------------------------------------------------------
class ToolCapacity(NamedTuple):
    """Estimates of the tool speed and acceleration the motors give at one posture.

    Attributes:
        speed: sum_i w_i |J_i(q)| [m/s], w_i the joint's no-load speed (motor torque at full
            voltage over the joint's damping, which holds the back-EMF), capped by Eq. (14)'s
            bound when given; |J_i| the tool's lever arm for joint i (a column of the tool's
            position Jacobian). Every joint at once at its top speed: an upper bound.
        acceleration: sum_i a_i |J_i(q)| [m/s^2], a_i = tau_i (M^-1)_ii the joint's
            acceleration from rest under its full voltage alone (gravity aside).
        joint_speeds, joint_accelerations, levers: w_i, a_i, |J_i|, per joint.
    """

    speed: float
    acceleration: float
    joint_speeds: np.ndarray
    joint_accelerations: np.ndarray
    levers: np.ndarray


def tool_capacity(
    robot: RobotDescription, q: ArrayLike, max_joint_speed_deg: float | None = None
) -> ToolCapacity:
    """`ToolCapacity` of the planner's arm (MuJoCo's model of it, friction included) at ``q``;
    ``max_joint_speed_deg`` caps the hinges' speeds (Eq. 14), the robot's own bounds (its
    ``max_joint_speed``) apply as well when it is given."""
    from mjnmpc._mujoco import mujoco

    view = robot.planner_view()
    model = view.spec().compile()
    view.tune(model)
    data = mujoco.MjData(model)
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in view.joint_names]
    aids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in view.actuator_names]
    dofs = model.jnt_dofadr[jids]
    data.qpos[model.jnt_qposadr[jids]] = np.asarray(q, dtype=float)
    mujoco.mj_forward(model, data)
    jac = np.zeros((3, model.nv))
    mujoco.mj_jacSite(
        model, data, jac, None, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, view.site)
    )
    levers = np.linalg.norm(jac[:, dofs], axis=0)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)  # MuJoCo 4: (model, data, dst)
    inv_diag = np.diag(np.linalg.inv(mass))[dofs]
    vmax = np.max(np.abs(np.asarray(view.ctrl_range, dtype=float)), axis=1)
    torque = np.zeros(len(dofs))
    for i, (a, dof) in enumerate(zip(aids, dofs)):
        data.ctrl[:] = 0.0
        data.ctrl[a] = vmax[i]
        mujoco.mj_forward(model, data)
        torque[i] = abs(data.qfrc_actuator[dof])
    damping = model.dof_damping[dofs]
    with np.errstate(divide="ignore"):
        speeds = np.where(damping > 0, torque / np.where(damping > 0, damping, 1.0), np.inf)
    if max_joint_speed_deg is not None:
        hinge = model.jnt_type[jids] == mujoco.mjtJoint.mjJNT_HINGE
        speeds = np.where(hinge, np.minimum(speeds, math.radians(max_joint_speed_deg)), speeds)
        if view.max_joint_speed is not None:
            speeds = np.minimum(speeds, np.asarray(view.max_joint_speed, dtype=float))
    acc = torque * inv_diag
    moving = levers > 0
    return ToolCapacity(
        float(np.sum(speeds[moving] * levers[moving])), float(acc @ levers), speeds, acc, levers
    )


def _fmt(p) -> str:
    """A point to the millimetre: [1.25, 0, -0.3]."""
    return (
        "[" + ", ".join(f"{round(float(x), 3) + 0.0:g}" for x in np.asarray(p, dtype=float)) + "]"
    )


def path_warnings(
    robot: RobotDescription,
    reference: Reference,
    q0: ArrayLike,
    duration: float,
    *,
    max_joint_speed_deg: float | None = None,
) -> list[str]:
    """One line for each way the path is probably not what was meant (empty if none):

    * a curve's sampled point (2000 per traversal) beyond the arm's reach or at/below the
      floor (the points a file gives -- waypoints, corners, spline points, CSV rows -- are
      errors instead, in `parse_scenario`);
    * a tool speed above `tool_capacity`'s speed at the start posture;
    * a tool acceleration (a curve's curvature x speed^2, a trajectory's second derivative)
      above its acceleration (a polyline's corners are not counted);
    * ``duration`` longer than one traversal of a closed path, which then repeats.
    """
    notes = []
    if not isinstance(reference, PathReference):
        pts = reference.samples()
        dist = np.linalg.norm(pts - np.asarray(robot.reach_centre), axis=1)
        where = "the shoulder" if robot.arm is not None else "the first joint"
        if np.any(dist >= robot.reach):
            k = int(np.argmax(dist))
            notes.append(
                f"path: leaves the reachable workspace: {_fmt(pts[k])} m is "
                f"{dist[k]:.3g} m from {where}, beyond the arm's reach "
                f"{robot.reach:.4g} m"
            )
        if robot.floor_z is not None and np.any(pts[:, 2] <= robot.floor_z):
            k = int(np.argmin(pts[:, 2]))
            notes.append(
                f"path: goes below the floor z = {robot.floor_z:g} m (to {_fmt(pts[k])} m)"
            )
    cap = tool_capacity(robot, q0, max_joint_speed_deg)
    if reference.max_speed > cap.speed:
        notes.append(
            f"path: asks for a tool speed of {reference.max_speed:.3g} m/s, more than "
            f"the motors give at the start posture (about {cap.speed:.3g} m/s: each "
            f"joint's no-load speed times its lever arm |J_i(q0)|)"
        )
    acc = reference.max_acceleration
    if acc is not None and acc > cap.acceleration:
        notes.append(
            f"path: asks for a tool acceleration of {acc:.3g} m/s^2 (curvature x "
            f"speed^2), more than the motors give at the start posture (about "
            f"{cap.acceleration:.3g} m/s^2: each motor's full-voltage acceleration "
            f"from rest times its lever arm |J_i(q0)|)"
        )
    period = reference.period
    if reference.closed and duration > period * (1 + 1e-9):
        notes.append(
            f"duration: {duration:g} s is longer than one traversal of the closed "
            f"path ({period:.4g} s): the path repeats ({duration / period:.3g} "
            f"traversals)"
        )
    return notes
