"""Horizon parameters from observations: constant velocity, known paths, reference preview."""

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401
from controllers.ocp import ParameterLayout
from controllers.prediction import PARKED_DISTANCE, horizon_parameters, unpack


@pytest.fixture(scope="module")
def obstacle_obs():
    env = gym.make("UAVPerception/FollowObstacles-v0")
    obs, info = env.reset(seed=0)
    for _ in range(10):
        obs, *_ = env.step(np.zeros(4, dtype=np.float32))
    yield env.unwrapped, obs, info["scenario"]
    env.close()


def test_constant_velocity_equals_known_path_for_constant_velocity_obstacles(obstacle_obs):
    env, obs, scenario = obstacle_obs
    lay = ParameterLayout(3)
    fields = unpack(env.observation_layout, obs)
    kw = dict(d_target=scenario.d_target, d_min=scenario.d_min, scenario=scenario)
    cv = horizon_parameters(fields, lay, 50, 0.015, prediction="constant_velocity", **kw)
    known = horizon_parameters(fields, lay, 50, 0.015, prediction="known", **kw)
    # obstacles of this scenario move at constant velocity: both predictions agree (float32 observation)
    np.testing.assert_allclose(cv[:, lay.obstacles][:, :6], known[:, lay.obstacles][:, :6], atol=1e-4)
    # the third slot is empty: parked far away
    assert np.all(np.linalg.norm(cv[:, lay.obstacles][:, 6:9] - fields["position"], axis=1) > PARKED_DISTANCE)
    # the target accelerates along its waypoints: the known path differs from the extrapolation later on
    assert np.linalg.norm(cv[-1, lay.target_position] - known[-1, lay.target_position]) > 1e-3
    assert np.all(cv[:, lay.d_min] == scenario.d_min)


def test_reference_from_preview_without_scenario():
    env = gym.make("UAVPerception/TrackTrajectory-v0")
    obs, info = env.reset(seed=0)
    for _ in range(100):
        obs, *_ = env.step(np.zeros(4, dtype=np.float32))
    base = env.unwrapped
    lay = ParameterLayout(base.observation_layout.max_obstacles)
    fields = unpack(base.observation_layout, obs)
    scen = info["scenario"]
    from_preview = horizon_parameters(fields, lay, 33, 0.015, d_target=1.5, d_min=1.0, scenario=None)
    exact = horizon_parameters(fields, lay, 33, 0.015, d_target=1.5, d_min=1.0, scenario=scen)
    # within the 0.5 s preview the interpolation of the previewed points is close to the path
    err = np.abs(from_preview[:, lay.reference_position] - exact[:, lay.reference_position]).max()
    assert err < 0.02
    env.close()


def test_known_prediction_needs_a_scenario(obstacle_obs):
    env, obs, _ = obstacle_obs
    with pytest.raises(ValueError, match="scenario"):
        horizon_parameters(unpack(env.observation_layout, obs), ParameterLayout(2), 5, 0.015, d_target=1.5,
                           d_min=1.0, prediction="known", scenario=None)
    with pytest.raises(ValueError, match="prediction"):
        horizon_parameters(unpack(env.observation_layout, obs), ParameterLayout(2), 5, 0.015, d_target=1.5,
                           d_min=1.0, prediction="psychic")
