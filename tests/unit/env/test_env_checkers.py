"""Every registered id passes Gymnasium's and stable-baselines3's env checkers."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import passive_env_checker as passive
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import uav_perception_env
from uav_perception_env import UAVPerceptionEnv

ENV_IDS = sorted(uav_perception_env.ENV_IDS)


def test_every_scenario_has_a_registered_id():
    assert len(ENV_IDS) == 6
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        assert spec.vector_entry_point is not None
        # The env truncates at its scenario's duration itself (see the next test).
        assert spec.max_episode_steps is None


def test_truncation_follows_the_scenario_duration_for_any_control_period():
    env = gym.make("UAVPerception/Follow-v0", control_period=0.005)
    env.reset(seed=0)
    hover = 2.0 * (env.unwrapped.platform.hover_omega - 16.0) / 94.0 - 1.0
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(hover.astype(np.float32))
        assert not terminated
        steps += 1
    assert steps == 1600  # 8 s at 0.005 s
    assert info["time"] == pytest.approx(8.0)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env_warnings_as_errors(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # check_env also makes the env in human mode: under Agg that warns, once, by design
        warnings.filterwarnings("ignore", message="render_mode='human' shows nothing")
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, UAVPerceptionEnv)
        gym_check_env(env.unwrapped)
        env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_stable_baselines3_check_env(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id)
        sb3_check_env(env, warn=True)
        env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_passive_env_checker_through_make(env_id):
    """The passive checks on the spaces, reset and a few steps, with warnings as errors."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id)  # gym.make adds the PassiveEnvChecker wrapper too
        passive.check_action_space(env.action_space)
        passive.check_observation_space(env.observation_space)
        obs, info = passive.env_reset_passive_checker(env, seed=1)
        assert env.observation_space.contains(obs)
        assert isinstance(info, dict)
        env.action_space.seed(1)
        for _ in range(5):
            obs, reward, terminated, truncated, info = passive.env_step_passive_checker(env, env.action_space.sample())
            assert env.observation_space.contains(obs)
            assert np.isfinite(reward)
            if terminated or truncated:
                break
        env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_match_the_platform(env_id):
    env = gym.make(env_id)
    platform = env.unwrapped.platform
    assert env.action_space.shape == (platform.num_rotors,)
    assert env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)
    layout = env.unwrapped.observation_layout
    assert env.observation_space.shape == (layout.size,)
    assert env.observation_space.dtype == np.float32
    env.close()


@pytest.mark.parametrize("platform", ["quad_x", "quad_plus", "hexa", "tilted_hexa"])
def test_platform_kwarg_selects_the_preset(platform):
    env = gym.make("UAVPerception/Follow-v0", platform=platform)
    assert env.unwrapped.platform.name == platform
    k = env.unwrapped.platform.num_rotors
    assert env.action_space.shape == (k,)
    obs, _ = env.reset(seed=0)
    assert env.unwrapped.observation_layout.unpack(obs)["rotor_rates"].shape == (k,)
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    env.close()
