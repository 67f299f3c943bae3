"""Reference generation along polylines."""

import numpy as np
import pytest

from mjnmpc.errors import ConfigError
from mjnmpc.reference import PathReference, rectangle


def test_constant_speed_along_open_polyline():
    """The reference moves at the given speed and stops at the end of an open path."""
    ref = PathReference(np.array([[0, 0, 0], [0.3, 0, 0], [0.3, 0.4, 0]]), speed=0.1)
    assert ref.period == pytest.approx(7.0)
    np.testing.assert_allclose(ref.position_at(1.5), [0.15, 0, 0])
    np.testing.assert_allclose(ref.position_at(5.0), [0.3, 0.2, 0])
    np.testing.assert_allclose(ref.position_at(100.0), [0.3, 0.4, 0])
    np.testing.assert_allclose(ref.position_at(-1.0), [0, 0, 0])


def test_closed_path_wraps_and_keeps_shape():
    """A closed path returns to its start and vector inputs keep their shape."""
    corners = rectangle([0.6, 0, 0], [0.4, 0.3], "yz")
    ref = PathReference(corners, closed=True, speed=0.05)
    assert ref.length == pytest.approx(1.4)
    t = np.linspace(0, 2 * ref.period, 57)
    p = ref.position_at(t)
    assert p.shape == (57, 3)
    np.testing.assert_allclose(ref.position_at(ref.period), corners[0], atol=1e-12)
    speeds = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    # constant speed except in the samples that cut a corner
    assert np.median(speeds) == pytest.approx(0.05)
    assert np.all(ref.distance_to_path(p) < 1e-12)


def test_segment_times():
    """With a time per segment, each segment takes its own time."""
    ref = PathReference(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]]), segment_times=(1.0, 4.0))
    np.testing.assert_allclose(ref.position_at(0.5), [0.5, 0, 0])
    np.testing.assert_allclose(ref.position_at(3.0), [1, 0.5, 0])


def test_rectangle_corners():
    """The rectangle helper gives four corners of the requested size in the requested plane."""
    c = rectangle([0.5, 0.1, -0.2], [0.4, 0.3], "xz")
    assert c.shape == (4, 3)
    np.testing.assert_allclose(c[:, 1], 0.1)
    np.testing.assert_allclose(np.ptp(c[:, 0]), 0.4)
    np.testing.assert_allclose(np.ptp(c[:, 2]), 0.3)


@pytest.mark.parametrize("kwargs,field", [
    (dict(waypoints=[[0, 0, 0]]), "path.waypoints"),
    (dict(waypoints=[[0, 0, 0], [0, 0, 0]]), "path.waypoints"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=-1), "path.speed"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], segment_times=(1.0, 2.0)), "path.segment_times"),
])
def test_bad_paths_name_the_field(kwargs, field):
    """Bad paths raise a ConfigError naming the field."""
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        PathReference(**kwargs)
