"""The multirotor-flight motion model: another UAV that really flies its path (eq. 4.6-4.7)."""

from __future__ import annotations

import numpy as np
import pytest

from uav_perception_env import ConfigError, multirotor_flight, waypoints
from uav_perception_env.presets import get_platform


@pytest.mark.parametrize("platform", ["quad_x", "tilted_hexa"])
def test_flight_follows_path_and_ends_at_rest(platform):
    path = waypoints([[2.0, 2.0, 0.0], [3.0, 2.5, 0.5], [2.0, 2.0, 0.0]], [0.0, 4.0, 8.0])
    flight = multirotor_flight(get_platform(platform), path, 12.0)
    times = np.linspace(0.0, 9.0, 91)
    error = np.linalg.norm(flight.state(times)[0] - path.state(times)[0], axis=1)
    assert error.max() < 0.05
    assert np.linalg.norm(flight.positions[-1] - [2.0, 2.0, 0.0]) < 0.01
    assert np.linalg.norm(flight.velocities[-1]) < 0.02


def test_flight_lags_an_aggressive_path_unlike_the_kinematic_curve():
    """A 3 m jump in 1 s: the real vehicle cannot follow exactly (tilt takes time)."""
    path = waypoints([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]], [0.0, 1.0])
    flight = multirotor_flight(get_platform("quad_x"), path, 3.0)
    mid = flight.state(0.5)[0]
    assert abs(mid[0] - path.state(0.5)[0][0]) > 0.05


def test_knot_interval_must_be_a_multiple_of_dt():
    path = waypoints([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], [0.0, 1.0])
    with pytest.raises(ConfigError, match="knot_interval"):
        multirotor_flight(get_platform("quad_x"), path, 1.0, dt=0.003, knot_interval=0.1)
