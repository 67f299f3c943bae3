"""Scenario schema validation: every bad field gets a one-line error naming it."""

import pytest

from mjnmpc.errors import ConfigError
from mjnmpc.scenario.load import bundled_scenarios, load_scenario, read_scenario_file
from mjnmpc.scenario.overrides import apply_overrides
from mjnmpc.scenario.parse import parse_scenario


@pytest.fixture()
def base():
    data, _ = read_scenario_file("paper-workspace")
    return data


def test_bundled_scenarios_load():
    """Every bundled scenario validates, without a warning: none leaves the workspace,
    outruns the motors or repeats its path."""
    import warnings

    from mjnmpc.scenario.warnings import ScenarioWarning

    names = set(bundled_scenarios())
    assert {
        "free",
        "paper-workspace",
        "paper-on-path",
        "paper-fuzzy",
        "circle",
        "spline",
        "trajectory",
    } <= names
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        for n in names:
            sc = load_scenario(n)
            assert sc.duration > 0 and sc.warnings == ()


def _bad(data, match):
    with pytest.raises(ConfigError, match=match) as e:
        parse_scenario(data)
    assert "\n" not in str(e.value)


def test_unknown_key_suggests_nearest(base):
    """An unknown key is named, with the nearest valid one suggested."""
    base["controller"]["Npp"] = 5
    _bad(base, r"controller: got 'Npp'.*did you mean 'Np'")


def test_negative_radius(base):
    """A negative obstacle radius is rejected."""
    base["obstacles"][0]["radius"] = -0.1
    _bad(base, r"obstacles\[0\]\.radius")


def test_path_point_out_of_reach(base):
    """A path point beyond the arm's 1.2 m reach is rejected."""
    base["path"] = {"waypoints": [[0.7, 0, 0], [1.3, 0, 0]], "speed": 0.02}
    _bad(base, r"path\.waypoints\[1\].*reach 1\.2")


def test_path_point_below_base(base):
    """A path point below the floor (the arm's base) is rejected."""
    base["path"] = {"waypoints": [[0.5, 0, 0], [0.5, 0, -1.05]], "speed": 0.02}
    _bad(base, r"path\.waypoints\[1\].*floor")


def test_obstacle_enclosing_base(base):
    """An obstacle on the base column is rejected."""
    base["obstacles"][0]["centre"] = [0.0, 0.0, -0.5]
    _bad(base, r"obstacles\[0\]\.centre.*base")


def test_initial_state_penetrating(base):
    """An initial posture that already penetrates an obstacle is rejected."""
    base["obstacles"][0]["centre"] = [0.7, -0.2, -0.15]  # on the end-effector
    _bad(base, r"initial_joints.*penetrate")


@pytest.mark.parametrize(
    "mutate,match",
    [
        (lambda d: d.__setitem__("duration", 0), r"duration"),
        (lambda d: d.__setitem__("duration", float("nan")), r"duration.*finite"),
        (lambda d: d["controller"].__setitem__("period", -0.5), r"controller\.period"),
        (lambda d: d["controller"].__setitem__("Nc", 7), r"controller\.Nc.*<= Np"),
        (
            lambda d: d["controller"].__setitem__("period", 0.0005 * 3),
            r"controller\.period.*multiple",
        ),
        (lambda d: d["controller"].__setitem__("Q", "ten"), r"controller\.Q"),
        (lambda d: d.__setitem__("initial_joints", [0, 0, 0]), r"initial_joints"),
        (lambda d: d["path"].__setitem__("speed", 0), r"path\.speed"),
        (lambda d: d.pop("path"), r"path"),
    ],
)
def test_bad_fields(base, mutate, match):
    """Bad values name their field."""
    mutate(base)
    _bad(base, match)


def test_set_overrides_nested_and_indexed(base):
    """--set reaches nested tables and array entries and parses TOML values."""
    d = apply_overrides(base, ["controller.R=0", "obstacles.1.radius=0.07", "path.closed=false"])
    assert d["controller"]["R"] == 0 and d["obstacles"][1]["radius"] == 0.07
    assert d["path"]["closed"] is False
    assert base["controller"]["R"] == 0.8  # the original is not modified


def test_set_needs_equals():
    """A --set without '=' is a clear error."""
    with pytest.raises(ConfigError, match=r"--set"):
        apply_overrides({}, ["controller.R"])


def test_missing_and_non_toml_files(tmp_path):
    """A missing file or a file that is not TOML is a clear error."""
    with pytest.raises(ConfigError, match="scenario.*bundled name"):
        load_scenario(str(tmp_path / "nope.toml"))
    p = tmp_path / "bad.toml"
    p.write_text("this is = = not toml")
    with pytest.raises(ConfigError, match="valid TOML"):
        load_scenario(str(p))


# -- the declared schema: one line per error, the drift it fixed -----------------------------------
import math  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from mjnmpc.scenario.warnings import ScenarioWarning, path_warnings, tool_capacity  # noqa: E402


@pytest.fixture()
def free():
    data, _ = read_scenario_file("free")
    return data


def _parse(data, **kw):
    """Parse with warnings turned into errors (a test that wants one catches it)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        return parse_scenario(data, **kw)


@pytest.mark.parametrize(
    "sets,message",
    [
        (
            ["controller.Np=0"],
            "controller.Np: got 0; expected an integer in [1, 50] (prediction horizon)",
        ),
        (
            ["obstacles.1.radius=-0.1"],
            "obstacles[1].radius: got -0.1; expected a number in (0, 100] [m]",
        ),
        (
            ['path.rectangle.plane="yzx"'],
            "path.rectangle.plane: got 'yzx'; expected one of 'yz', 'xz', 'xy'; did you mean 'yz'?",
        ),
        (
            ["controller.Npp=5"],
            "controller: got 'Npp'; expected one of ['Do_range', 'Do_sharpness', "
            "'Dp_range', 'Dp_smoothing', 'Nc', 'Np', 'Q', 'R', 'codegen', 'final_step', "
            "'joint_limit_margin', "
            "'joint_limit_weight', 'kind', 'max_iter', 'max_joint_speed_deg', 'min_clearance', 'obstacle_slots', 'period', 'predictor', 'rti', 'solver', "
            "'speed_weight', 'substeps', 'time_budget', 'tol']; did you mean 'Np'?",
        ),
        (
            ['robot="arm8dof"'],
            "robot: got 'arm8dof'; expected a bundled robot ('arm4dof', "
            "'arm7dof') or a table {mjcf, site}; did you mean 'arm7dof'?",
        ),
        (
            ["plant.dry_friction=5"],
            "plant.dry_friction: got 5; expected a list of numbers in [0, 1000], one per joint: D_d [N m]",
        ),
        (
            ["plant.dry_friction=[1, 2]"],
            "plant.dry_friction: got [1.0, 2.0]; expected a list of 4 numbers >= 0, one per joint [N m]",
        ),
        (
            ["plant.viscous_friction=[0, -1, 0, 0]"],
            "plant.viscous_friction: got [0, -1, 0, 0]; "
            "expected a list of numbers in [0, 1000], one per joint: D_v [N m s/rad]",
        ),
        (
            ["controller.Np=5.5"],
            "controller.Np: got 5.5; expected an integer in [1, 50] (prediction horizon)",
        ),
        (
            ["controller.Np=true"],
            "controller.Np: got True; expected an integer in [1, 50] (prediction horizon)",
        ),
        (
            ["obstacles.0.centre=[0.4, true, 0.3]"],
            "obstacles[0].centre: got [0.4, True, 0.3]; "
            "expected [x, y, z] [m], each in [-100, 100]",
        ),
        (["duration=inf"], "duration: got inf; expected a finite number in (0, 3600] [s]"),
        (
            ['controller.kind="fuzzy"', "controller.fuzzy_iterations=0"],
            "controller.fuzzy_iterations: got 0; expected an integer in [1, 20]",
        ),
        (
            ["controller.kind=3"],
            "controller.kind: got 3; expected 'fixed', 'fuzzy', 'predictive-fuzzy', an entry "
            "point or 'package.module:Class'",
        ),
        (["path.closed=1"], "path.closed: got 1; expected true or false (the end joins the start)"),
        (
            ["path.circle={centre=[0.7,0,0], radius=0.1}"],
            "path: got ['closed', 'circle', "
            "'rectangle', 'speed']; expected exactly one of 'waypoints', 'rectangle', 'circle', "
            "'spline', 'csv'",
        ),
    ],
)
def test_one_line_errors(base, sets, message):
    """The schema's errors: one line naming the field path, the value, what is allowed (and
    the nearest valid name), exactly as users read them."""
    with pytest.raises(ConfigError) as e:
        parse_scenario(apply_overrides(base, sets))
    assert str(e.value) == message.replace(
        "['closed', 'circle', 'rectangle', 'speed']",
        str(sorted(["closed", "circle", "rectangle", "speed"])),
    )


def test_friction_lengths_follow_the_robot(base):
    """A friction list of the wrong length is reported under plant.*, with the robot's joint
    count (4 for the paper arm, 7 for arm7dof)."""
    d = apply_overrides(base, ['robot="arm7dof"', "plant.dry_friction=[1, 2]"])
    d.pop("initial_joints")
    d["obstacles"] = []
    with pytest.raises(
        ConfigError, match=r"^plant\.dry_friction: got \[1\.0, 2\.0\]; expected a list of 7 numbers"
    ):
        parse_scenario(d)


def test_integral_floats_are_integers_everywhere(base):
    """Np = 5.0 and fuzzy_iterations = 2.0 are both accepted, as the integers 5 and 2 (in the
    controller's table too); max_spheres = 3.0 likewise."""
    sc = _parse(
        apply_overrides(
            base,
            ['controller.kind="fuzzy"', "controller.Np=5.0", "controller.fuzzy_iterations=2.0"],
        )
    )
    assert sc.controller["Np"] == 5 and type(sc.controller["Np"]) is int
    assert sc.controller["fuzzy_iterations"] == 2 and type(sc.controller["fuzzy_iterations"]) is int
    assert sc.nmpc_config.Np == 5
    from mjnmpc.control.controllers.fuzzy_nmpc import FuzzyNmpcController

    assert FuzzyNmpcController(dict(sc.controller)).fuzzy_iterations == 2  # the controller too
    d = apply_overrides(
        base, ["obstacles=[{box=[0.03,0.03,0.03], pos=[0.4,0.1,0.3], max_spheres=3.0}]"]
    )
    assert _parse(d, base_dir=None).shapes[0].max_spheres == 3


def test_nmpc_config_is_built_once(base, monkeypatch):
    """The solver's NmpcConfig is derived from the scenario's one controller table, built once
    (on first use) and equal to the table's options; controller is the read-only table of the
    keys the file gave; a fuzzy table's NMPC part makes the same config."""
    from mjnmpc.control.config import NmpcConfig

    calls = []
    real = NmpcConfig.__post_init__
    monkeypatch.setattr(NmpcConfig, "__post_init__", lambda self: (calls.append(1), real(self))[1])
    sc = _parse(apply_overrides(base, ["controller.Q=7"]))
    assert sc.nmpc_config.Q == 7.0 and sc.nmpc_config.Np == 5
    assert sc.nmpc_config is sc.nmpc_config and len(calls) == 1
    assert sc.controller == {"kind": "fixed", "period": 0.5, "Np": 5, "Nc": 1, "Q": 7.0, "R": 0.8}
    assert sc.controller.options.R == 0.8 and sc.controller.options.Do_sharpness == 100.0
    fz = _parse(apply_overrides(base, ['controller.kind="fuzzy"', "controller.boundary=0.3"]))
    # the fuzzy tuner solves to tol 1e-7 (FuzzyOptions)
    assert (
        fz.nmpc_config == NmpcConfig(Q=10.0, R=0.8, tol=1e-7) and fz.controller["boundary"] == 0.3
    )


def test_scenario_is_frozen_all_the_way_down(base):
    """A scenario's controller table and raw dictionary refuse changes (TypeError, naming
    mjnmpc.override), nested ones too, so a change can never be silently ignored by run or
    leak into override; override makes the changed copy."""
    import mjnmpc

    sc = _parse(base)
    for change in (
        lambda: sc.controller.__setitem__("R", 0.0),
        lambda: sc.raw.__setitem__("duration", 77),
        lambda: sc.raw["obstacles"][0].__setitem__("radius", 1.0),
        lambda: sc.raw["obstacles"].append({}),
        lambda: sc.controller.update(R=0.0),
        lambda: sc.controller.options.__setattr__("R", 0.0),
    ):
        with pytest.raises((TypeError, ValueError), match="read-only|frozen|Instance is frozen"):
            change()
    assert mjnmpc.override(sc, {}).duration == sc.duration == base["duration"]
    assert mjnmpc.override(sc, {"controller.R": 0.0}).nmpc_config.R == 0.0
    assert sc.nmpc_config.R == 0.8


def test_plugin_controller_table_stays_open(base):
    """A plug-in's [controller] table takes any keys (the plug-in reads them); its period is
    still checked, and no value in it may be NaN."""
    # any importable class will do: the parser looks it up (a wrong kind fails at once)
    d = apply_overrides(
        base,
        ['controller={kind="mjnmpc.control.base:Controller", gain=3, table={a=[1, 2]}, Np=2.5}'],
    )
    sc = _parse(d)
    assert sc.controller == {
        "kind": "mjnmpc.control.base:Controller",
        "gain": 3,
        "table": {"a": [1, 2]},
        "Np": 2.5,
    }
    assert sc.nmpc_config is None and sc.period == 0.5
    with pytest.raises(
        ConfigError, match=r"^controller\.period: got 0\.0007; expected a whole multiple"
    ):
        parse_scenario(apply_overrides(d, ["controller.period=0.0007"]))
    with pytest.raises(
        ConfigError, match=r"^controller\.table\.a\[1\]: got nan; expected a finite number$"
    ):
        parse_scenario(apply_overrides(d, ["controller.table.a=[1, nan]"]))


def test_schema_controller_fields_match_nmpc_config():
    """The scenario schema composes each controller's own declared options (plus kind), and
    NmpcConfig has exactly the NMPC's fields with the declared defaults (no drift)."""
    from dataclasses import fields

    from mjnmpc.control.config import NmpcConfig, NmpcOptions
    from mjnmpc.control.controllers.fuzzy_options import FuzzyOptions, PredictiveFuzzyOptions
    from mjnmpc.scenario.schema import FixedController, FuzzyController, PredictiveFuzzyController

    nmpc = {f.name for f in fields(NmpcConfig)}
    assert set(NmpcOptions.model_fields) == nmpc
    assert set(FixedController.model_fields) == nmpc | {"kind"}
    assert set(FuzzyController.model_fields) == set(FuzzyOptions.model_fields) | {"kind"}
    assert set(PredictiveFuzzyController.model_fields) == set(
        PredictiveFuzzyOptions.model_fields
    ) | {"kind"}
    assert nmpc < set(FuzzyOptions.model_fields) and nmpc < set(PredictiveFuzzyOptions.model_fields)
    for f in fields(NmpcConfig):  # the same defaults
        default = NmpcOptions.model_fields[f.name].default
        assert (tuple(default) if isinstance(default, list) else default) == f.default, f.name


# -- the new path kinds in a scenario ---------------------------------------------------------------
def test_circle_spline_and_csv_paths(free, tmp_path):
    """[path] takes a circle, a spline or a CSV file (relative to the scenario's folder); IK
    puts the tool on the first point."""
    from mjnmpc.world.paths import CircleReference, SplineReference
    from mjnmpc.world.trajectory import TrajectoryReference

    free["duration"] = 15.0
    d = dict(
        free,
        path={"circle": {"centre": [0.7, 0, 0], "radius": 0.1, "normal": [1, 0, 0]}, "speed": 0.02},
    )
    sc = _parse(d)
    assert isinstance(sc.reference, CircleReference) and sc.reference.speed == 0.02
    np.testing.assert_allclose(sc.reference.position_at(0), [0.7, 0, -0.1], atol=1e-12)
    d = dict(free, path={"spline": [[0.7, -0.1, 0], [0.7, 0.1, 0], [0.7, 0, 0.1]], "closed": True})
    sc = _parse(d)
    assert isinstance(sc.reference, SplineReference) and sc.reference.speed == 0.03
    (tmp_path / "t.csv").write_text("t,x,y,z\n0,0.7,0,0\n10,0.7,0.1,0\n20,0.7,0.1,0.1\n")
    free.pop("initial_joints")
    sc = _parse(dict(free, path={"csv": "t.csv"}), base_dir=tmp_path)
    assert isinstance(sc.reference, TrajectoryReference) and sc.reference.period == 20.0
    ik = np.asarray(sc.robot.capsule_points(sc.initial_joints))[-1, 1]
    np.testing.assert_allclose(ik, [0.7, 0, 0], atol=1e-6)


@pytest.mark.parametrize(
    "path,message",
    [
        (
            {"circle": {"centre": [0.7, 0, 0], "radius": 0.1}, "segment_times": [1.0]},
            "path.segment_times: got [1.0]; expected no segment_times with a curve (its speed is path.speed)",
        ),
        (
            {"waypoints": [[0.7, 0, 0], [0.7, 0.1, 0]], "speed": 0.02, "segment_times": [3.0]},
            "path.speed: got 0.02; expected no speed with segment_times (one or the other)",
        ),
        (
            {"csv": "t.csv", "speed": 0.02},
            "path.speed: got 0.02; expected no speed with csv (the file's times set it)",
        ),
        (
            {"csv": "t.csv", "closed": True},
            "path.closed: got True; expected false with csv (a trajectory holds its last point)",
        ),
        (
            {"circle": {"centre": [0.7, 0, 0], "radius": 0.1}, "closed": False},
            "path.closed: got False; expected true or left out (a circle is closed)",
        ),
        (
            {"circle": {"centre": [0.7, 0, 0], "radius": 0.1, "plane": "xz", "normal": [0, 1, 0]}},
            "path.circle: got ['centre', 'normal', 'plane', 'radius']; expected one of 'plane' or 'normal', not both",
        ),
        (
            {"circle": {"centre": [0.7, 0, 0], "radius": 0}},
            "path.circle.radius: got 0; expected a number in (0, 100] [m]",
        ),
        (
            {"circle": {"centre": [0.7, 0, 0], "radius": 0.1, "normal": [0, 0, 0]}},
            "path.circle.normal: got [0.0, 0.0, 0.0]; expected a non-zero vector [nx, ny, nz]",
        ),
        (
            {"circle": {"centre": [0.7, 0, 0], "radius": 0.1, "plain": "yz"}},
            "path.circle: got 'plain'; expected one of ['centre', 'normal', 'plane', 'radius']; did you mean 'plane'?",
        ),
        (
            {"spline": [[0.7, 0, 0], [1.3, 0, 0]]},
            "path.spline[1]: got [1.3, 0.0, 0.0]; expected a "
            "point closer than the arm's reach 1.2 m to the shoulder (origin)",
        ),
        (
            {"spline": [[0.7, 0, 0], [0.7, 0.1]]},
            "path.spline[1]: got [0.7, 0.1]; expected a point [x, y, z] [m], |x|, |y|, |z| <= 100",
        ),
        (
            {"csv": "far.csv"},
            "path.csv line 3: got [0.3, 0.0, -1.05]; expected a point above the "
            "floor z = -1.0 m (the base)",
        ),
        (
            {"csv": 3},
            "path.csv: got 3; expected a CSV file of t, x, y, z rows [s, m] (relative to the scenario file)",
        ),
    ],
)
def test_bad_new_paths(free, tmp_path, path, message):
    """Each new path rule is one line naming its field; the file's own points are errors."""
    (tmp_path / "t.csv").write_text("0,0.7,0,0\n1,0.7,0.1,0\n")
    (tmp_path / "far.csv").write_text("t,x,y,z\n0,0.7,0,0\n1,0.3,0,-1.05\n")
    with pytest.raises(ConfigError) as e:
        parse_scenario(dict(free, path=path), base_dir=tmp_path)
    assert str(e.value) == message


# -- warnings -------------------------------------------------------------------------------------
def _warnings_of(data, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc = parse_scenario(data, **kw)
    mine = [str(w.message) for w in caught if issubclass(w.category, ScenarioWarning)]
    assert mine == list(sc.warnings)
    assert all("\n" not in m for m in mine)
    return mine


def test_warns_when_a_curve_leaves_the_workspace(free):
    """A curve that bulges out of the reach or under the floor between its given points warns
    (its sampled points), one line each, and still parses."""
    free["path"] = {"circle": {"centre": [0.9, 0, 0], "radius": 0.35, "plane": "xy"}}
    free["duration"] = 10.0
    (w,) = _warnings_of(free)
    assert w == (
        "path: leaves the reachable workspace: [1.25, 0, 0] m is 1.25 m from the "
        "shoulder, beyond the arm's reach 1.2 m"
    )
    free["path"] = {"spline": [[0.3, 0, -0.6], [0.4, 0, -0.99], [0.65, 0, -0.97]]}
    (w,) = _warnings_of(free)
    assert w == "path: goes below the floor z = -1 m (to [0.483, 0, -1.006] m)"


def test_warns_when_the_path_outruns_or_outaccelerates_the_motors(free):
    """A speed above the motors' no-load estimate, and a curvature x speed^2 above their
    full-voltage estimate, each warn in one line."""
    free["path"] = {"circle": {"centre": [0.7, 0, 0], "radius": 0.15}, "speed": 5.0}
    free["duration"] = 0.5  # one period (a shorter run warns of that too)
    notes = _warnings_of(free)
    assert any(
        m.startswith("path: asks for a tool speed of 5 m/s, more than the motors give")
        for m in notes
    )
    free["path"]["speed"] = 0.5  # 0.5^2 / 0.15 = 1.67 m/s^2 > about 1.05
    (w,) = _warnings_of(free)
    assert w.startswith("path: asks for a tool acceleration of 1.67 m/s^2 (curvature x speed^2)")


def test_warns_when_duration_repeats_a_closed_path(base):
    """A duration longer than one traversal of a closed path warns; an open path does not."""
    (w,) = _warnings_of(apply_overrides(base, ["duration=60.0"]))
    assert w == (
        "duration: 60 s is longer than one traversal of the closed path (56 s): the "
        "path repeats (1.07 traversals)"
    )
    assert _warnings_of(apply_overrides(base, ["duration=60.0", "path.closed=false"])) == []


def test_tool_capacity_of_the_paper_arm():
    """The capacity estimate, from MuJoCo's model, agrees with the paper arm's closed form:
    no-load speeds 0.306 / 3.06 rad/s at 24 V, levers |J_i(q0)|, and full-voltage accelerations
    tau_i (M^-1)_ii from rest."""
    sc = load_scenario("free")
    cap = tool_capacity(sc.robot, sc.initial_joints, 400.0)
    np.testing.assert_allclose(cap.joint_speeds, [0.3064, 0.3064, 3.0638, 3.0638], rtol=1e-3)
    from mjnmpc.model import robot_model

    model, q = robot_model(sc.planner_robot), sc.initial_joints  # the closed form, not MuJoCo
    np.testing.assert_allclose(cap.levers, np.linalg.norm(model.jacobian(q), axis=0), rtol=1e-9)
    rest = np.zeros(4)
    for i in range(4):  # from rest, one motor at 24 V, gravity aside
        v = np.zeros(4)
        v[i] = 24.0
        qdd = (
            np.asarray(model.qdd(q, rest, v)).ravel() - np.asarray(model.qdd(q, rest, rest)).ravel()
        )
        assert cap.joint_accelerations[i] == pytest.approx(qdd[i], rel=1e-9)
    assert cap.speed == pytest.approx(float(cap.joint_speeds @ cap.levers))
    assert cap.acceleration == pytest.approx(float(cap.joint_accelerations @ cap.levers))
    # Eq. (14) caps the speeds; a plug-in (no Eq. 14) gets the motors' own
    slow = tool_capacity(sc.robot, sc.initial_joints, 10.0)
    assert slow.joint_speeds.max() == pytest.approx(math.radians(10.0))
    assert path_warnings(sc.robot, sc.reference, sc.initial_joints, 56.0) == []


_PLUGIN = """
from pydantic import BaseModel, ConfigDict, Field

from mjnmpc.control.base import Controller


class GainOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    period: float = 0.5
    gain: float = Field(1.0, gt=0, description="a number > 0")


class GainController(Controller):
    options = GainOptions

    def reset(self, task):
        pass

    def compute(self, m):
        return [0.0] * 4


class Open(GainController):
    options = None
"""


def test_a_plugin_declares_its_options_and_the_schema_validates_with_them(
    base, tmp_path, monkeypatch
):
    """A plug-in whose class declares ``options`` (a pydantic model) has its [controller] table
    validated by it when the scenario is parsed (one line, field path, did-you-mean); one that
    declares none has its table passed through."""
    (tmp_path / "gainplug.py").write_text(_PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    sc = _parse(apply_overrides(base, ['controller={kind="gainplug:GainController", gain=3}']))
    assert sc.controller == {"kind": "gainplug:GainController", "gain": 3.0}
    assert sc.controller.options.gain == 3.0 and sc.nmpc_config is None
    for sets, message in (
        (["controller.gain=-1"], "controller.gain: got -1; expected a number > 0"),
        (["controller.gian=2"], "controller: got 'gian'; expected one of ['gain', 'period']"),
    ):
        d = apply_overrides(base, ['controller={kind="gainplug:GainController"}', *sets])
        with pytest.raises(ConfigError) as e:
            parse_scenario(d)
        assert str(e.value).startswith(message), str(e.value)
    assert "did you mean 'gain'" in str(e.value)
    opened = _parse(apply_overrides(base, ['controller={kind="gainplug:Open", gian=2}']))
    assert opened.controller == {"kind": "gainplug:Open", "gian": 2}
    assert opened.controller.options is None


def test_the_schema_reads_option_names_without_casadi():
    """Importing the scenario schema (and with it every controller's declared options) does not
    load CasADi."""
    import subprocess
    import sys

    code = "import mjnmpc.scenario.schema, sys; print('casadi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize(
    "sets, message",
    [
        (
            ["path.circle.radius=5"],
            "path.circle.radius: got 5.0; expected a radius below the arm's reach 1.2 m "
            "(5 m? lengths are in metres)",
        ),
        (["path.circle.radius=15"], "(15 m? lengths are in metres)"),
        (["path.circle.radius=1.5"], "path.circle.radius: got 1.5; expected a radius below"),
        (["path.circle.centre=[7, 0, 0]"], "(7 m? lengths are in metres)"),
    ],
)
def test_a_length_far_beyond_reach_gets_a_unit_hint(free, sets, message):
    """A circle too large for the arm blames its radius (not the point it puts out of reach),
    and a length far beyond the reach (over twice it) adds a unit hint."""
    d = apply_overrides(
        dict(free, path={"circle": {"centre": [0.7, 0, 0], "radius": 0.1}}), ["duration=5"] + sets
    )
    with pytest.raises(ConfigError) as e:
        parse_scenario(d)
    assert message in str(e.value) and "\n" not in str(e.value)
    if "1.5" in sets[0]:
        assert "lengths are in metres" not in str(e.value)


def test_the_point_screen_agrees_with_the_robot(free):
    """The screen that spares a CSV file's millions of rows a call each agrees with the robot's
    own check: every point it clears passes RobotDescription.check_point."""
    from mjnmpc.robot.catalog import robot_named

    robot = robot_named("arm4dof")
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1.4, 1.4, (4000, 3))
    dist = np.linalg.norm(pts - np.asarray(robot.reach_centre), axis=1)
    cleared = dist < robot.reach * (1 - 1e-9)
    if robot.floor_z is not None:
        cleared &= pts[:, 2] > robot.floor_z + 1e-9
    assert 0 < cleared.sum() < len(pts)
    for p in pts[cleared]:
        robot.check_point(p, "p")  # raises if the screen were wrong


def test_a_misspelt_scenario_name_gets_a_did_you_mean(capsys):
    """load_scenario (both of them) and mjnmpc run name the nearest bundled scenario."""
    import mjnmpc
    from mjnmpc.cli.app import main
    from mjnmpc.scenario.load import load_scenario

    for load in (load_scenario, mjnmpc.load_scenario):
        with pytest.raises(ConfigError, match=r"did you mean 'paper-workspace'\?$"):
            load("paper-workspce")
    assert main(["run", "paper-workspce"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did you mean 'paper-workspace'?" in err[0]


def test_a_dict_scenario_is_named_after_its_robot_and_path(free):
    """A scenario dictionary without a name is named after its robot and path kind, not the
    catch-all 'scenario'; a given name or default_name wins."""
    d = {k: v for k, v in free.items() if k != "name"}
    assert _parse(d).name == "arm4dof-rectangle"
    assert _parse(d, default_name="mine").name == "mine"
    assert _parse(dict(d, name="given"), default_name="mine").name == "given"


def test_scenarios_are_listed_without_parsing_them(monkeypatch, capsys):
    """mjnmpc scenarios lists every bundled scenario with its description, read from the file
    without validating it (no parse, no robot): as quick as --version."""
    import mjnmpc.scenario.parse as parse
    from mjnmpc.cli.app import main
    from mjnmpc.scenario.load import bundled_scenarios, describe_scenarios

    monkeypatch.setattr(parse, "parse_scenario", lambda *a, **k: pytest.fail("parsed"))
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == sorted(bundled_scenarios())
    descriptions = describe_scenarios()
    assert all(
        descriptions[n] and descriptions[n] in line for n, line in zip(sorted(descriptions), out)
    )
