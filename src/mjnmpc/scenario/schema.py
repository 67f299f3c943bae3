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
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, model_validator

from mjnmpc.control.config import MIN_SHARPNESS, SOLVERS
from mjnmpc.control.controllers.fuzzy_nmpc import FUZZY_UPDATES
from mjnmpc.control.fuzzy import DEFUZZIFIERS, IMPLICATIONS
from mjnmpc.fields import (
    MAX_NAME,
    MAX_TEXT,
    NAME_EXPECTED,
    Bool,
    F,
    FileName,
    Integer,
    Name,
    NonNegative,
    Number,
    Positive,
    Str,
    Table,
    Text,
    fail,
    json_schema,
    list_of,
    validate,
    vector,
)
from mjnmpc.model.base import PREDICTORS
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
MAX_DURATION = 3600.0  # [s] an hour: 3.6e6 physics steps at 1 ms and a fine log of 360 000 rows
#                        (10 ms) of ~35 MB; a longer study is a sweep of shorter runs
MAX_PERIOD = 10.0  # [s] T: the paper's is 0.5 s; one hold is period / timestep physics steps with
#                    no new command (10 000 at 1 ms), and a longer one steers nothing
MAX_HORIZON = 50  # Np: the condensed QP is (Np nu)^2 and its generated C grows with Np; the paper
#                   uses 5, the bundled scenarios at most 10 (Np = 1e6 was still building after 1 min)
MAX_SUBSTEPS = 16  # RK4 steps per period: the predictor's expression grows linearly with them;
#                    4 already agree with MuJoCo to 3.6e-7 rad (README, validate)
MAX_ITERATIONS = 1000  # SQP iterations per solve (the default 50 rarely runs out)
MAX_FUZZY_ITERATIONS = 20  # fuzzy passes per sample (the default 4 converges; each is a solve)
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
MAX_RANGE = 10.0  # [m] Dp_range / Do_range maximum: Eq. (11) normalises by exp(max), which
#                   overflows a double at 709; no distance in an arm's work cell is 10 m
MAX_SMOOTHING = 1.0  # [m] Dp_smoothing: a path's own size
MAX_SHARPNESS = 1e4  # [1/m] Do_sharpness k of the soft minimum exp(-k d): 0.1 mm resolution


Coord = Annotated[Number, Field(ge=-MAX_COORD, le=MAX_COORD)]


Vec3 = vector(3, Coord)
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
    mjcf: FileName | None = F(None, "a path to an MJCF file (relative to the scenario file)")
    site: Annotated[Str, Field(min_length=1, max_length=MAX_NAME, pattern=r"^[^\x00]+$")] = F(
        DEFAULT_SITE, "a site name of the MJCF (the tool)"
    )
    max_joint_speed: list_of(Positive, max_length=MAX_JOINTS) | None = F(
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
            "expected": f"a bundled robot ({_ROBOTS}) or a table {{mjcf, site, max_joint_speed}}"
        },
    ),
]


class PlantTable(Table):
    """``[plant]``: the simulated plant's options."""

    timestep: Annotated[Number, Field(ge=MIN_TIMESTEP, le=MAX_TIMESTEP)] = F(
        PLANT_TIMESTEP, f"a number in [{MIN_TIMESTEP:g}, {MAX_TIMESTEP:g}] [s]"
    )
    viscous_friction: (
        list_of(Annotated[NonNegative, Field(le=MAX_FRICTION)], max_length=MAX_JOINTS) | None
    ) = F(None, f"a list of numbers in [0, {MAX_FRICTION:g}], one per joint: D_v [N m s/rad]")
    dry_friction: (
        list_of(Annotated[NonNegative, Field(le=MAX_FRICTION)], max_length=MAX_JOINTS) | None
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
    size: vector(2, Annotated[Positive, Field(le=MAX_COORD)]) = F(
        ..., f"[width, height], two numbers in (0, {MAX_COORD:g}] [m]"
    )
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

    waypoints: list_of(Point, min_length=2, max_length=MAX_POINTS) | None = F(
        None, f"a list of 2 to {MAX_POINTS} points [x, y, z] [m]: a polyline"
    )
    rectangle: Rectangle | None = F(None, "a table {centre, size, plane}")
    circle: Circle | None = F(None, "a table {centre, radius, plane | normal}")
    spline: list_of(Point, min_length=2, max_length=MAX_POINTS) | None = F(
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
        list_of(Annotated[Positive, Field(le=MAX_DURATION)], min_length=1, max_length=MAX_POINTS)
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
    velocity: vector(3, Annotated[Number, Field(ge=-MAX_SPEED, le=MAX_SPEED)]) = F(
        [0.0, 0.0, 0.0], f"[vx, vy, vz] [m/s], each in [-{MAX_SPEED:g}, {MAX_SPEED:g}]"
    )


class Shape(Table):
    """``[[obstacles]]`` box or mesh (static)."""

    box: vector(3, Annotated[Positive, Field(le=SHAPE_EXTENT / 2)]) | None = F(
        None,
        f"half sizes [hx, hy, hz], numbers in (0, {SHAPE_EXTENT / 2:g}] [m] (a shape spans "
        f"at most {SHAPE_EXTENT:g} m)",
    )
    mesh: FileName | None = F(None, "an STL, OBJ or PLY file (relative to the scenario file)")
    pos: Vec3 = F([0.0, 0.0, 0.0], "[x, y, z] [m]")
    quat: vector(4, Coord) = F([1.0, 0.0, 0.0, 0.0], "[w, x, y, z], non-zero")
    scale: Annotated[Positive, Field(le=1e3)] | vector(
        3, Annotated[Positive, Field(le=1e3)]
    ) = F(1.0, "a number in (0, 1000] or [sx, sy, sz] in (0, 1000]")
    max_spheres: Integer(ge=1, le=64) = F(8, "an integer in [1, 64]: the planner's sphere cover")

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
Range = Annotated[
    vector(2, Annotated[NonNegative, Field(le=MAX_RANGE)]),
    Field(description=f"[min, max], 0 <= min < max <= {MAX_RANGE:g} [m]"),
]


class NmpcSettings(Table):
    """The `mjnmpc.control.NmpcConfig` fields (a test keeps the two in step)."""

    period: Annotated[Positive, Field(le=MAX_PERIOD)] = F(
        0.5, f"a number in (0, {MAX_PERIOD:g}] [s], a whole multiple of plant.timestep"
    )
    Np: Integer(ge=1, le=MAX_HORIZON) = F(
        5, f"an integer in [1, {MAX_HORIZON}] (prediction horizon)"
    )
    Nc: Integer(ge=1, le=MAX_HORIZON) = F(1, "an integer >= 1 and <= Np (control horizon)")
    Q: NonNegative = F(10.0, "a number >= 0 (tracking weight)")
    R: NonNegative = F(0.8, "a number >= 0 (obstacle weight)")
    Dp_range: Range = F([0.0, 2.4], f"[min, max], 0 <= min < max <= {MAX_RANGE:g} [m]")
    Do_range: Range = F([0.0, 1.2], f"[min, max], 0 <= min < max <= {MAX_RANGE:g} [m]")
    max_joint_speed_deg: Positive = F(400.0, "a number > 0 [deg/s] (Eq. 14)")
    predictor: Literal[PREDICTORS] = F(  # type: ignore[valid-type]
        "rk4", f"one of {', '.join(repr(p) for p in PREDICTORS)}"
    )
    substeps: Integer(ge=1, le=MAX_SUBSTEPS) = F(
        1, f"an integer in [1, {MAX_SUBSTEPS}] (RK4 steps per period)"
    )
    Dp_smoothing: Annotated[Positive, Field(le=MAX_SMOOTHING)] = F(
        2e-3, f"a number in (0, {MAX_SMOOTHING:g}] [m]"
    )
    Do_sharpness: Annotated[Positive, Field(ge=MIN_SHARPNESS, le=MAX_SHARPNESS)] = F(
        100.0, f"a number in [{MIN_SHARPNESS:g}, {MAX_SHARPNESS:g}] [1/m]"
    )
    min_clearance: NonNegative | None = F(None, "a number >= 0 [m]")
    solver: Literal[SOLVERS] = F(  # type: ignore[valid-type]
        "sqp", f"one of {', '.join(repr(s) for s in SOLVERS)}"
    )
    codegen: Bool = F(True, "true or false")
    max_iter: Integer(ge=1, le=MAX_ITERATIONS) = F(50, f"an integer in [1, {MAX_ITERATIONS}]")
    tol: Positive = F(1e-6, "a number > 0")
    time_budget: Annotated[Positive, Field(le=MAX_PERIOD)] | None = F(
        None, f"a number in (0, {MAX_PERIOD:g}] [s] per solve"
    )
    rti: Bool = F(False, "true or false")
    speed_weight: NonNegative = F(0.0, "a number >= 0 [s^2/rad^2]")
    obstacle_slots: Integer(ge=1, le=64) = F(
        8, "an integer from 1 to 64 (obstacle slots of the compiled NLP)"
    )


class FixedController(NmpcSettings):
    """``[controller]`` of the fixed-weight NMPC (the default)."""

    kind: Literal["fixed"] = F(
        "fixed", "'fixed', 'fuzzy', an entry point or 'package.module:Class'"
    )


class FuzzyController(NmpcSettings):
    """``[controller]`` of the fuzzy NMPC (Section V); Q and R are ignored."""

    kind: Literal["fuzzy"] = F(..., "'fuzzy'")
    boundary: Annotated[Number, Field(gt=0, lt=1.2)] = F(0.2, "a distance in (0, 1.2) m")
    defuzzification: Literal[DEFUZZIFIERS] = F(  # type: ignore[valid-type]
        "lom", f"one of {', '.join(repr(d) for d in DEFUZZIFIERS)}"
    )
    implication: Literal[IMPLICATIONS] = F(  # type: ignore[valid-type]
        "prod", f"one of {', '.join(repr(i) for i in IMPLICATIONS)}"
    )
    fuzzy_iterations: Integer(ge=1, le=MAX_FUZZY_ITERATIONS) = F(
        4, f"an integer in [1, {MAX_FUZZY_ITERATIONS}]"
    )
    fuzzy_update: Literal[FUZZY_UPDATES] = F(  # type: ignore[valid-type]
        "fixed-point", f"one of {', '.join(repr(u) for u in FUZZY_UPDATES)}"
    )


def _finite_tree(value, where: str):
    if isinstance(value, dict):
        for k, v in value.items():
            _finite_tree(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _finite_tree(v, f"{where}[{i}]")
    elif isinstance(value, float) and not math.isfinite(value):
        raise fail(where, value, "a finite number")


class PluginController(BaseModel):
    """``[controller]`` of a plug-in (an entry point or ``package.module:Class``): open, the
    plug-in reads its own keys; only ``period`` is the loop's, and no value may be NaN or inf."""

    model_config = ConfigDict(extra="allow")

    kind: Annotated[Str, Field(min_length=1, max_length=MAX_NAME, pattern=r"^[^\x00]+$")] = Field(
        ...,
        description="an entry point of mjnmpc.controllers or 'package.module:Class'",
        json_schema_extra={"not": {"enum": ["fixed", "fuzzy"]}},
    )
    period: Annotated[Positive, Field(le=MAX_PERIOD)] = F(
        0.5, f"a number in (0, {MAX_PERIOD:g}] [s], a whole multiple of plant.timestep"
    )

    @model_validator(mode="after")
    def _finite(self):
        for k, v in (self.model_extra or {}).items():
            _finite_tree(v, k)
        return self


def _controller_tag(v):
    if not isinstance(v, dict):
        return "fixed"  # its model refuses a non-table in one line
    kind = v.get("kind", "fixed")
    if not isinstance(kind, str):
        return None
    return kind if kind in ("fixed", "fuzzy") else "plug-in"


ControllerField = Annotated[
    Annotated[FixedController, Tag("fixed")]
    | Annotated[FuzzyController, Tag("fuzzy")]
    | Annotated[PluginController, Tag("plug-in")],
    Discriminator(
        _controller_tag,
        custom_error_type="config",
        custom_error_message="kind",
        custom_error_context={
            "field": "kind",
            "expected": "'fixed', 'fuzzy', an entry point or 'package.module:Class'",
        },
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
        list_of(
            Annotated[Number, Field(ge=-MAX_JOINT_VALUE, le=MAX_JOINT_VALUE)], max_length=MAX_JOINTS
        )
        | None
    ) = F(None, "a list of numbers in [-4 pi, 4 pi], one per joint [rad or m]")
    robot: RobotField = F("arm4dof", f"a bundled robot ({_ROBOTS}) or a table {{mjcf, site}}")
    path: PathTable = F(..., "a table with one of waypoints, rectangle, circle, spline, csv")
    obstacles: list_of(Obstacle, max_length=MAX_OBSTACLES) = F(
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
