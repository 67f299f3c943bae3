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
from dataclasses import replace
from pathlib import Path

import numpy as np

from mjnmpc.errors import ConfigError
from mjnmpc.robot.catalog import bundled_robots, mjcf_robot, paper_robot
from mjnmpc.robot.description import DEFAULT_SITE, RobotDescription
from mjnmpc.robot.params import PAPER_ARM
from mjnmpc.scenario.model import Scenario
from mjnmpc.scenario.warnings import ScenarioWarning, path_warnings
from mjnmpc.world.obstacles import SphereObstacle
from mjnmpc.world.paths import (
    CircleReference,
    PathReference,
    Reference,
    SplineReference,
    read_trajectory_csv,
    rectangle,
)

__all__ = ["parse_scenario"]

DEFAULT_SPEED = 0.03  # [m/s] path.speed when neither it nor segment_times is given


def parse_scenario(
    data: dict, default_name: str = "scenario", base_dir: Path | None = None
) -> Scenario:
    """Validate a scenario dictionary. Raises `ConfigError` naming the first bad field; warns
    (`ScenarioWarning`, one line each) about a path the arm will probably not follow.

    ``base_dir`` resolves relative file paths (meshes, MJCF, CSV; default: the working
    directory)."""
    from mjnmpc.scenario.schema import validate_scenario

    doc = validate_scenario(data)
    robot = _parse_robot(doc.robot, doc.plant, base_dir)
    reference = _parse_path(doc.path, robot, base_dir)
    obstacles, shapes = _parse_obstacles(doc.obstacles, robot, base_dir, doc.duration)
    q0, start_clearance = _initial_joints(
        doc.initial_joints,
        robot,
        reference,
        obstacles + [s for sh in shapes for s in sh.planner_spheres()],
    )
    ctrl, nmpc_config = _parse_controller(doc.controller, doc.plant.timestep)
    eq14 = None if nmpc_config is None else nmpc_config.max_joint_speed_deg
    notes = path_warnings(robot, reference, q0, doc.duration, max_joint_speed_deg=eq14)
    if doc.controller.period > doc.duration * (1 + 1e-12):  # a smoke test may mean it: warn
        notes.append(
            f"controller.period: {doc.controller.period:g} s is longer than duration "
            f"{doc.duration:g} s: the run computes a single command"
        )
    notes = tuple(notes)
    for note in notes:
        warnings.warn(note, ScenarioWarning, stacklevel=2)
    return Scenario(
        name=doc.name if doc.name is not None else default_name,
        description=doc.description,
        duration=doc.duration,
        initial_joints=q0,
        reference=reference,
        obstacles=tuple(obstacles),
        shapes=tuple(shapes),
        controller=ctrl,
        plant_arm=robot.plant_arm,
        planner_arm=robot.arm,
        timestep=doc.plant.timestep,
        mjcf=doc.plant.mjcf,
        raw=data,
        robot=robot,
        planner_robot=robot.planner_view(),
        start_clearance=start_clearance,
        nmpc_config=nmpc_config,
        warnings=notes,
        base_dir=None if base_dir is None else Path(base_dir),
    )


def _resolve(path: str, base_dir: Path | None) -> Path:
    p = Path(path)
    return base_dir / p if not p.is_absolute() and base_dir is not None else p


def _parse_robot(raw, plant, base_dir: Path | None) -> RobotDescription:
    """``robot = "NAME"`` or a ``[robot]`` table (schema-validated): the arm, with the
    ``[plant]`` options that belong to it (friction, mass scale, the paper arm's user scene
    ``plant.mjcf``)."""
    from mjnmpc.scenario.schema import RobotTable

    table = RobotTable(name=raw) if isinstance(raw, str) else raw
    given = table.model_fields_set
    vf, df = plant.viscous_friction, plant.dry_friction
    if table.mjcf is not None:
        path = _resolve(table.mjcf, base_dir)
    else:
        path = bundled_robots()[table.name or "arm4dof"]
    if path is None:  # the paper's arm, closed form
        for key in ("site", "max_joint_speed"):
            if key in given and not (key == "site" and table.site == DEFAULT_SITE):
                raise ConfigError(
                    f"robot.{key}",
                    getattr(table, key),
                    "not set for robot "
                    "'arm4dof' (its tool is ee_site; bound joint speeds with "
                    "controller.max_joint_speed_deg)",
                )
        arm = PAPER_ARM
        n = len(arm.lengths)
        for key, v, unit in (("viscous_friction", vf, "N m s/rad"), ("dry_friction", df, "N m")):
            if v is None:
                continue
            if len(v) != n:
                raise ConfigError(
                    f"plant.{key}", v, f"a list of {n} numbers >= 0, one per joint [{unit}]"
                )
            try:
                arm = replace(arm, **{key: tuple(v)})
            except ConfigError as exc:
                raise ConfigError(f"plant.{key}", v, exc.allowed) from None
        if plant.motor_inertia_scale != 1.0:  # a property of the arm: the planner knows it too
            arm = replace(
                arm,
                motor=replace(
                    arm.motor, J_m=tuple(j * plant.motor_inertia_scale for j in arm.motor.J_m)
                ),
            )
        mjcf_path = None if plant.mjcf is None else str(_resolve(plant.mjcf, base_dir))
        if mjcf_path is not None:  # a user scene carries its own masses and friction
            for key, bad in (
                ("mass_scale", plant.mass_scale != 1.0),
                ("motor_inertia_scale", plant.motor_inertia_scale != 1.0),
                ("viscous_friction", vf is not None),
                ("dry_friction", df is not None),
            ):
                if bad:
                    raise ConfigError(
                        f"plant.{key}",
                        getattr(plant, key),
                        "left out with "
                        "plant.mjcf (a user scene carries its own masses and "
                        "friction: set them in the file)",
                    )
        robot = paper_robot(arm, mjcf_path, mass_scale=plant.mass_scale)
        if mjcf_path is not None:  # a user scene: check it holds the arm, and only it, now
            robot.check_scene()
        return robot
    if plant.mjcf is not None:
        raise ConfigError(
            "plant.mjcf", plant.mjcf, "not set with an MJCF robot (its scene is robot.mjcf)"
        )
    if plant.motor_inertia_scale != 1.0:
        raise ConfigError(
            "plant.motor_inertia_scale",
            plant.motor_inertia_scale,
            "1 with an MJCF robot (its armature is in the file)",
        )
    return mjcf_robot(
        path,
        table.site,
        max_joint_speed=table.max_joint_speed,
        viscous_friction=vf,
        dry_friction=df,
        mass_scale=plant.mass_scale,
    )


def _parse_path(pt, robot: RobotDescription, base_dir: Path | None) -> Reference:
    """The reference of a (schema-validated) ``[path]``; every point the file gives (waypoints,
    rectangle corners, spline points, CSV rows) must be within reach and above the floor."""
    kind, given = pt.kind, pt.model_fields_set
    speed = pt.speed if "speed" in given else DEFAULT_SPEED
    seg = tuple(pt.segment_times) if pt.segment_times else None
    if kind in ("rectangle", "waypoints"):
        if kind == "rectangle":
            r = pt.rectangle
            points = rectangle(r.centre, r.size, r.plane)
            names = [f"path.rectangle (corner {i})" for i in range(len(points))]
        else:
            points = np.asarray(pt.waypoints, dtype=float)
            names = [f"path.waypoints[{i}]" for i in range(len(points))]
        reference = PathReference(
            points, closed=pt.closed, speed=None if seg else speed, segment_times=seg
        )
    elif kind == "circle":
        c = pt.circle
        reference = CircleReference(
            tuple(c.centre),
            c.radius,
            plane=c.plane,
            normal=None if c.normal is None else tuple(c.normal),
            speed=speed,
        )
        points, names = reference.waypoints[:1], ["path.circle (its start)"]
    elif kind == "spline":
        reference = SplineReference(
            np.asarray(pt.spline, dtype=float), closed=pt.closed, speed=speed
        )
        points, names = reference.points, [f"path.spline[{i}]" for i in range(len(pt.spline))]
    else:
        reference = read_trajectory_csv(_resolve(pt.csv, base_dir))
        points = reference.points
        names = [f"path.csv line {n}" for n in reference.lines]
    for name, p in zip(names, points):
        robot.check_point(p, name)
    from mjnmpc.scenario.schema import MAX_SPEED

    # path.speed has this bound in the schema; segment times and a CSV file's times imply a
    # speed of their own, bounded the same (a 1 mm segment in 1 us asks for 1000 m/s)
    if kind not in ("circle", "spline") and reference.max_speed > MAX_SPEED * (1 + 1e-9):
        field_ = "path.csv" if kind == "csv" else "path.segment_times" if seg else "path.speed"
        raise ConfigError(
            field_,
            pt.csv if kind == "csv" else list(seg) if seg else speed,
            f"times giving a tool speed of at most {MAX_SPEED:g} m/s (they ask for "
            f"{reference.max_speed:.3g} m/s)",
        )
    return reference


def _parse_obstacles(
    entries, robot: RobotDescription, base_dir: Path | None, duration: float = 0.0
):
    """Spheres and shapes, each clear of the base and not wholly under the floor; a moving
    sphere stays clear of the base over the whole run (``duration`` [s])."""
    from mjnmpc.scenario.schema import Shape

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


def _initial_joints(q0, robot: RobotDescription, reference: Reference, planner_spheres):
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
    q0 = np.asarray(q0, dtype=float)
    if q0.shape != (nq,):
        raise ConfigError("initial_joints", q0.tolist(), f"a list of exactly {nq} numbers [rad]")
    caps = robot.capsule_points(q0)
    if robot.floor_z is not None and np.any(
        caps[..., 2] <= robot.floor_z + robot.capsule_radii[:, None]
    ):
        raise ConfigError("initial_joints", q0.tolist(), "a posture with the arm above the floor")
    for ob in planner_spheres:
        if robot.clearance(q0, ob.centre, ob.radius) <= 0:
            what = ob.name.split(".cover")[0]
            extra = " (the planner's sphere cover of it)" if ".cover" in ob.name else ""
            raise ConfigError(
                "initial_joints",
                q0.tolist(),
                f"a posture that does not already penetrate {what}{extra}",
            )
    return q0, start_clearance


def _parse_controller(model, timestep: float):
    """The ``[controller]`` dict the controllers get (the keys the file gave, integers as
    integers, ``kind`` always), and for fixed and fuzzy NMPC their `NmpcConfig`, built once.
    A plug-in's class is looked up here, so that a wrong ``kind`` fails before anything runs."""
    ctrl = model.model_dump(exclude_unset=True)
    kind = ctrl.setdefault("kind", "fixed")
    period = model.period
    n_hold = period / timestep
    if abs(n_hold - round(n_hold)) > 1e-9 * n_hold or round(n_hold) < 1:
        raise ConfigError(
            "controller.period", period, f"a whole multiple of plant.timestep = {timestep} s"
        )
    if kind not in ("fixed", "fuzzy"):
        from mjnmpc.control.registry import controller_class

        controller_class(kind)
        return ctrl, None
    from mjnmpc.control.config import NmpcConfig
    from mjnmpc.control.controllers.fuzzy_nmpc import FUZZY_KEYS

    return ctrl, NmpcConfig.from_settings({k: v for k, v in ctrl.items() if k not in FUZZY_KEYS})
