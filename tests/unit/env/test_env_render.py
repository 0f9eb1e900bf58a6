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
    env.action_space.seed(0)  # a fixed action sequence: the test must not depend on chance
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
        # check_env also makes the env in human mode: under Agg that warns, once, by design
        warnings.filterwarnings("ignore", message="render_mode='human' shows nothing")
        env = gym.make("UAVPerception/TrackTrajectory-v0", render_mode="rgb_array")
        check_env(env.unwrapped)
        env.close()


def test_render_fps_is_the_control_rate():
    """One frame per control step: a video of the frames plays in real time."""
    for period in (0.015, 0.03):
        env = gym.make("UAVPerception/Follow-v0", render_mode="rgb_array", control_period=period)
        assert env.metadata["render_fps"] == pytest.approx(1.0 / period)
        env.close()


def test_rgb_array_frame_marks_the_current_positions_in_the_figures_colours():
    from matplotlib.colors import to_rgb

    from uav_perception_env.render import COLORS

    env = gym.make("UAVPerception/FollowObstacles-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(30):
        env.step(env.action_space.sample())
    frame = env.render().astype(int)
    renderer = env.unwrapped._renderer
    ax = renderer._figure().axes[0]
    for body in ("uav", "target", "obstacle"):
        rgb = np.array(to_rgb(COLORS[body])) * 255
        assert np.any(np.all(np.abs(frame - rgb) < 8, axis=-1)), f"no {body} pixels"
    np.testing.assert_allclose(np.array(renderer._artists["uav_now"].get_data_3d()).ravel(), renderer.uav[-1])
    np.testing.assert_allclose(np.array(renderer._artists["target_now"].get_data_3d()).ravel(), renderer.target[-1])
    env.step(env.action_space.sample())
    env.render()
    assert renderer._figure().axes[0] is ax  # incremental: the same axes, its artists moved
    env.close()


def test_human_mode_without_an_interactive_backend_warns_once():
    """Under Agg (tests/conftest.py) human mode cannot show a window: one warning, then silence."""
    env = gym.make("UAVPerception/Follow-v0", render_mode="human")
    with pytest.warns(UserWarning, match="not interactive") as record:
        env.reset(seed=0)
        env.action_space.seed(0)
        for _ in range(5):
            env.step(env.action_space.sample())
    assert sum("not interactive" in str(w.message) for w in record) == 1
    env.close()


def test_human_mode_draws_every_kth_step():
    from uav_perception_env.render import HUMAN_FPS, TrajectoryRenderer

    env = gym.make("UAVPerception/Follow-v0")
    renderer = TrajectoryRenderer(env.unwrapped.camera, 0.015)
    assert renderer.human_every == 4  # 66.7 Hz control rate, at most 20 frames per simulated second
    assert 1.0 / (renderer.human_every * 0.015) <= HUMAN_FPS
    assert TrajectoryRenderer(env.unwrapped.camera, 0.05).human_every == 1
