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
