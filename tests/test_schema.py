"""The declared schema: its JSON Schema (``mjnmpc schema``) is a valid 2020-12 schema that
every bundled scenario and sweep satisfies and that refuses what the parser refuses for types,
ranges and keys."""

import copy
import json
import sys
from pathlib import Path

import jsonschema
import pytest

from mjnmpc.cli import main
from mjnmpc.scenario.load import bundled_scenarios, read_scenario_file
from mjnmpc.scenario.schema import scenario_json_schema
from mjnmpc.studies.sweep.spec import sweep_json_schema

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@pytest.fixture(scope="module")
def scenario_validator():
    schema = scenario_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_every_bundled_scenario_validates(scenario_validator):
    """Each bundled scenario file satisfies the printed JSON Schema."""
    names = sorted(bundled_scenarios())
    assert len(names) >= 9
    for name in names:
        data, _ = read_scenario_file(name)
        errors = [e.message for e in scenario_validator.iter_errors(data)]
        assert errors == [], name


def test_every_bundled_sweep_validates():
    """Each bundled sweep spec satisfies the sweep's JSON Schema."""
    schema = sweep_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    root = Path(__file__).resolve().parents[1] / "src" / "mjnmpc" / "studies" / "sweeps"
    specs = sorted(root.glob("*.toml"))
    assert specs
    for p in specs:
        assert [e.message for e in validator.iter_errors(tomllib.loads(p.read_text()))] == [], (
            p.name
        )


@pytest.mark.parametrize(
    "mutate",
    [
        lambda d: d["controller"].__setitem__("Npp", 5),  # an unknown key
        lambda d: d["controller"].__setitem__("Np", 0),
        lambda d: d["controller"].__setitem__("Np", 5.5),
        lambda d: d["controller"].__setitem__("solver", "osqp"),
        lambda d: d["obstacles"][0].__setitem__("radius", -1),
        lambda d: d["obstacles"][0].__setitem__("box", [0.1, 0.1, 0.1]),  # a sphere and a box
        lambda d: d["path"].__setitem__(
            "circle", {"centre": [0.7, 0, 0], "radius": 0.1}
        ),  # two kinds
        lambda d: d["path"]["rectangle"].__setitem__("plane", "zy"),
        lambda d: d.__setitem__("robot", "arm8dof"),
        lambda d: d.pop("duration"),
        lambda d: (
            d["plant"].__setitem__("dry_friction", 5)
            if "plant" in d
            else d.__setitem__("plant", {"dry_friction": 5})
        ),
    ],
)
def test_json_schema_refuses_what_the_parser_refuses(scenario_validator, mutate):
    """A bad type, range, choice or key fails the JSON Schema too (editors flag it)."""
    data, _ = read_scenario_file("paper-workspace")
    data = copy.deepcopy(data)
    mutate(data)
    assert not scenario_validator.is_valid(data)


def test_json_schema_integers_and_plugins(scenario_validator):
    """An integral float is an integer for the JSON Schema as for the parser, and a plug-in
    controller's table is open."""
    data, _ = read_scenario_file("paper-workspace")
    data["controller"]["Np"] = 5.0
    assert scenario_validator.is_valid(data)
    data["controller"] = {"kind": "my.pkg:Ctl", "gain": 3, "period": 0.5}
    assert scenario_validator.is_valid(data)
    data["controller"] = {"kind": "fixed", "gain": 3}
    assert not scenario_validator.is_valid(data)


def test_schema_command_prints_the_json_schema(capsys):
    """``mjnmpc schema`` prints the scenario's JSON Schema, ``--sweep`` the sweep's."""
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == scenario_json_schema()
    assert main(["schema", "--sweep"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == sweep_json_schema() and printed["title"] == "mjnmpc sweep"
