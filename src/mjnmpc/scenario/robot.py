"""The scenario's robot: ``robot = "NAME"`` or a ``[robot]`` table (validated by
`mjnmpc.scenario.schema.RobotTable`), with the ``[plant]`` options that belong to the arm
(friction, mass scale, the paper arm's motor inertia and user scene ``plant.mjcf``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from mjnmpc.errors import ConfigError
from mjnmpc.robot.catalog import bundled_robots, mjcf_robot, paper_robot
from mjnmpc.robot.description import DEFAULT_SITE, RobotDescription
from mjnmpc.robot.params import PAPER_ARM, ArmParams
from mjnmpc.scenario.schema import PlantTable, RobotTable

__all__ = ["parse_robot", "resolve", "arm_controller_defaults", "arm_notes"]


def resolve(path: str, base_dir: Path | None) -> Path:
    """A file path of the scenario: relative ones against ``base_dir`` (its folder)."""
    p = Path(path)
    return base_dir / p if not p.is_absolute() and base_dir is not None else p


def parse_robot(
    raw: str | RobotTable, plant: PlantTable, base_dir: Path | None
) -> RobotDescription:
    """The plant's robot: a bundled name or an MJCF arm (``robot.mjcf``), or the paper's arm in
    closed form."""
    table = RobotTable(name=raw) if isinstance(raw, str) else raw
    if table.mjcf is not None:
        path: Path | None = resolve(table.mjcf, base_dir)
    else:
        path = bundled_robots()[table.name or "arm4dof"]
    if path is None:
        return _paper_robot(table, plant, base_dir)
    return _mjcf_robot(path, table, plant, base_dir)


def _paper_robot(table: RobotTable, plant: PlantTable, base_dir: Path | None) -> RobotDescription:
    """The paper's arm (Table III), with the plant's friction and motor inertia, in its own
    scene or a user's (``plant.mjcf``)."""
    for key in ("site", "max_joint_speed", "tool_offset", "capsules"):
        if key in table.model_fields_set and not (key == "site" and table.site == DEFAULT_SITE):
            raise ConfigError(
                f"robot.{key}",
                getattr(table, key),
                "not set for robot 'arm4dof' (its tool is ee_site; bound joint speeds with "
                "controller.max_joint_speed_deg)",
            )
    arm = _paper_arm(plant)
    mjcf_path = None if plant.mjcf is None else str(resolve(plant.mjcf, base_dir))
    if mjcf_path is not None:
        _check_user_scene_options(plant)
    robot = paper_robot(arm, mjcf_path, mass_scale=plant.mass_scale)
    if mjcf_path is not None:  # a user scene: check it holds the arm, and only it, now
        robot.check_scene()
    return robot


def _paper_arm(plant: PlantTable) -> ArmParams:
    """`PAPER_ARM` with the plant's friction (D_v, D_d: one per joint) and motor inertia scale
    (a property of the arm: the planner knows it too)."""
    arm = PAPER_ARM
    n = len(arm.lengths)
    for key, unit in (("viscous_friction", "N m s/rad"), ("dry_friction", "N m")):
        v = getattr(plant, key)
        if v is None:
            continue
        if len(v) != n:
            raise ConfigError(
                f"plant.{key}", v, f"a list of {n} numbers >= 0, one per joint [{unit}]"
            )
        try:
            if key == "viscous_friction":
                arm = replace(arm, viscous_friction=tuple(v))
            else:
                arm = replace(arm, dry_friction=tuple(v))
        except ConfigError as exc:
            raise ConfigError(f"plant.{key}", v, exc.allowed) from None
    if plant.motor_inertia_scale != 1.0:
        j_m = tuple(j * plant.motor_inertia_scale for j in arm.motor.J_m)
        arm = replace(arm, motor=replace(arm.motor, J_m=j_m))
    return arm


def _check_user_scene_options(plant: PlantTable) -> None:
    """A user scene (``plant.mjcf``) carries its own masses and friction: the plant options
    that would change them are refused with it."""
    for key, bad in (
        ("mass_scale", plant.mass_scale != 1.0),
        ("motor_inertia_scale", plant.motor_inertia_scale != 1.0),
        ("viscous_friction", plant.viscous_friction is not None),
        ("dry_friction", plant.dry_friction is not None),
    ):
        if bad:
            raise ConfigError(
                f"plant.{key}",
                getattr(plant, key),
                "left out with plant.mjcf (a user scene carries its own masses and friction: "
                "set them in the file)",
            )


def _mjcf_robot(
    path: Path, table: RobotTable, plant: PlantTable, base_dir: Path | None
) -> RobotDescription:
    """An MJCF or URDF arm (bundled or the user's): its tool (a site or a body, an offset),
    joint-speed bounds and capsule file, with the plant's friction, mass scale and timestep
    (its scene and armature are in the file)."""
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
        viscous_friction=plant.viscous_friction,
        dry_friction=plant.dry_friction,
        mass_scale=plant.mass_scale,
        tool_offset=table.tool_offset,
        capsules=None if table.capsules is None else resolve(table.capsules, base_dir),
        timestep=plant.timestep,
    )


def arm_controller_defaults(robot: RobotDescription, given: dict, obstacles: int) -> dict:
    """The ``[controller]`` settings an arm file's drive chooses where the scenario does not
    set them (`mjnmpc.robot.actuators.Drive.controller_defaults`; the paper's arm and the
    arms that hold between samples keep the paper's), and ``obstacle_slots`` the number of
    the planner's spheres (at most 8: with all of them in the slots the plan is the same)."""
    drive = robot.drive
    if drive is None or given.get("kind", "fixed") not in ("fixed", "fuzzy", "predictive-fuzzy"):
        return {}
    period = given.get("period")
    out = {k: v for k, v in drive.controller_defaults(period).items() if k not in given}
    if drive.is_loop and "obstacle_slots" not in given:
        out["obstacle_slots"] = int(min(max(obstacles, 1), 8))
    return out


COMPILE_NOTE_JOINTS = 12  # above this many joints the solver's C takes minutes to compile


def arm_notes(robot: RobotDescription, controller: dict) -> list[str]:
    """One line on what was done to an arm file to read it (frozen joints, added motors,
    fitted capsules: `mjnmpc.robot.prepare.ArmSetup.summary`), and one on a long first
    compile (a large arm's solver, compiled to C once and cached)."""
    notes = []
    setup = robot.setup
    if setup is not None and setup.summary():
        notes.append(f"robot: {robot.name} read as it comes: {setup.summary()}")
    if robot.nq > COMPILE_NOTE_JOINTS and controller.get("codegen", True):
        notes.append(
            f"robot: {robot.nq} joints: the first run compiles the NMPC's solver to C, which "
            "takes minutes at this size (cached for later runs; controller.codegen = false "
            "skips it, with slower solves)"
        )
    return notes
