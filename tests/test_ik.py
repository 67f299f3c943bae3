"""Start postures by inverse kinematics (`mjnmpc.robot.ik`): a scenario may leave out initial_joints."""

import json

import numpy as np
import pytest

from mjnmpc.cli import main
from mjnmpc.errors import ConfigError
from mjnmpc.model import robot_model
from mjnmpc.robot.ik import ik_candidates
from mjnmpc.scenario.load import bundled_scenarios, load_scenario
from mjnmpc.scenario.parse import parse_scenario
from mjnmpc.sim.loop import simulate


@pytest.mark.parametrize("name", ["paper-workspace", "arm7-workcell"])
def test_candidates_reach_the_point_and_rank_by_clearance(name):
    """Every candidate puts the tool on the path's first point (1e-6 m) a margin inside the
    joint ranges; they are distinct and ordered: feasible, then those well inside every range,
    each group by clearance; the best is at least as clear of the obstacles as the posture the
    bundled scenario chose by hand (when that one is as far from the limits)."""
    from mjnmpc.robot.ik import LIMIT_MARGIN, LIMIT_PREFERRED

    sc = load_scenario(name)
    robot, model = sc.planner_robot, robot_model(sc.planner_robot)
    target = sc.reference.waypoints[0]
    cands = ik_candidates(robot, model, target, sc.planner_obstacles)
    assert len(cands) >= 2
    ranges = robot.joint_ranges
    for c in cands:
        assert np.linalg.norm(model.fk(c.q) - target) <= 1e-6
        assert np.all(c.q >= ranges[:, 0] + LIMIT_MARGIN - 1e-9)
        assert np.all(c.q <= ranges[:, 1] - LIMIT_MARGIN + 1e-9)
        assert c.clearance == pytest.approx(
            min(robot.clearance(c.q, o.centre, o.radius) for o in sc.planner_obstacles), abs=1e-12
        )
    assert cands[0].feasible
    for inside in (True, False):
        group = [
            c.clearance for c in cands if c.feasible and (c.limits >= LIMIT_PREFERRED) == inside
        ]
        assert group == sorted(group, reverse=True)
    q0 = np.asarray(sc.initial_joints)
    given = min(robot.clearance(q0, o.centre, o.radius) for o in sc.planner_obstacles)
    if np.min(np.minimum(q0 - ranges[:, 0], ranges[:, 1] - q0)) >= LIMIT_PREFERRED:
        assert cands[0].clearance >= given - 1e-12


def _without_start(name):
    from mjnmpc.scenario.load import read_scenario_file

    data, path = read_scenario_file(name)
    data = dict(data)
    data.pop("initial_joints", None)
    return data, path


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_scenario_without_initial_joints_starts_on_the_path_and_clear(name):
    """Every bundled scenario runs with initial_joints removed: IK puts the tool on the path's
    first point, clear of every obstacle, and a short run completes from there."""
    data, path = _without_start(name)
    data["duration"] = 1.0
    sc = parse_scenario(data, default_name=name, base_dir=path.parent)
    model = robot_model(sc.planner_robot)
    assert np.linalg.norm(model.fk(sc.initial_joints) - sc.reference.waypoints[0]) <= 1e-6
    clear = min(
        (sc.robot.clearance(sc.initial_joints, o.centre, o.radius) for o in sc.planner_obstacles),
        default=np.inf,
    )
    assert sc.start_clearance == pytest.approx(clear, abs=1e-12) and clear > 0
    m = simulate(sc).metrics
    assert m["status"] == "completed" and m["collisions"] == 0


def test_no_clear_start_is_one_line():
    """A sphere on the path's first point: every posture's tool capsule touches it."""
    data, path = _without_start("paper-workspace")
    data["obstacles"] = [{"centre": [0.7, -0.2, -0.15], "radius": 0.05}]
    with pytest.raises(ConfigError) as e:
        parse_scenario(data, base_dir=path.parent)
    msg = str(e.value)
    assert msg.startswith("initial_joints") and "touches" in msg and "\n" not in msg


def test_cli_ik(capsys):
    assert main(["ik", "0.7", "-0.2", "-0.15", "--scenario", "paper-workspace"]) == 0
    out = capsys.readouterr().out
    assert "IK solutions" in out and "initial_joints = [" in out
    assert main(["ik", "0.4", "-0.25", "0.35", "--robot", "arm7dof", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows and all(len(r["q"]) == 7 for r in rows) and rows[0]["clearance_m"] is None
    assert main(["ik", "3", "0", "0"]) == 2  # beyond the reach: one line
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjnmpc: error: X Y Z") and "\n" not in err
