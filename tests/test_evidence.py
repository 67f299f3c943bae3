"""Evidence scenarios (#17): every bundled scenario with obstacles starts with every link farther
than the fuzzy boundary of Section V (params.FUZZY_BOUNDARY) from every obstacle, in MuJoCo's own
distances (the real shapes, not the planner's sphere covers)."""

import numpy as np
import pytest

from mjnmpc.robot.params import FUZZY_BOUNDARY
from mjnmpc.scenario.load import bundled_scenarios, load_scenario
from mjnmpc.sim.plant import Plant

_ALL = {n: load_scenario(n) for n in sorted(bundled_scenarios())}
WITH_OBSTACLES = [n for n, sc in _ALL.items() if sc.obstacles or sc.shapes]  # spheres or shapes


def test_the_evidence_set_is_not_empty():
    assert {"paper-workspace", "paper-fuzzy", "paper-on-path", "workcell"} <= set(WITH_OBSTACLES)


@pytest.mark.parametrize("name", WITH_OBSTACLES)
def test_every_link_starts_outside_the_boundary(name):
    sc = _ALL[name]
    plant = Plant(sc.robot, sc.obstacles, timestep=sc.timestep, shapes=sc.shapes)
    plant.reset(sc.initial_joints)
    d = plant.distances()  # every capsule against every obstacle geom [m]
    assert d.size and np.all(d > FUZZY_BOUNDARY), (name, d.round(4))


@pytest.mark.parametrize("name", ["paper-workspace", "paper-on-path", "paper-fuzzy"])
def test_the_paper_scenes_keep_clear_with_their_bundled_weights(name):
    """The main job keeps clear: each paper scene with its own weights (R = 0.8, R = 1.3, the
    fuzzy tuner) has no contact step at the default plant step, with a margin."""
    from mjnmpc.sim.loop import simulate

    m = simulate(_ALL[name]).metrics
    assert m["collisions"] == 0 and m["min_clearance_m"] > 0.005, (name, m["min_clearance_m"])


def test_the_obstacles_matter_in_paper_workspace():
    """Without the obstacle weight (R = 0) the arm runs into paper-workspace's spheres: the
    clearance of the bundled run is the controller's doing, not the spheres being out of the
    way."""
    from mjnmpc.sim.loop import simulate

    m = simulate(load_scenario("paper-workspace", ["controller.R=0"])).metrics
    assert m["collisions"] > 0 and m["min_clearance_m"] < 0
