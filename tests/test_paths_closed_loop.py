"""The bundled circle, spline and CSV-trajectory scenarios are tracked within 5 mm RMS at
2.5 cm/s, without obstacles, by the paper arm's fixed NMPC (Q = 10, R = 0.8, Np = 5, Nc = 1,
T = 0.5 s), over their full duration, from the start posture IK finds.

Measured (MuJoCo 4.0.1, CasADi 3.8.2, this 2-core x86_64 machine): circle 3.37 mm, spline
2.37 mm, trajectory 3.10 mm RMS; most of each is the first seconds, while the motors (time
constant 3.3 s) spin up from rest.
"""

import numpy as np
import pytest

from mjnmpc.scenario.load import load_scenario
from mjnmpc.sim.loop import simulate
from mjnmpc.world.paths import CircleReference, SplineReference
from mjnmpc.world.trajectory import TrajectoryReference

RMS_BOUND = 0.005  # [m]


@pytest.mark.parametrize(
    "name,kind",
    [("circle", CircleReference), ("spline", SplineReference), ("trajectory", TrajectoryReference)],
)
def test_new_path_kinds_are_tracked(name, kind):
    """Full duration (<= 60 s simulated), RMS error <= 5 mm, no collision, no solver failure;
    the path is at about 2.5 cm/s and IK put the tool on its first point."""
    sc = load_scenario(name)
    assert isinstance(sc.reference, kind) and sc.obstacles == () and sc.shapes == ()
    assert "initial_joints" not in sc.raw and sc.duration <= 60.0
    assert sc.controller == {"kind": "fixed", "period": 0.5, "Np": 5, "Nc": 1, "Q": 10.0, "R": 0.8}
    t = np.linspace(5.0, sc.duration, 2001)  # after the trajectory's 4 s ease-in
    p = sc.reference.position_at(t)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    assert np.median(speed) == pytest.approx(0.025, rel=0.02)
    m = simulate(sc).metrics
    assert m["status"] == "completed" and m["sim_time_s"] == pytest.approx(sc.duration)
    assert m["rms_tracking_error_m"] <= RMS_BOUND, m["rms_tracking_error_m"]
    assert m["collisions"] == 0 and m["solver_failures"] == 0


def test_bundled_csv_is_the_documented_figure_eight():
    """figure-eight.csv is what its header says: x = 0.7 m, y = 0.16 sin u, z = 0.08 sin 2u
    (so (z/0.08)^2 = 4 s^2 (1 - s^2) with s = y/0.16), every 0.25 s from 0 to 40 s."""
    sc = load_scenario("trajectory")
    ref = sc.reference
    t, p = ref.times, ref.points
    np.testing.assert_allclose(t, np.arange(161) * 0.25)
    np.testing.assert_allclose(p[:, 0], 0.7)
    s = p[:, 1] / 0.16
    np.testing.assert_allclose(
        (p[:, 2] / 0.08) ** 2, 4 * s**2 * (1 - s**2), atol=5e-5
    )  # 6 decimals
