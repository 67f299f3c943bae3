"""The declared schema of scenario files and sweep specs (pydantic v2), and its one-line errors.

The schema does the types, the ranges and the keys: every table is a model that refuses unknown
keys (naming the nearest valid one), every number is finite and of its declared kind, every
choice is an enumeration. What needs the robot, the files or several tables at once -- reach,
floor and base column, the start posture, the period as a whole multiple of the timestep, the
meshes, the robot's own MJCF, `NmpcConfig`'s cross-field rules -- is checked after it, by
`mjnmpc.scenario.parse.parse_scenario`. `scenario_json_schema` and `sweep_json_schema` give the JSON
Schema (``mjnmpc schema``) that editors use to complete and check TOML files.

**Integers** accept an integral float everywhere (``Np = 5.0`` is 5, ``fuzzy_iterations = 2.0``
is 2, ``seed = 3.0`` is 3); ``5.5``, ``true`` and ``"5"`` are refused. JSON Schema's own
``integer`` type means the same (a number with a zero fractional part), so both agree; and a
sweep that draws or grids a field with floats stays valid. **Numbers** accept integers and
floats, never booleans or strings, never NaN or inf. **Booleans** are only ``true``/``false``.

**Why pydantic** (and not msgspec or attrs + cattrs): its errors come as data -- a location
tuple, an error type, the input and the constraint (``{'type': 'greater_than', 'loc':
('obstacles', 1, 'radius'), 'input': -1, 'ctx': {'gt': 0}}``) -- so each turns into our one line
``field: got X; expected Y`` without parsing English, and a validator can raise an error type of
its own (``unknown_key``, with the valid keys) that arrives unchanged. msgspec 0.23's
``ValidationError`` is one English string without the input (``Expected `int` >= 1 - at
`$.controller.Np```, ``Object contains unknown field `Npp` - at `$.controller```): the field
path would have to be parsed out of the text and the value looked up again, and the "did you
mean" list rebuilt from our own copy of the keys. attrs + cattrs has no JSON Schema. Speed does
not decide it: validating ``workcell`` takes 0.03 ms, and building these models 0.10 s once per
process (measured here, 2-core x86_64, pydantic 2.14), next to a parse that then compiles MuJoCo
models and a run of a second or more; `mjnmpc.scenario.parse` imports this module only when it parses.
"""

from __future__ import annotations

import difflib
import math
import re
import types
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    model_validator,
)
from pydantic.json_schema import GenerateJsonSchema
from pydantic.types import AllowInfNan, Strict
from pydantic_core import PydanticCustomError

from mjnmpc.control.config import MIN_SHARPNESS, SOLVERS
from mjnmpc.control.controllers.fuzzy_nmpc import FUZZY_UPDATES
from mjnmpc.control.fuzzy import DEFUZZIFIERS, IMPLICATIONS
from mjnmpc.errors import ConfigError, unknown_key
from mjnmpc.model.base import PREDICTORS
from mjnmpc.robot.catalog import bundled_robots
from mjnmpc.robot.description import DEFAULT_SITE
from mjnmpc.robot.params import PLANT_TIMESTEP
from mjnmpc.world.shapes import MAX_EXTENT as SHAPE_EXTENT

__all__ = [
    "ScenarioFile",
    "SweepFile",
    "validate_scenario",
    "validate_sweep",
    "scenario_json_schema",
    "sweep_json_schema",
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
MAX_NAME = 100  # characters of a name (it becomes a directory name: runs/NAME-KIND)
MAX_TEXT = 2000  # characters of a description
MAX_PATH_TEXT = 4096  # characters of a file path (Linux's PATH_MAX)
MAX_RUNS = 100_000  # runs of a sweep: draws x grid points x settings (the draws' own bound)
MAX_LIST = 1000  # grid values, settings, overrides, random fields of a sweep


# -- value types --------------------------------------------------------------------------------
def _integral(v):
    """An integral float (5.0) is the integer 5; everything else is left for the strict check."""
    if isinstance(v, float) and math.isfinite(v) and v.is_integer():
        return int(v)
    return v


Number = Annotated[float, Strict(), AllowInfNan(False)]  # an int or a float, finite; no bool


def Integer(**bounds):
    """An integer type with bounds (``ge``, ``le``): the bounds sit inside the conversion of
    integral floats, so that they are the JSON Schema's ``minimum``/``maximum`` too."""
    return Annotated[int, Strict(), Field(**bounds), BeforeValidator(_integral)]


Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]
Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]
Coord = Annotated[Number, Field(ge=-MAX_COORD, le=MAX_COORD)]
# Text without NUL (no file name or terminal takes one): a description, a controller kind
Text = Annotated[Str, Field(max_length=MAX_TEXT, pattern=r"^[^\x00]*$")]
# A file path: non-empty, no NUL, at most PATH_MAX
FileName = Annotated[Str, Field(min_length=1, max_length=MAX_PATH_TEXT, pattern=r"^[^\x00]+$")]
# A name: printable, no path separator, not starting with a dot (it names runs/NAME-KIND, which
# must stay inside runs/: '../../x' or '/abs' would escape it)
Name = Annotated[
    Str,
    Field(min_length=1, max_length=MAX_NAME, pattern=r"^[^\x00-\x1f\x7f/\\.][^\x00-\x1f\x7f/\\]*$"),
]
_NAME = f"a string of 1 to {MAX_NAME} printable characters, no '/' or '\\', not starting with '.'"


def _vec(n: int, item=Coord):
    return Annotated[list[item], Field(min_length=n, max_length=n)]


def _list(item, *, max_length: int, min_length: int = 0):
    return Annotated[list[item], Field(min_length=min_length, max_length=max_length)]


Vec3 = _vec(3)
Point = Annotated[Vec3, Field(description=f"a point [x, y, z] [m], |x|, |y|, |z| <= {MAX_COORD:g}")]
ROBOT_NAMES = tuple(bundled_robots())
RobotName = Literal[ROBOT_NAMES]  # type: ignore[valid-type]
Plane = Literal["yz", "xz", "xy"]
PATH_KINDS = ("waypoints", "rectangle", "circle", "spline", "csv")


def F(default=..., expected: str = "", **kw):
    """A field whose ``expected`` phrase is both the JSON Schema's description (an editor shows
    it) and the "expected ..." of its error line."""
    return Field(default, description=expected, **kw)


class Table(BaseModel):
    """A TOML table: unknown keys are refused, naming the nearest valid one."""

    model_config = ConfigDict(extra="forbid")

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data):
        if isinstance(data, dict):
            valid = cls.model_fields
            for key in data:
                if key not in valid:
                    raise PydanticCustomError(
                        "unknown_key", "unknown key {key}", {"key": key, "valid": sorted(valid)}
                    )
        return data


def _fail(field: str | None, value, expected: str):
    """A validator's own error: ``field`` (relative to the table, or None for the table)."""
    ctx = {"expected": expected, "value": value}
    if field:
        ctx["field"] = field
    return PydanticCustomError("config", "{expected}", ctx)


# -- scenario: robot and plant --------------------------------------------------------------------
_ROBOTS = ", ".join(repr(n) for n in ROBOT_NAMES)


class RobotTable(Table):
    """``[robot]``: a bundled robot by name, or an MJCF arm."""

    name: RobotName | None = F(None, f"one of {_ROBOTS}")
    mjcf: FileName | None = F(None, "a path to an MJCF file (relative to the scenario file)")
    site: Annotated[Str, Field(min_length=1, max_length=MAX_NAME, pattern=r"^[^\x00]+$")] = F(
        DEFAULT_SITE, "a site name of the MJCF (the tool)"
    )
    max_joint_speed: _list(Positive, max_length=MAX_JOINTS) | None = F(
        None, "a list of numbers > 0, one per joint: Eq. (14)'s bounds [rad/s or m/s]"
    )

    @model_validator(mode="after")
    def _one_source(self):
        if self.name is not None and self.mjcf is not None:
            raise _fail(None, sorted(self.model_fields_set), "one of 'name' or 'mjcf', not both")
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
        _list(Annotated[NonNegative, Field(le=MAX_FRICTION)], max_length=MAX_JOINTS) | None
    ) = F(None, f"a list of numbers in [0, {MAX_FRICTION:g}], one per joint: D_v [N m s/rad]")
    dry_friction: (
        _list(Annotated[NonNegative, Field(le=MAX_FRICTION)], max_length=MAX_JOINTS) | None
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
    size: _vec(2, Annotated[Positive, Field(le=MAX_COORD)]) = F(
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
            raise _fail(None, sorted(self.model_fields_set), "one of 'plane' or 'normal', not both")
        return self


class PathTable(Table):
    """``[path]``: exactly one of waypoints, rectangle, circle, spline, csv."""

    waypoints: _list(Point, min_length=2, max_length=MAX_POINTS) | None = F(
        None, f"a list of 2 to {MAX_POINTS} points [x, y, z] [m]: a polyline"
    )
    rectangle: Rectangle | None = F(None, "a table {centre, size, plane}")
    circle: Circle | None = F(None, "a table {centre, radius, plane | normal}")
    spline: _list(Point, min_length=2, max_length=MAX_POINTS) | None = F(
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
        _list(Annotated[Positive, Field(le=MAX_DURATION)], min_length=1, max_length=MAX_POINTS)
        | None
    ) = F(None, f"a list of numbers in (0, {MAX_DURATION:g}], one per segment [s]")

    @model_validator(mode="after")
    def _one_kind(self):
        given = [k for k in PATH_KINDS if getattr(self, k) is not None]
        if len(given) != 1:
            raise _fail(
                None,
                sorted(self.model_fields_set),
                f"exactly one of {', '.join(repr(k) for k in PATH_KINDS)}",
            )
        kind, set_ = given[0], self.model_fields_set
        if "segment_times" in set_:
            if kind not in ("waypoints", "rectangle"):
                raise _fail(
                    "segment_times",
                    self.segment_times,
                    "no segment_times with a curve (its speed is path.speed)",
                )
            if "speed" in set_:
                raise _fail("speed", self.speed, "no speed with segment_times (one or the other)")
        if kind == "csv" and "speed" in set_:
            raise _fail("speed", self.speed, "no speed with csv (the file's times set it)")
        if kind == "csv" and self.closed:
            raise _fail("closed", True, "false with csv (a trajectory holds its last point)")
        if kind == "circle" and "closed" in set_ and not self.closed:
            raise _fail("closed", False, "true or left out (a circle is closed)")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in PATH_KINDS if getattr(self, k) is not None)


# -- scenario: obstacles --------------------------------------------------------------------------
class Sphere(Table):
    """``[[obstacles]]`` sphere, optionally moving."""

    centre: Vec3 = F(..., f"[x, y, z] [m], each in [-{MAX_COORD:g}, {MAX_COORD:g}]")
    radius: Annotated[Positive, Field(le=MAX_COORD)] = F(..., f"a number in (0, {MAX_COORD:g}] [m]")
    velocity: _vec(3, Annotated[Number, Field(ge=-MAX_SPEED, le=MAX_SPEED)]) = F(
        [0.0, 0.0, 0.0], f"[vx, vy, vz] [m/s], each in [-{MAX_SPEED:g}, {MAX_SPEED:g}]"
    )


class Shape(Table):
    """``[[obstacles]]`` box or mesh (static)."""

    box: _vec(3, Annotated[Positive, Field(le=SHAPE_EXTENT / 2)]) | None = F(
        None,
        f"half sizes [hx, hy, hz], numbers in (0, {SHAPE_EXTENT / 2:g}] [m] (a shape spans "
        f"at most {SHAPE_EXTENT:g} m)",
    )
    mesh: FileName | None = F(None, "an STL, OBJ or PLY file (relative to the scenario file)")
    pos: Vec3 = F([0.0, 0.0, 0.0], "[x, y, z] [m]")
    quat: _vec(4) = F([1.0, 0.0, 0.0, 0.0], "[w, x, y, z], non-zero")
    scale: Annotated[Positive, Field(le=1e3)] | _vec(
        3, Annotated[Positive, Field(le=1e3)]
    ) = F(1.0, "a number in (0, 1000] or [sx, sy, sz] in (0, 1000]")
    max_spheres: Integer(ge=1, le=64) = F(8, "an integer in [1, 64]: the planner's sphere cover")

    @model_validator(mode="after")
    def _one_shape(self):
        if (self.box is None) == (self.mesh is None):
            raise _fail(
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
    _vec(2, Annotated[NonNegative, Field(le=MAX_RANGE)]),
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
        raise _fail(where, value, "a finite number")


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

    name: Name | None = F(None, _NAME)
    description: Text = F("", f"a string of at most {MAX_TEXT} characters, no NUL")
    duration: Annotated[Positive, Field(le=MAX_DURATION)] = F(
        ..., f"a number in (0, {MAX_DURATION:g}] [s]"
    )
    initial_joints: (
        _list(
            Annotated[Number, Field(ge=-MAX_JOINT_VALUE, le=MAX_JOINT_VALUE)], max_length=MAX_JOINTS
        )
        | None
    ) = F(None, "a list of numbers in [-4 pi, 4 pi], one per joint [rad or m]")
    robot: RobotField = F("arm4dof", f"a bundled robot ({_ROBOTS}) or a table {{mjcf, site}}")
    path: PathTable = F(..., "a table with one of waypoints, rectangle, circle, spline, csv")
    obstacles: _list(Obstacle, max_length=MAX_OBSTACLES) = F(
        [], f"an array of at most {MAX_OBSTACLES} tables [[obstacles]]"
    )
    controller: ControllerField = Field(
        default_factory=FixedController, description="a table (kind, period, Np, ...)"
    )
    plant: PlantTable = Field(
        default_factory=PlantTable, description="a table (timestep, friction, mass_scale, mjcf)"
    )


# -- sweep spec -----------------------------------------------------------------------------------
NumberOrList = Number | Annotated[list[Number], Field(max_length=MAX_JOINTS)]
_DISTS = "{ uniform = [lo, hi] }, { choice = [...] } or { normal = [mean, sd] }"


def _same_shape(pair, field):
    a, b = pair
    if isinstance(a, list) != isinstance(b, list) or (isinstance(a, list) and len(a) != len(b)):
        raise _fail(field, list(pair), "[a, b]: two numbers or two lists of equal length")


class Uniform(Table):
    uniform: _vec(2, NumberOrList) = F(..., "[lo, hi]: numbers or equal-length lists")

    @model_validator(mode="after")
    def _shape(self):
        _same_shape(self.uniform, "uniform")
        return self


class Normal(Table):
    normal: _vec(2, NumberOrList) = F(..., "[mean, sd]: numbers or equal-length lists")

    @model_validator(mode="after")
    def _shape(self):
        _same_shape(self.normal, "normal")
        return self


class Choice(Table):
    choice: _list(Any, min_length=1, max_length=MAX_LIST) = F(
        ..., f"a list of 1 to {MAX_LIST} values"
    )


def _dist_tag(v):
    if isinstance(v, dict) and len(v) == 1 and next(iter(v)) in ("uniform", "normal", "choice"):
        return next(iter(v))
    return None


Distribution = Annotated[
    Annotated[Uniform, Tag("uniform")]
    | Annotated[Normal, Tag("normal")]
    | Annotated[Choice, Tag("choice")],
    Discriminator(
        _dist_tag,
        custom_error_type="config",
        custom_error_message="distribution",
        custom_error_context={"expected": _DISTS},
    ),
]
Values = Annotated[
    list[Any],
    Field(min_length=1, max_length=MAX_LIST, description=f"a list of 1 to {MAX_LIST} values"),
]
Override = Annotated[
    Str, Field(pattern=r"^\s*[^=\s][^=]*=", max_length=MAX_TEXT, description="'section.key=value'")
]
Overrides = _list(Override, max_length=MAX_LIST)


class Setting(Table):
    """``[[settings]]``: a labelled set of overrides."""

    label: Annotated[Str, Field(min_length=1, max_length=MAX_NAME, pattern=r"^[^\x00-\x1f]+$")] = F(
        ..., f"a string of 1 to {MAX_NAME} printable characters"
    )
    set: Overrides = F([], "a list of 'section.key=value' strings (TOML values)")


class SweepFile(Table):
    """A sweep spec (TOML): a base scenario x random draws x grid x settings."""

    model_config = ConfigDict(extra="forbid", title="mjnmpc sweep")

    name: Name = F("sweep", _NAME)
    description: Text = F("", f"a string of at most {MAX_TEXT} characters, no NUL")
    base: FileName = F(..., "a bundled scenario name or a .toml path (relative to this file)")
    seed: Integer(ge=0) = F(0, "an integer >= 0")
    draws: Integer(ge=0, le=100_000) = F(0, "an integer in [0, 100000]")
    set: Overrides = F([], "a list of 'section.key=value' strings, for every run")
    random: Annotated[dict[str, Distribution], Field(max_length=MAX_LIST)] = F(
        {}, f"a table of field = {_DISTS}"
    )
    grid: Annotated[dict[str, Values], Field(max_length=MAX_LIST)] = F(
        {}, "a table of field = [values...]"
    )
    settings: _list(Setting, min_length=1, max_length=MAX_LIST) = Field(
        default_factory=lambda: [Setting(label="base")],
        description="an array of tables {label, set} (default: one, 'base', with no overrides)",
    )
    keep_logs: Bool = F(
        False,
        "true or false: write each run's log.npz, metrics.json and plant.mjb.gz to OUT/runs/RUN/",
    )

    @model_validator(mode="after")
    def _consistent(self):
        if self.random and self.draws == 0:
            raise _fail("draws", 0, "an integer >= 1 when [random] is given")
        seen = set()
        for i, s in enumerate(self.settings):
            if s.label in seen:
                raise _fail(f"settings[{i}].label", s.label, "a label no other setting has")
            seen.add(s.label)
        runs = (
            max(self.draws, 1) * len(self.settings) * math.prod(len(v) for v in self.grid.values())
        )
        if runs > MAX_RUNS:
            raise _fail(None, runs, f"at most {MAX_RUNS} runs (draws x grid points x settings)")
        return self


# -- errors as one line ---------------------------------------------------------------------------
_FALLBACK = {
    "model_type": "a table",
    "dict_type": "a table",
    "model_attributes_type": "a table",
    "list_type": "a list",
    "tuple_type": "a list",
    "float_type": "a number",
    "int_type": "an integer",
    "bool_type": "true or false",
    "string_type": "a string",
    "finite_number": "a finite number",
}


def _unwrap(ann):
    """(type, description, discriminated) of a possibly Annotated type."""
    desc, disc = None, False
    while get_origin(ann) is Annotated:
        args = get_args(ann)
        for m in args[1:]:
            if isinstance(m, Discriminator):
                disc = True
            d = getattr(m, "description", None)
            if isinstance(d, str) and d:
                desc = d
        ann = args[0]
    return ann, desc, disc


def _tag_of(ann) -> str | None:
    for m in get_args(ann)[1:] if get_origin(ann) is Annotated else ():
        if isinstance(m, Tag):
            return m.tag
    return None


def _walk(model, loc):
    """Follow ``loc`` through the schema: ``(shown, (n, description))`` -- the loc's parts
    without union tags, and the deepest node on the way with a description (the first n parts
    reach it)."""
    ann, shown, best = model, [], (0, None)
    i, field_disc = 0, False
    while True:
        ann, desc, disc = _unwrap(ann)
        disc, field_disc = disc or field_disc, False
        if desc:
            best = (len(shown), desc)
        if i >= len(loc):
            break
        part, origin = loc[i], get_origin(ann)
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            f = ann.model_fields.get(part) if isinstance(part, str) else None
            if f is None:
                break
            shown.append(part)
            i += 1
            if f.description:
                best = (len(shown), f.description)
            field_disc = f.discriminator is not None or any(
                isinstance(m, Discriminator) for m in f.metadata
            )
            ann = f.annotation
            continue
        if origin in (Union, types.UnionType):
            members = [a for a in get_args(ann) if a is not type(None)]
            if disc:
                match = [a for a in members if _tag_of(a) == part]
                if not match:
                    break
                ann, i = match[0], i + 1
                continue
            if len(members) == 1:
                ann = members[0]
                continue
            break
        if origin in (list, tuple) and isinstance(part, int):
            shown.append(part)
            i += 1
            ann = get_args(ann)[0]
            continue
        if origin is dict and isinstance(part, str):
            shown.append(part)
            i += 1
            ann = get_args(ann)[1]
            continue
        break
    return shown, best


def _dotted(parts) -> str:
    """('obstacles', 1, 'radius') -> 'obstacles[1].radius'; a key with a dot is quoted as in
    TOML (random."obstacles.0.radius")."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            key = f'"{p}"' if "." in str(p) or not str(p) else str(p)
            out += ("." if out else "") + key
    return out


def _lookup(data, parts):
    node = data
    for p in parts:
        try:
            node = node[p]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def _relative(field: str) -> list:
    """'settings[2].label' -> ['settings', 2, 'label']."""
    out = []
    for name, idx in re.findall(r"([^.\[\]]+)|\[(\d+)\]", field):
        out.append(int(idx) if idx else name)
    return out


def config_error(exc: ValidationError, model, data, root: str) -> ConfigError:
    """The first of pydantic's errors as our one line: field path, got, expected, did you mean."""
    err = exc.errors(include_url=False)[0]
    kind, loc, ctx = err["type"], tuple(err["loc"]), err.get("ctx") or {}
    shown, (n, desc) = _walk(model, loc)
    if kind == "unknown_key":
        return unknown_key(_dotted(shown) or root, str(ctx["key"]), ctx["valid"])
    if kind == "config":  # our validators' own errors
        parts = shown + _relative(ctx.get("field", ""))
        value = ctx["value"] if "value" in ctx else _lookup(data, parts)
        return ConfigError(_dotted(parts) or root, value, ctx["expected"])
    parts = shown[:n] if desc else shown
    expected = desc or _FALLBACK.get(kind) or err["msg"][0].lower() + err["msg"][1:]
    value = _lookup(data, parts)
    if kind == "finite_number":
        expected = (
            expected.replace("a number", "a finite number", 1)
            if "a number" in expected
            else "a finite number"
        )
    if kind == "missing":
        expected += " (required)"
    if kind == "literal_error" and isinstance(err["input"], str):
        close = difflib.get_close_matches(
            err["input"], re.findall(r"'([^']*)'", ctx["expected"]), n=1
        )
        if close:
            expected += f"; did you mean {close[0]!r}?"
    return ConfigError(_dotted(parts) or root, value, expected)


def _validate(model, data, root: str):
    if not isinstance(data, dict):
        raise ConfigError(root, type(data).__name__, "a TOML table")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise config_error(exc, model, data, root) from None


def validate_scenario(data: dict) -> ScenarioFile:
    """Validate a scenario dictionary against the schema; `ConfigError` (one line) if not."""
    return _validate(ScenarioFile, data, "scenario")


def validate_sweep(data: dict) -> SweepFile:
    """Validate a sweep spec dictionary against the schema; `ConfigError` (one line) if not."""
    return _validate(SweepFile, data, "sweep")


# -- JSON Schema ----------------------------------------------------------------------------------
class _TomlSchema(GenerateJsonSchema):
    """TOML has no null: an optional field is just absent, so ``X | None`` is ``X``."""

    def nullable_schema(self, schema):
        return self.generate_inner(schema["schema"])

    def field_title_should_be_set(self, schema) -> bool:
        return False


def _drop_null_defaults(node):
    if isinstance(node, dict):
        if "default" in node and node["default"] is None:
            del node["default"]
        for v in node.values():
            _drop_null_defaults(v)
    elif isinstance(node, list):
        for v in node:
            _drop_null_defaults(v)
    return node


def _json_schema(model, title: str) -> dict:
    schema = _drop_null_defaults(model.model_json_schema(schema_generator=_TomlSchema))
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, **schema}


def scenario_json_schema() -> dict:
    """The JSON Schema of a scenario file (``mjnmpc schema``)."""
    s = _json_schema(ScenarioFile, "mjnmpc scenario")
    s["$defs"]["PathTable"]["oneOf"] = [{"required": [k]} for k in PATH_KINDS]
    s["$defs"]["Shape"]["oneOf"] = [{"required": ["box"]}, {"required": ["mesh"]}]
    return s


def sweep_json_schema() -> dict:
    """The JSON Schema of a sweep spec (``mjnmpc schema --sweep``)."""
    return _json_schema(SweepFile, "mjnmpc sweep")
