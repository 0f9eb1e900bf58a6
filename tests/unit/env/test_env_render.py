"""Rendering: rgb_array frames (Agg backend, set in tests/conftest.py)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest


@pytest.mark.parametrize("env_id", ["UAVPerception/FollowObstacles-v0", "UAVPerception/TrackTrajectory-v0"])
def test_rgb_array_render_returns_an_image(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(5):
        env.step(env.action_space.sample())
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] > 100 and frame.shape[1] > 100
    assert frame.std() > 0  # something was drawn
    # the trajectory grows: a later frame differs from this one
    for _ in range(20):
        env.step(env.action_space.sample())
    assert not np.array_equal(env.render(), frame)
    env.close()


def test_render_without_a_mode_warns_and_returns_none():
    env = gym.make("UAVPerception/Follow-v0").unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_check_env_with_rgb_array_rendering():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("UAVPerception/TrackTrajectory-v0", render_mode="rgb_array")
        check_env(env.unwrapped)
        env.close()
