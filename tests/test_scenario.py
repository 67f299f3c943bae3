"""Scenario schema validation: every bad field gets a one-line error naming it."""

import copy

import pytest

from mjnmpc.errors import ConfigError
from mjnmpc.scenario import (_read, apply_overrides, bundled_scenarios, load_scenario,
                             parse_scenario)


@pytest.fixture()
def base():
    data, _ = _read("paper-workspace")
    return data


def test_bundled_scenarios_load():
    """Every bundled scenario validates."""
    names = set(bundled_scenarios())
    assert {"free", "paper-workspace", "paper-on-path", "paper-fuzzy"} <= names
    for n in names:
        assert load_scenario(n).duration > 0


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


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d.__setitem__("duration", 0), r"duration"),
    (lambda d: d.__setitem__("duration", float("nan")), r"duration.*finite"),
    (lambda d: d["controller"].__setitem__("period", -0.5), r"controller\.period"),
    (lambda d: d["controller"].__setitem__("Nc", 7), r"controller\.Nc.*<= Np"),
    (lambda d: d["controller"].__setitem__("period", 0.0005 * 3), r"controller\.period.*multiple"),
    (lambda d: d["controller"].__setitem__("Q", "ten"), r"controller\.Q"),
    (lambda d: d.__setitem__("initial_joints", [0, 0, 0]), r"initial_joints"),
    (lambda d: d["path"].__setitem__("speed", 0), r"path\.speed"),
    (lambda d: d.pop("path"), r"path"),
])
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
