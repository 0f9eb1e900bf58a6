"""The geometric baseline: hovers, follows, keeps the target in view, on every platform."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from controllers.baselines import GeometricBaseline, GeometricGains
from uav_perception_env import get_scenario, static


def _rollout(env, policy, seed=0):
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    infos, positions = [], []
    while True:
        action, _ = policy.predict(obs)
        assert action.shape == env.action_space.shape and env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        infos.append(info)
        positions.append(obs[:3].copy())
        if terminated or truncated:
            return infos, np.array(positions), terminated


@pytest.mark.parametrize("platform", ["quad_x", "quad_plus", "hexa", "tilted_hexa"])
@pytest.mark.parametrize("action_mode", ["rate", "acceleration"])
def test_hovers_in_place_facing_a_static_target(platform, action_mode):
    scenario = dataclasses.replace(get_scenario("follow"), target=static([1.0, 0.0, 1.0]), duration=4.0)
    env = gym.make("UAVPerception/Follow-v0", scenario=scenario, platform=platform, action_mode=action_mode)
    infos, positions, terminated = _rollout(env, GeometricBaseline.from_env(env))
    assert not terminated
    # It starts 1 m from the target, which is d_target: it should stay where it is.
    assert np.max(np.linalg.norm(positions - [0.0, 0.0, 1.0], axis=1)) < 0.05
    assert all(i["target_in_fov"] for i in infos)


@pytest.mark.parametrize("platform", ["quad_x", "tilted_hexa"])
def test_follows_the_thesis_target(platform):
    env = gym.make("UAVPerception/Follow-v0", platform=platform)
    infos, _, terminated = _rollout(env, GeometricBaseline.from_env(env))
    assert not terminated
    assert np.mean([i["target_in_fov"] for i in infos]) > 0.85
    assert abs(infos[-1]["target_distance"] - 1.0) < 0.1  # settled at d_target once the target stops


def test_avoids_obstacles_and_survives_mismatch():
    env = gym.make("UAVPerception/FollowObstaclesRandom-v0")
    policy = GeometricBaseline.from_env(env)
    for seed in range(3):
        infos, _, terminated = _rollout(env, policy, seed)
        assert not terminated, infos[-1]["termination_reason"]
        assert min(i["min_obstacle_distance"] for i in infos) > 0.5


def test_gains_are_validated():
    with pytest.raises(ValueError, match="GeometricGains.kp"):
        GeometricGains(kp=(-1.0, 1.0))
    with pytest.raises(ValueError, match="GeometricGains.k_attitude"):
        GeometricGains(k_attitude=(1.0, 0.0, 1.0))
