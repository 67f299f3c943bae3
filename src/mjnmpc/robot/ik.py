"""Start postures by inverse kinematics: every joint configuration that puts the tool on a point,
found from several starts, ranked by how far the arm stays from the obstacles.

A redundant arm reaches a point in a family of postures (elbow up or down, turned about its base,
and along its self-motions); the scenario's start posture is the one of them whose capsules are
farthest from every obstacle, which is what a collision-free start needs most.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mjnmpc.errors import ConfigError, MjnmpcError

__all__ = ["Candidate", "ik_candidates", "choose_start"]

N_STARTS = 24  # random starts besides the robot's home posture
DISTINCT = 1e-3  # [rad or m] solutions closer than this (max norm) are one
LIMIT_MARGIN = 0.05  # [rad or m] IK solutions stay this far inside the joint ranges
LIMIT_PREFERRED = 0.15  # [rad or m] solutions this far inside every range rank first


@dataclass(frozen=True)
class Candidate:
    """One IK solution.

    Attributes:
        q: Joint positions [rad or m].
        clearance: Minimum signed distance from the capsules to every obstacle [m] (inf without
            obstacles).
        floor: Lowest capsule surface above the floor [m] (inf without a floor).
        start: Index of the start it came from (0: the home posture).
        limits: The least distance of a joint from its range's ends [rad or m] (inf: no
            limits).
    """

    q: np.ndarray
    clearance: float
    floor: float
    start: int
    limits: float = np.inf

    @property
    def feasible(self) -> bool:
        return self.clearance > 0 and self.floor > 0


def _starts(robot, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    ranges = np.asarray(robot.joint_ranges, dtype=float)
    lo = np.where(np.isfinite(ranges[:, 0]), ranges[:, 0], -np.pi)
    hi = np.where(np.isfinite(ranges[:, 1]), ranges[:, 1], np.pi)
    return [np.asarray(robot.home, dtype=float)] + [
        lo + (hi - lo) * rng.uniform(0, 1, robot.nq) for _ in range(n)
    ]


def ik_candidates(
    robot: Any,
    model: Any,
    target: ArrayLike,
    obstacles: Sequence[Any] = (),
    *,
    starts: int = N_STARTS,
    seed: int = 0,
) -> list[Candidate]:
    """Distinct IK solutions for the tool at ``target`` at least `LIMIT_MARGIN` inside the
    joint ranges, best first: feasible ones, then those at least `LIMIT_PREFERRED` from every
    limit, then the largest clearance, the farthest from the limits, the nearest the home
    posture.

    Args:
        robot: The `mjnmpc.robot.description.RobotDescription` (joint ranges, home, capsules, floor).
        model: Its planner model (`mjnmpc.robot.description.RobotModel` with ``inverse_kinematics``).
        target: Tool position [m].
        obstacles: `SphereObstacle`s (the planner's: spheres and shape covers) at t = 0.
        starts: Random starts besides the home posture (seeded: the same answer every time).
    """
    ranges = np.asarray(robot.joint_ranges, dtype=float)
    radii = np.asarray(robot.capsule_radii, dtype=float)
    home = np.asarray(robot.home, dtype=float)
    inner = _inner(ranges)
    limited = bool(np.isfinite(ranges).any())
    found: list[Candidate] = []
    for i, q0 in enumerate(_starts(robot, starts, seed)):
        try:
            q = model.inverse_kinematics(target, q0, bounds=inner if limited else None)
        except MjnmpcError:
            continue
        hinge = np.asarray(getattr(model, "hinge", np.ones(robot.nq, bool)), dtype=bool)
        wrapped = np.where(hinge & ~np.isfinite(ranges[:, 0]), np.angle(np.exp(1j * q)), q)
        q = wrapped
        if np.any(q < inner[:, 0] - 1e-9) or np.any(q > inner[:, 1] + 1e-9):
            continue
        if any(np.abs(q - c.q).max() < DISTINCT for c in found):
            continue
        clear = min((robot.clearance(q, ob.centre, ob.radius) for ob in obstacles), default=np.inf)
        floor = np.inf
        if robot.floor_z is not None:
            caps = robot.capsule_points(q)
            floor = float(np.min(caps[..., 2] - radii[:, None]) - robot.floor_z)
        limits = float(np.min(np.minimum(q - ranges[:, 0], ranges[:, 1] - q), initial=np.inf))
        found.append(Candidate(q, float(clear), floor, i, limits))
    return sorted(
        found,
        key=lambda c: (
            not c.feasible,
            c.limits < LIMIT_PREFERRED,
            -c.clearance,
            -c.limits,
            np.abs(c.q - home).sum(),
        ),
    )


def _inner(ranges: np.ndarray) -> np.ndarray:
    """The joint ranges `LIMIT_MARGIN` inside (the middle of a range narrower than that)."""
    lo = ranges[:, 0] + LIMIT_MARGIN
    hi = ranges[:, 1] - LIMIT_MARGIN
    finite = np.isfinite(ranges).all(axis=1)
    mid = np.where(finite, np.where(finite[:, None], ranges, 0.0).mean(axis=1), 0.0)
    narrow = lo > hi
    return np.stack([np.where(narrow, mid, lo), np.where(narrow, mid, hi)], axis=1)


def choose_start(
    robot: Any,
    model: Any,
    target: ArrayLike,
    obstacles: Sequence[Any] = (),
    *,
    field_: str = "initial_joints",
) -> Candidate:
    """The best `ik_candidates` solution; `ConfigError` if none is above the floor and clear of
    every obstacle."""
    cands = ik_candidates(robot, model, target, obstacles)
    if not cands or not cands[0].feasible:
        why = (
            "no IK solution within the joint ranges"
            if not cands
            else "every IK solution touches an obstacle or the floor"
        )
        raise ConfigError(
            field_,
            None,
            f"joint positions for the path's first point "
            f"{np.round(np.asarray(target, float), 4).tolist()} ({why}): give them",
        )
    return cands[0]
