"""The declared schema changed no parsed value: the six scenarios bundled before it (and two
variants: IK instead of initial_joints; segment times, friction and a fuzzy controller) parse to
exactly the fields the hand-written parser gave (``tests/data/scenario_baseline.json``, written
by ``tests/scenario_snapshot.py`` from commit 013a484's parser)."""

import json
import math

import pytest

from mjnmpc.robot.params import PLANT_TIMESTEP
from scenario_snapshot import BASELINE, parse_case, snapshot

CASES = json.loads(BASELINE.read_text())


def _same(a, b, where=""):
    """Equal values, floats to the last bit (NaN equal to NaN)."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert sorted(a) == sorted(b), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        assert math.isnan(b), where
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def _parser_only(snap: dict) -> dict:
    """Leave out what other modules derive from the parsed values and may change on their own:
    cache keys (robot.py, shapes.py) and the shapes' sphere covers (the cover algorithm)."""
    snap = json.loads(json.dumps(snap))
    snap["robot"].pop("key")
    for key in ("planner_robot_key", "planner_obstacles"):
        snap.pop(key)
    for shape in snap["shapes"]:
        shape.pop("key")
    return snap


@pytest.mark.parametrize("name", sorted(CASES))
def test_parsed_fields_are_unchanged(name):
    """Every Scenario field (floats bit for bit: the path, the obstacles and shapes, the
    controller table, the arm's parameters, the robot description) is what the hand-written
    parser produced from the same dictionary."""
    case = CASES[name]
    parsed = _parser_only(case["parsed"])
    if "timestep" not in case["input"].get("plant", {}):
        # the one deliberate change since: the default plant step, 1 ms -> 10 ms (#15)
        assert parsed["timestep"] == 1e-3, name
        parsed["timestep"] = PLANT_TIMESTEP
    _same(_parser_only(snapshot(parse_case(case["input"]))), parsed, name)
