"""Forward kinematics of Table I / Eq. (1), as CasADi expressions (SX or MX)."""

from __future__ import annotations

from typing import Any

import casadi as ca

from mjnmpc.robot.params import ArmParams

__all__ = ["joint_points", "end_effector", "link_frames"]


def _rz(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def _r_neg_y(a):
    # Rotation by a about -y: takes +x towards +z, so positive theta_2..4 raise the arm.
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, -s), ca.horzcat(0, 1, 0), ca.horzcat(s, 0, c))


def link_frames(arm: ArmParams, q: Any) -> Any:
    """World rotation and origin of links 2-4: a list of ``(R, origin)``; origins at joints 2-4."""
    l2, l3, l4 = arm.lengths[1:]
    rz = _rz(q[0])
    frames = []
    origin = ca.DM.zeros(3, 1)
    angle = 0
    for i, length in enumerate((l2, l3, l4)):
        angle = angle + q[i + 1]
        rot = ca.mtimes(rz, _r_neg_y(angle))
        frames.append((rot, origin))
        origin = origin + rot[:, 0] * length
    return frames


def joint_points(arm: ArmParams, q: Any) -> Any:
    """3x4 matrix of points: shoulder (origin), elbow, wrist, end-effector [m].

    Consecutive columns are the axes of the collision capsules of links 2, 3, 4.
    """
    l2, l3, l4 = arm.lengths[1:]
    c1, s1 = ca.cos(q[0]), ca.sin(q[0])
    a2 = q[1]
    a3 = q[1] + q[2]
    a4 = q[1] + q[2] + q[3]
    # Eq. (1), accumulated one link at a time.
    r1 = l2 * ca.cos(a2)
    z1 = l2 * ca.sin(a2)
    r2 = r1 + l3 * ca.cos(a3)
    z2 = z1 + l3 * ca.sin(a3)
    r3 = r2 + l4 * ca.cos(a4)
    z3 = z2 + l4 * ca.sin(a4)
    zero = 0 * q[0]
    cols = [ca.vertcat(zero, zero, zero)]
    for r, z in ((r1, z1), (r2, z2), (r3, z3)):
        cols.append(ca.vertcat(c1 * r, s1 * r, z))
    return ca.horzcat(*cols)


def end_effector(arm: ArmParams, q: Any) -> Any:
    """Eq. (1): end-effector position [m] from joint angles ``q`` [rad]."""
    l2, l3, l4 = arm.lengths[1:]
    c1, s1 = ca.cos(q[0]), ca.sin(q[0])
    reach = l4 * ca.cos(q[1] + q[2] + q[3]) + l3 * ca.cos(q[1] + q[2]) + l2 * ca.cos(q[1])
    z = l4 * ca.sin(q[1] + q[2] + q[3]) + l3 * ca.sin(q[1] + q[2]) + l2 * ca.sin(q[1])
    return ca.vertcat(c1 * reach, s1 * reach, z)
