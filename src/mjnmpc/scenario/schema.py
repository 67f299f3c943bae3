"""The declared schema of scenario files (pydantic v2, in the vocabulary of `mjnmpc.fields`).

The schema does the types, the ranges and the keys: every table is a model that refuses unknown
keys (naming the nearest valid one), every number is finite and of its declared kind, every
choice is an enumeration. What needs the robot, the files or several tables at once -- reach,
floor and base column, the start posture, the period as a whole multiple of the timestep, the
meshes, the robot's own MJCF, `NmpcConfig`'s cross-field rules -- is checked after it, by
`mjnmpc.scenario.parse.parse_scenario`. `scenario_json_schema` gives the JSON Schema (``mjnmpc schema``)
that editors use to complete and check TOML files. The sweep spec's schema is
`mjnmpc.studies.sweep.spec.SweepFile`.

The value types (integers, numbers, booleans) and why pydantic: `mjnmpc.fields`.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, model_validator

from mjnmpc.control.config import MAX_PERIOD, NmpcOptions
from mjnmpc.control.controllers.fuzzy_options import FuzzyOptions, PredictiveFuzzyOptions
from mjnmpc.fields import (
    INTEGRAL,
    MAX_TEXT,
    NAME_EXPECTED,
    Bool,
    F,
    FileName,
    Int,
    Label,
    Name,
    NonNegative,
    Number,
    Positive,
    Table,
    Text,
    fail,
    json_schema,
    validate,
)
from mjnmpc.robot.catalog import bundled_robots
from mjnmpc.robot.description import DEFAULT_SITE
from mjnmpc.robot.params import PLANT_TIMESTEP
from mjnmpc.world.shapes import MAX_EXTENT as SHAPE_EXTENT

__all__ = [
    "ScenarioFile",
    "validate_scenario",
    "scenario_json_schema",
    "PATH_KINDS",
    "ROBOT_NAMES",
]


# -- upper bounds of the size-like fields, each with its reason ---------------------------------
# A value past one of these is refused before anything runs: without them a typo (1e6 for 1e-6)
# builds a solver for minutes, allocates gigabytes or overflows a float, and only then fails.
# The controllers' own bounds are declared with their options (mjnmpc.control.config).
MAX_DURATION = 3600.0  # [s] an hour: 3.6e6 physics steps at 1 ms and a fine log of 360 000 rows
#                        (10 ms) of ~35 MB; a longer study is a sweep of shorter runs
MIN_TIMESTEP, MAX_TIMESTEP = 1e-5, 0.01  # [s] below: duration / timestep steps for nothing; above:
#                                          MuJoCo's explicit integration of the servos is unstable
MAX_COORD = 100.0  # [m] any point, centre or position: no work cell of an arm is 100 m across,
#                    and squares of such coordinates stay far from float overflow
MAX_SPEED = 10.0  # [m/s] path.speed and each obstacle velocity component: about 3x the paper
#                   arm's whole tool capacity (3.5 m/s, README); nothing faster can be followed
MAX_POINTS = 10_000  # waypoints, spline points, segment_times: 10 000 segments of a path
MAX_OBSTACLES = 1024  # the NLP's cost is its slots' (controller.obstacle_slots), not the scene's;
# each sphere adds a mocap body and a distance sensor per capsule to the plant (and a row to the log)
MAX_JOINTS = 64  # list fields with one entry per joint: more than any arm here (4 and 7)
MAX_JOINT_VALUE = 4 * math.pi  # [rad or m] initial_joints: two turns; 1e10 rad makes MuJoCo reset
#                                the unstable state (float precision) while the run "completes"
MIN_MASS_SCALE, MAX_MASS_SCALE = 0.01, 100.0  # a mismatch study is x0.8..x1.2; x100 is another arm
MAX_FRICTION = 1e3  # [N m s/rad, N m] D_v and D_d: far above the servos' torque (Table III: a
#                     few N m at the joint), still finite for MuJoCo's damping


Coord = Annotated[Number, Field(ge=-MAX_COORD, le=MAX_COORD)]


Vec3 = Annotated[list[Coord], Field(min_length=3, max_length=3)]
Point = Annotated[Vec3, Field(description=f"a point [x, y, z] [m], |x|, |y|, |z| <= {MAX_COORD:g}")]
ROBOT_NAMES = tuple(bundled_robots())
RobotName = Literal[ROBOT_NAMES]  # type: ignore[valid-type]
Plane = Literal["yz", "xz", "xy"]
PATH_KINDS = ("waypoints", "rectangle", "circle", "spline", "csv")


# -- scenario: robot and plant --------------------------------------------------------------------
_ROBOTS = ", ".join(repr(n) for n in ROBOT_NAMES)


class RobotTable(Table):
    """``[robot]``: a bundled robot by name, or an MJCF arm."""

    name: RobotName | None = F(None, f"one of {_ROBOTS}")
    mjcf: FileName | None = F(
        None, "a path to an MJCF or URDF file (relative to the scenario file)"
    )
    site: Label = F(DEFAULT_SITE, "a site or body (a URDF link) of the arm: the tool")
    tool_offset: Point | None = F(
        None, "the tool point [x, y, z] in the site's or body's frame [m]"
    )
    capsules: FileName | None = F(
        None, "a capsule file (from mjnmpc capsules, edited) for the planner's collision model"
    )
    max_joint_speed: Annotated[list[Positive], Field(max_length=MAX_JOINTS)] | None = F(
        None, "a list of numbers > 0, one per joint: Eq. (14)'s bounds [rad/s or m/s]"
    )

    @model_validator(mode="after")
    def _one_source(self):
        if self.name is not None and self.mjcf is not None:
            raise fail(None, sorted(self.model_fields_set), "one of 'name' or 'mjcf', not both")
        return self


def _robot_tag(v):
    return "name" if isinstance(v, str) else "table" if isinstance(v, dict) else None


RobotField = Annotated[
    Annotated[RobotName, Tag("name")] | Annotated[RobotTable, Tag("table")],
    Discriminator(
        _robot_tag,
        custom_error_type="config",
        custom_error_message="robot",
        custom_error_context={
            "expected": f"a bundled robot ({_ROBOTS}) or a table {{mjcf, site, tool_offset, capsules, max_joint_speed}}"
        },
    ),
]


class PlantTable(Table):
    """``[plant]``: the simulated plant's options."""

    timestep: Annotated[Number, Field(ge=MIN_TIMESTEP, le=MAX_TIMESTEP)] = F(
        PLANT_TIMESTEP, f"a number in [{MIN_TIMESTEP:g}, {MAX_TIMESTEP:g}] [s]"
    )
    viscous_friction: (
        Annotated[
            list[Annotated[NonNegative, Field(le=MAX_FRICTION)]], Field(max_length=MAX_JOINTS)
        ]
        | None
    ) = F(None, f"a list of numbers in [0, {MAX_FRICTION:g}], one per joint: D_v [N m s/rad]")
    dry_friction: (
        Annotated[
            list[Annotated[NonNegative, Field(le=MAX_FRICTION)]], Field(max_length=MAX_JOINTS)
        ]
        | None
    ) = F(None, f"a list of numbers in [0, {MAX_FRICTION:g}], one per joint: D_d [N m]")
    mass_scale: Annotated[Number, Field(ge=MIN_MASS_SCALE, le=MAX_MASS_SCALE)] = F(
        1.0,
        f"a number in [{MIN_MASS_SCALE:g}, {MAX_MASS_SCALE:g}] (link masses and inertias "
        "times this)",
    )
    motor_inertia_scale: Annotated[Number, Field(ge=1e-3, le=100.0)] = F(
        1.0,
        "a number in [0.001, 100] (the paper arm's rotor inertia J_m times this, in the "
        "plant and the planner: the motors' time constant, 3.3 s at 1)",
    )
    mjcf: FileName | None = F(
        None, "a path to a user scene holding the paper arm (relative to the scenario file)"
    )


# -- scenario: path -------------------------------------------------------------------------------
class Rectangle(Table):
    """``path.rectangle``: an axis-aligned rectangle, corners counter-clockwise."""

    centre: Vec3 = F(..., "[x, y, z] [m]")
    size: Annotated[
        list[Annotated[Positive, Field(le=MAX_COORD)]], Field(min_length=2, max_length=2)
    ] = F(..., f"[width, height], two numbers in (0, {MAX_COORD:g}] [m]")
    plane: Plane = F("yz", "one of 'yz', 'xz', 'xy'")


class Circle(Table):
    """``path.circle``: a circle in an axis plane, or in the plane with a given normal."""

    centre: Vec3 = F(..., "[x, y, z] [m]")
    radius: Annotated[Positive, Field(le=MAX_COORD)] = F(..., f"a number in (0, {MAX_COORD:g}] [m]")
    plane: Plane | None = F(None, "one of 'yz', 'xz', 'xy' (default 'yz'), or give normal")
    normal: Vec3 | None = F(None, "[nx, ny, nz], non-zero: the circle's axis")

    @model_validator(mode="after")
    def _one_plane(self):
        if self.plane is not None and self.normal is not None:
            raise fail(None, sorted(self.model_fields_set), "one of 'plane' or 'normal', not both")
        return self


class PathTable(Table):
    """``[path]``: exactly one of waypoints, rectangle, circle, spline, csv."""

    waypoints: Annotated[list[Point], Field(min_length=2, max_length=MAX_POINTS)] | None = F(
        None, f"a list of 2 to {MAX_POINTS} points [x, y, z] [m]: a polyline"
    )
    rectangle: Rectangle | None = F(None, "a table {centre, size, plane}")
    circle: Circle | None = F(None, "a table {centre, radius, plane | normal}")
    spline: Annotated[list[Point], Field(min_length=2, max_length=MAX_POINTS)] | None = F(
        None, f"a list of 2 to {MAX_POINTS} points [x, y, z] [m]: a smooth curve through them"
    )
    csv: FileName | None = F(
        None, "a CSV file of t, x, y, z rows [s, m] (relative to the scenario file)"
    )
    closed: Bool = F(False, "true or false (the end joins the start)")
    speed: Annotated[Positive, Field(le=MAX_SPEED)] | None = F(
        None, f"a number in (0, {MAX_SPEED:g}] [m/s]"
    )
    segment_times: (
        Annotated[
            list[Annotated[Positive, Field(le=MAX_DURATION)]],
            Field(min_length=1, max_length=MAX_POINTS),
        ]
        | None
    ) = F(None, f"a list of numbers in (0, {MAX_DURATION:g}], one per segment [s]")

    @model_validator(mode="after")
    def _one_kind(self):
        given = [k for k in PATH_KINDS if getattr(self, k) is not None]
        if len(given) != 1:
            raise fail(
                None,
                sorted(self.model_fields_set),
                f"exactly one of {', '.join(repr(k) for k in PATH_KINDS)}",
            )
        kind, set_ = given[0], self.model_fields_set
        if "segment_times" in set_:
            if kind not in ("waypoints", "rectangle"):
                raise fail(
                    "segment_times",
                    self.segment_times,
                    "no segment_times with a curve (its speed is path.speed)",
                )
            if "speed" in set_:
                raise fail("speed", self.speed, "no speed with segment_times (one or the other)")
        if kind == "csv" and "speed" in set_:
            raise fail("speed", self.speed, "no speed with csv (the file's times set it)")
        if kind == "csv" and self.closed:
            raise fail("closed", True, "false with csv (a trajectory holds its last point)")
        if kind == "circle" and "closed" in set_ and not self.closed:
            raise fail("closed", False, "true or left out (a circle is closed)")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in PATH_KINDS if getattr(self, k) is not None)


# -- scenario: obstacles --------------------------------------------------------------------------
class Sphere(Table):
    """``[[obstacles]]`` sphere, optionally moving."""

    centre: Vec3 = F(..., f"[x, y, z] [m], each in [-{MAX_COORD:g}, {MAX_COORD:g}]")
    radius: Annotated[Positive, Field(le=MAX_COORD)] = F(..., f"a number in (0, {MAX_COORD:g}] [m]")
    velocity: Annotated[
        list[Annotated[Number, Field(ge=-MAX_SPEED, le=MAX_SPEED)]],
        Field(min_length=3, max_length=3),
    ] = F([0.0, 0.0, 0.0], f"[vx, vy, vz] [m/s], each in [-{MAX_SPEED:g}, {MAX_SPEED:g}]")


class Shape(Table):
    """``[[obstacles]]`` box or mesh (static)."""

    box: (
        Annotated[
            list[Annotated[Positive, Field(le=SHAPE_EXTENT / 2)]], Field(min_length=3, max_length=3)
        ]
        | None
    ) = F(
        None,
        f"half sizes [hx, hy, hz], numbers in (0, {SHAPE_EXTENT / 2:g}] [m] (a shape spans "
        f"at most {SHAPE_EXTENT:g} m)",
    )
    mesh: FileName | None = F(None, "an STL, OBJ or PLY file (relative to the scenario file)")
    pos: Vec3 = F([0.0, 0.0, 0.0], "[x, y, z] [m]")
    quat: Annotated[list[Coord], Field(min_length=4, max_length=4)] = F(
        [1.0, 0.0, 0.0, 0.0], "[w, x, y, z], non-zero"
    )
    scale: (
        Annotated[Positive, Field(le=1e3)]
        | Annotated[list[Annotated[Positive, Field(le=1e3)]], Field(min_length=3, max_length=3)]
    ) = F(1.0, "a number in (0, 1000] or [sx, sy, sz] in (0, 1000]")
    max_spheres: Annotated[Int, Field(ge=1, le=64), INTEGRAL] = F(
        8, "an integer in [1, 64]: the planner's sphere cover"
    )

    @model_validator(mode="after")
    def _one_shape(self):
        if (self.box is None) == (self.mesh is None):
            raise fail(
                None,
                sorted(self.model_fields_set),
                "exactly one of 'mesh' or 'box' (or a sphere: centre, radius)",
            )
        return self


def _obstacle_tag(v):
    if not isinstance(v, dict):
        return None
    return "shape" if "box" in v or "mesh" in v else "sphere"


Obstacle = Annotated[
    Annotated[Sphere, Tag("sphere")] | Annotated[Shape, Tag("shape")],
    Discriminator(
        _obstacle_tag,
        custom_error_type="config",
        custom_error_message="obstacle",
        custom_error_context={
            "expected": "a table {centre, radius, velocity} or "
            "{box|mesh, pos, quat, scale, max_spheres}"
        },
    ),
]


# -- scenario: controller -------------------------------------------------------------------------
# Each controller declares its own options next to it (mjnmpc.control); the file's [controller]
# table is one of them, chosen by ``kind``, or a plug-in's: validated by the options model its
# class declares (`mjnmpc.scenario.parse`), else passed through.
_KIND = "'fixed', 'fuzzy', 'predictive-fuzzy', an entry point or 'package.module:Class'"
BUILTIN_KINDS = ("fixed", "fuzzy", "predictive-fuzzy")


class FixedController(NmpcOptions):
    """``[controller]`` of the fixed-weight NMPC (the default)."""

    kind: Literal["fixed"] = F("fixed", _KIND)


class FuzzyController(FuzzyOptions):
    """``[controller]`` of the fuzzy NMPC (Section V); Q and R are ignored."""

    kind: Literal["fuzzy"] = F(..., "'fuzzy'")


class PredictiveFuzzyController(PredictiveFuzzyOptions):
    """``[controller]`` of the predictive tuner."""

    kind: Literal["predictive-fuzzy"] = F(..., "'predictive-fuzzy'")


def _finite_tree(value: Any, where: str) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _finite_tree(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _finite_tree(v, f"{where}[{i}]")
    elif isinstance(value, float) and not math.isfinite(value):
        raise fail(where, value, "a finite number")


class PluginController(BaseModel):
    """``[controller]`` of a plug-in (an entry point or ``package.module:Class``): open here; a
    plug-in that declares an options model (its class's ``options``) has its table validated by
    it when the scenario is parsed, else the plug-in reads its own keys. Only ``period`` is the
    loop's, and no value may be NaN or inf."""

    model_config = ConfigDict(extra="allow", frozen=True)

    kind: Label = Field(
        ...,
        description="an entry point of mjnmpc.controllers or 'package.module:Class'",
        json_schema_extra={"not": {"enum": list(BUILTIN_KINDS)}},
    )
    period: Annotated[Positive, Field(le=MAX_PERIOD)] = F(
        0.5, f"a number in (0, {MAX_PERIOD:g}] [s], a whole multiple of plant.timestep"
    )

    @model_validator(mode="after")
    def _finite(self) -> PluginController:
        for k, v in (self.model_extra or {}).items():
            _finite_tree(v, k)
        return self


def _controller_tag(v: Any) -> str | None:
    if not isinstance(v, dict):
        return "fixed"  # its model refuses a non-table in one line
    kind = v.get("kind", "fixed")
    if not isinstance(kind, str):
        return None
    return kind if kind in BUILTIN_KINDS else "plug-in"


ControllerField = Annotated[
    Annotated[FixedController, Tag("fixed")]
    | Annotated[FuzzyController, Tag("fuzzy")]
    | Annotated[PredictiveFuzzyController, Tag("predictive-fuzzy")]
    | Annotated[PluginController, Tag("plug-in")],
    Discriminator(
        _controller_tag,
        custom_error_type="config",
        custom_error_message="kind",
        custom_error_context={"field": "kind", "expected": _KIND},
    ),
]


class ScenarioFile(Table):
    """A scenario file (TOML). Units: m, s, rad, V."""

    model_config = ConfigDict(extra="forbid", title="mjnmpc scenario")

    name: Name | None = F(None, NAME_EXPECTED)
    description: Text = F("", f"a string of at most {MAX_TEXT} characters, no NUL")
    duration: Annotated[Positive, Field(le=MAX_DURATION)] = F(
        ..., f"a number in (0, {MAX_DURATION:g}] [s]"
    )
    initial_joints: (
        Annotated[
            list[Annotated[Number, Field(ge=-MAX_JOINT_VALUE, le=MAX_JOINT_VALUE)]],
            Field(max_length=MAX_JOINTS),
        ]
        | None
    ) = F(None, "a list of numbers in [-4 pi, 4 pi], one per joint [rad or m]")
    robot: RobotField = F("arm4dof", f"a bundled robot ({_ROBOTS}) or a table {{mjcf, site}}")
    path: PathTable = F(..., "a table with one of waypoints, rectangle, circle, spline, csv")
    obstacles: Annotated[list[Obstacle], Field(max_length=MAX_OBSTACLES)] = F(
        [], f"an array of at most {MAX_OBSTACLES} tables [[obstacles]]"
    )
    controller: ControllerField = Field(
        default_factory=FixedController, description="a table (kind, period, Np, ...)"
    )
    plant: PlantTable = Field(
        default_factory=PlantTable, description="a table (timestep, friction, mass_scale, mjcf)"
    )


def validate_scenario(data: dict) -> ScenarioFile:
    """Validate a scenario dictionary against the schema; `ConfigError` (one line) if not."""
    return validate(ScenarioFile, data, "scenario")


def scenario_json_schema() -> dict:
    """The JSON Schema of a scenario file (``mjnmpc schema``)."""
    s = json_schema(ScenarioFile, "mjnmpc scenario")
    s["$defs"]["PathTable"]["oneOf"] = [{"required": [k]} for k in PATH_KINDS]
    s["$defs"]["Shape"]["oneOf"] = [{"required": ["box"]}, {"required": ["mesh"]}]
    return s
