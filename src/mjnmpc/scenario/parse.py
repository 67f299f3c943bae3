"""Parsing a scenario: a dictionary validated by the declared schema, then checked against the
robot, into a frozen `mjnmpc.scenario.model.Scenario`.

Top level: ``name``, ``description``, ``duration`` [s], ``initial_joints`` [rad] (optional:
found by IK on the path's first point, the solution farthest from the obstacles), ``robot``
(a bundled name, or a ``[robot]`` table with ``mjcf``, ``site``, ``max_joint_speed``);
tables ``[path]``, ``[[obstacles]]``, ``[controller]``, ``[plant]``. Any field can be
overridden with ``--set section.key=value`` (value in TOML syntax).

`parse_scenario` validates in two steps: the schema (`mjnmpc.scenario.schema`: types, ranges, unknown
keys, one table's own rules) and then the checks that need the robot, the files or several
tables -- path points within reach and above the floor, obstacles clear of the base column,
the start posture clear, the period a whole multiple of the timestep, the meshes, the robot's
MJCF, `NmpcConfig`'s cross-field rules. Both raise a one-line `ConfigError`. A scenario that is
valid but probably not meant is let through with a one-line `ScenarioWarning` (see
`path_warnings`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mjnmpc.errors import ConfigError
from mjnmpc.fields import FrozenDict, freeze, validate
from mjnmpc.robot.description import RobotDescription
from mjnmpc.scenario.model import Scenario
from mjnmpc.scenario.robot import arm_controller_defaults, arm_notes, parse_robot, resolve
from mjnmpc.scenario.schema import (
    MAX_SPEED,
    PathTable,
    PluginController,
    ScenarioFile,
    Shape,
    Sphere,
    validate_scenario,
)
from mjnmpc.scenario.warnings import ScenarioWarning, path_warnings
from mjnmpc.world.obstacles import SphereObstacle
from mjnmpc.world.paths import CircleReference, PathReference, Reference, SplineReference, rectangle
from mjnmpc.world.shapes import ShapeObstacle
from mjnmpc.world.trajectory import read_trajectory_csv

__all__ = ["parse_scenario", "default_name"]

DEFAULT_SPEED = 0.03  # [m/s] path.speed when neither it nor segment_times is given


def parse_scenario(
    data: dict, default_name: str | None = None, base_dir: Path | None = None
) -> Scenario:
    """Validate a scenario dictionary. Raises `ConfigError` naming the first bad field; warns
    (`ScenarioWarning`, one line each) about a path the arm will probably not follow.

    ``default_name`` names a scenario without a ``name`` key (a file's stem; for a dictionary
    the `default_name` of its robot and path, e.g. ``arm4dof-circle``). ``base_dir`` resolves
    relative file paths (meshes, MJCF, CSV; default: the working directory)."""
    doc = validate_scenario(data)
    robot = parse_robot(doc.robot, doc.plant, base_dir)
    reference = _parse_path(doc.path, robot, base_dir)
    obstacles, shapes = _parse_obstacles(doc.obstacles, robot, base_dir, doc.duration)
    planner_spheres = obstacles + [s for sh in shapes for s in sh.planner_spheres()]
    q0, start_clearance = _initial_joints(doc.initial_joints, robot, reference, planner_spheres)
    given = dict(data.get("controller") or {}) if isinstance(data.get("controller"), dict) else {}
    chosen = arm_controller_defaults(robot, given, len(planner_spheres))
    if chosen:  # an arm file's drive chooses what the scenario leaves out (#24 item 5)
        data = {**data, "controller": {**chosen, **given}}
        doc = validate_scenario(data)
    controller = _parse_controller(doc.controller, doc.plant.timestep)
    notes = _notes(doc, robot, reference, q0, controller)
    for note in notes:
        warnings.warn(note, ScenarioWarning, stacklevel=2)
    if doc.name is not None:
        name = doc.name
    else:
        name = default_name if default_name is not None else _default_name(doc)
    return Scenario(
        name=name,
        description=doc.description,
        duration=doc.duration,
        initial_joints=q0,
        reference=reference,
        obstacles=tuple(obstacles),
        shapes=tuple(shapes),
        controller=controller,
        plant_arm=robot.plant_arm,
        planner_arm=robot.arm,
        timestep=doc.plant.timestep,
        mjcf=doc.plant.mjcf,
        raw=freeze(data),
        robot=robot,
        planner_robot=robot.planner_view(),
        start_clearance=start_clearance,
        warnings=notes,
        base_dir=None if base_dir is None else Path(base_dir),
    )


def default_name(data: dict) -> str:
    """The name of a scenario dictionary without a ``name`` key: its robot and path kind
    (``arm4dof-circle``; an MJCF robot by its file's stem), so that two different scenes do not
    share ``runs/scenario-KIND``."""
    return _default_name(validate_scenario(data))


def _default_name(doc: ScenarioFile) -> str:
    robot = doc.robot
    if not isinstance(robot, str):
        robot = Path(robot.mjcf).stem if robot.mjcf is not None else robot.name or "arm4dof"
    return f"{robot}-{doc.path.kind}"


def _notes(
    doc: ScenarioFile,
    robot: RobotDescription,
    reference: Reference,
    q0: np.ndarray,
    controller: FrozenDict,
) -> tuple[str, ...]:
    """The scenario's warnings: the path's (`path_warnings`) and a period longer than the run."""
    opts = controller.options
    eq14 = getattr(opts, "max_joint_speed_deg", None) if opts is not None else None
    notes = path_warnings(robot, reference, q0, doc.duration, max_joint_speed_deg=eq14)
    notes += arm_notes(robot, dict(controller))
    period = doc.controller.period
    if period > doc.duration * (1 + 1e-12):  # a smoke test may mean it: warn
        notes.append(
            f"controller.period: {period:g} s is longer than duration "
            f"{doc.duration:g} s: the run computes a single command"
        )
    return tuple(notes)


def _path_reference(
    pt: PathTable, base_dir: Path | None
) -> tuple[Reference, np.ndarray, Callable[[int], str]]:
    """The reference of a (schema-validated) ``[path]``, and the points the file gives
    (waypoints, rectangle corners, spline points, CSV rows; a circle's start) with the name of
    each (a function of its index: a CSV file may have millions)."""
    kind = pt.kind
    speed = pt.speed if pt.speed is not None else DEFAULT_SPEED
    seg = tuple(pt.segment_times) if pt.segment_times else None
    reference: Reference
    if kind == "rectangle":
        r = pt.rectangle
        assert r is not None
        points = rectangle(r.centre, r.size, r.plane)
        name = "path.rectangle (corner {})".format
    elif kind == "waypoints":
        points = np.asarray(pt.waypoints, dtype=float)
        name = "path.waypoints[{}]".format
    elif kind == "circle":
        c = pt.circle
        assert c is not None
        normal = None if c.normal is None else (c.normal[0], c.normal[1], c.normal[2])
        centre = (c.centre[0], c.centre[1], c.centre[2])
        reference = CircleReference(centre, c.radius, plane=c.plane, normal=normal, speed=speed)
        return reference, reference.waypoints[:1], lambda i: "path.circle (its start)"
    elif kind == "spline":
        reference = SplineReference(
            np.asarray(pt.spline, dtype=float), closed=pt.closed, speed=speed
        )
        return reference, reference.points, "path.spline[{}]".format
    else:
        assert pt.csv is not None
        reference = read_trajectory_csv(resolve(pt.csv, base_dir))
        lines = reference.lines
        return (
            reference,
            reference.points,
            lambda i: f"path.csv line {lines[i] if lines is not None else i}",
        )
    speed_ = None if seg else speed
    return PathReference(points, closed=pt.closed, speed=speed_, segment_times=seg), points, name


def _unit_hint(length: float, robot: RobotDescription) -> str:
    """A hint for a length far beyond the arm's reach: most likely not metres."""
    return f" ({length:g} m? lengths are in metres)" if length > 2 * robot.reach else ""


def _check_lengths(pt: PathTable, robot: RobotDescription) -> None:
    """A circle's radius and a rectangle's sides the arm can span, blamed on that field (not on
    the point they put out of reach), with a unit hint when far beyond it."""
    reach = robot.reach
    if pt.circle is not None and pt.circle.radius >= reach:
        r = pt.circle.radius
        raise ConfigError(
            "path.circle.radius",
            r,
            f"a radius below the arm's reach {reach:.4g} m{_unit_hint(r, robot)}",
        )
    if pt.rectangle is not None and max(pt.rectangle.size) >= 2 * reach:
        side = max(pt.rectangle.size)
        raise ConfigError(
            "path.rectangle.size",
            list(pt.rectangle.size),
            f"sides below the arm's span {2 * reach:.4g} m (twice its reach){_unit_hint(side, robot)}",
        )


def _check_points(robot: RobotDescription, points: np.ndarray, name: Callable[[int], str]) -> None:
    """Every point within the arm's reach and above its floor (`RobotDescription.check_point`),
    with a unit hint for one far beyond it. The points are screened at once: the robot checks,
    in order, only those the screen cannot clear (a CSV file may have millions)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    dist = np.linalg.norm(pts - np.asarray(robot.reach_centre, dtype=float), axis=1)
    suspect = ~np.isfinite(dist) | (dist >= robot.reach * (1 - 1e-9))
    if robot.floor_z is not None:
        suspect |= pts[:, 2] <= robot.floor_z + 1e-9
    for i in np.flatnonzero(suspect):
        try:
            robot.check_point(pts[i], name(int(i)))
        except ConfigError as exc:
            hint = _unit_hint(float(np.max(np.abs(pts[i]))), robot)
            raise ConfigError(exc.field, exc.value, exc.allowed + hint) from None


def _parse_path(pt: PathTable, robot: RobotDescription, base_dir: Path | None) -> Reference:
    """The reference of a (schema-validated) ``[path]``; every point the file gives must be
    within reach and above the floor, and the tool speed its times imply at most `MAX_SPEED`."""
    reference, points, name = _path_reference(pt, base_dir)
    _check_lengths(pt, robot)
    _check_points(robot, points, name)
    kind, seg = pt.kind, pt.segment_times
    # path.speed has this bound in the schema; segment times and a CSV file's times imply a
    # speed of their own, bounded the same (a 1 mm segment in 1 us asks for 1000 m/s)
    if kind not in ("circle", "spline") and reference.max_speed > MAX_SPEED * (1 + 1e-9):
        field_ = "path.csv" if kind == "csv" else "path.segment_times" if seg else "path.speed"
        speed = pt.speed if pt.speed is not None else DEFAULT_SPEED
        raise ConfigError(
            field_,
            pt.csv if kind == "csv" else list(seg) if seg else speed,
            f"times giving a tool speed of at most {MAX_SPEED:g} m/s (they ask for "
            f"{reference.max_speed:.3g} m/s)",
        )
    return reference


def _parse_obstacles(
    entries: list[Sphere | Shape],
    robot: RobotDescription,
    base_dir: Path | None,
    duration: float = 0.0,
) -> tuple[list[SphereObstacle], list[ShapeObstacle]]:
    """Spheres and shapes, each clear of the base and not wholly under the floor; a moving
    sphere stays clear of the base over the whole run (``duration`` [s])."""

    obstacles, shapes = [], []
    floor = robot.floor_z
    for i, ob in enumerate(entries):
        where = f"obstacles[{i}]"
        if isinstance(ob, Shape):
            from mjnmpc.world.shapes import parse_shape

            shape = parse_shape(ob.model_dump(exclude_unset=True), where, base_dir)
            if floor is not None and float(np.max(shape.vertices[:, 2])) <= floor:
                raise ConfigError(
                    f"{where}.pos",
                    list(shape.pos),
                    f"a shape reaching above the floor z = {floor:g} m (it is wholly below it)",
                )
            for sph in shape.planner_spheres():
                robot.check_clear_of_base(sph.centre, sph.radius, where)
            shapes.append(shape)
            continue
        sphere = SphereObstacle(tuple(ob.centre), ob.radius, tuple(ob.velocity), name=where)
        if floor is not None and sphere.centre[2] + sphere.radius <= floor:
            raise ConfigError(
                f"{where}.centre",
                list(sphere.centre),
                f"a sphere reaching above the floor z = {floor:g} m (it is wholly below it)",
            )
        robot.check_clear_of_base(sphere.centre, sphere.radius, f"{where}.centre")
        if sphere.moving and duration > 0:
            _check_motion_clear_of_base(robot, sphere, duration, where)
        obstacles.append(sphere)
    return obstacles, shapes


def _check_motion_clear_of_base(
    robot: RobotDescription, sphere: SphereObstacle, duration: float, where: str
) -> None:
    """A moving sphere must not drive through the base column during the run: its centre,
    sampled at most a quarter radius apart (a sphere cannot cross the column between two such
    samples unseen), stays clear of it."""
    travel = float(np.linalg.norm(sphere.velocity)) * duration
    n = int(min(max(math.ceil(travel / (0.25 * sphere.radius)), 1), 100_000)) + 1
    for t in np.linspace(0.0, duration, n):
        try:
            robot.check_clear_of_base(sphere.centre_at(t), sphere.radius, where)
        except ConfigError:
            raise ConfigError(
                f"{where}.velocity",
                list(sphere.velocity),
                f"a motion clear of the base (the sphere reaches it at t = {t:.3g} s "
                f"of duration {duration:g} s)",
            ) from None


def _initial_joints(
    q0: list[float] | None,
    robot: RobotDescription,
    reference: Reference,
    planner_spheres: list[SphereObstacle],
) -> tuple[np.ndarray, float | None]:
    """The start posture: given (one number per joint), or the IK solution on the path's first
    point farthest from every obstacle (mjnmpc.robot.ik); above the floor and clear either way."""
    nq, start_clearance = robot.nq, None
    if q0 is None:
        from mjnmpc.model import robot_model
        from mjnmpc.robot.ik import choose_start

        best = choose_start(
            robot, robot_model(robot.planner_view()), reference.waypoints[0], planner_spheres
        )
        q0, start_clearance = best.q.tolist(), best.clearance
    q = np.asarray(q0, dtype=float)
    if q.shape != (nq,):
        raise ConfigError("initial_joints", q.tolist(), f"a list of exactly {nq} numbers [rad]")
    caps = robot.capsule_points(q)
    if robot.floor_z is not None and np.any(
        caps[..., 2] <= robot.floor_z + robot.capsule_radii[:, None]
    ):
        raise ConfigError("initial_joints", q.tolist(), "a posture with the arm above the floor")
    for ob in planner_spheres:
        if robot.clearance(q, ob.centre, ob.radius) <= 0:
            what = ob.name.split(".cover")[0]
            extra = " (the planner's sphere cover of it)" if ".cover" in ob.name else ""
            raise ConfigError(
                "initial_joints",
                q.tolist(),
                f"a posture that does not already penetrate {what}{extra}",
            )
    return q, start_clearance


def _parse_controller(model: Any, timestep: float) -> FrozenDict:
    """The ``[controller]`` table the controllers get, read-only: the keys the file gave
    (integers as integers, ``kind`` always), with ``options`` the validated options of its
    controller (defaults filled in), or None for a plug-in that declares none. A plug-in's
    class is looked up here, so that a wrong ``kind`` fails before anything runs."""
    given = model.model_dump(exclude_unset=True)
    kind = given.setdefault("kind", "fixed")
    period = model.period
    n_hold = period / timestep
    if abs(n_hold - round(n_hold)) > 1e-9 * n_hold or round(n_hold) < 1:
        raise ConfigError(
            "controller.period", period, f"a whole multiple of plant.timestep = {timestep} s"
        )
    options = model
    if isinstance(model, PluginController):
        from mjnmpc.control.registry import controller_options

        declared = controller_options(kind)  # the class is looked up: a wrong kind fails here
        if declared is None:
            options = None
        else:
            table = {k: v for k, v in given.items() if k != "kind"}
            options = validate(declared, table, "controller", nested=True)
            given = {**options.model_dump(exclude_unset=True), "kind": kind}
    return FrozenDict({k: freeze(v) for k, v in given.items()}, options=options)
