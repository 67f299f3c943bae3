"""The bench's scale scene (`mjnmpc.studies.bench.scale`): far spheres cost slots, not the tracking."""

import numpy as np

from mjnmpc.studies.bench.scale import far_spheres, scene_worker


def test_the_far_spheres_fit_the_default_slots_and_leave_the_tracking_alone():
    """64 spheres behind the arm fill at most the default 8 slots without a recompile, and the
    path is the one of a single sphere to 0.1 mm (the README's resolution)."""
    many = scene_worker(64, 3.0)
    one = scene_worker(1, 3.0)
    assert many["status"] == one["status"] == "completed"
    assert many["slots"] == 8 and many["slot_warnings"] == 0
    assert abs(many["rms_tracking_error_m"] - one["rms_tracking_error_m"]) < 1e-4
    assert set(many) >= {"build_s", "solve_ms", "realtime_factor", "rss_mb"}


def test_far_spheres_are_a_fixed_draw_behind_the_base():
    """The draw is reproducible and every sphere is behind the shoulder (x < -2.9 m)."""
    a, b = far_spheres(50), far_spheres(50)
    assert a == b
    assert np.all(np.array([s["centre"][0] for s in a]) < -2.9)
