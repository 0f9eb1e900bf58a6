"""Rotor-level actions: the motor's rate and acceleration limits, clipping, and bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from envtest_utils import hover_action

from uav_perception_env import Realism, UAVPerceptionEnv

PERIOD = 0.015
MAX_STEP_HZ = 180.0 * PERIOD  # 2.7 Hz per control step at |Omega_dot| <= 180 Hz/s


def rotor_rates(env) -> np.ndarray:
    return np.sqrt(env.unwrapped.state[13:])


@pytest.mark.parametrize("command", [1.0, -1.0])
def test_full_scale_rate_step_is_limited_to_180_hz_per_second(command):
    env = gym.make("UAVPerception/Follow-v0")
    env.reset(seed=0)
    before = rotor_rates(env)
    _, _, _, _, info = env.step(np.full(4, command, dtype=np.float32))
    change = rotor_rates(env) - before
    assert np.all(np.abs(change) <= MAX_STEP_HZ + 1e-9)
    assert np.all(np.abs(change) >= 0.95 * MAX_STEP_HZ)  # the limit, not something far slower
    assert np.all(np.sign(change) == command)
    assert info["saturations"]["rotor_acceleration"] == 4
    assert info["saturations"]["action_clipped"] == 0


@pytest.mark.parametrize("command", [1.0, -1.0])
def test_rotor_acceleration_stays_in_bounds_throughout_the_period(command):
    """gamma ramps linearly over a period, so Omega_dot = gamma_dot / (2 Omega) is checked at both ends."""
    env = gym.make("UAVPerception/Follow-v0")
    env.reset(seed=0)
    gamma_before = env.unwrapped.state[13:]
    env.step(np.full(4, command, dtype=np.float32))
    gamma_after = env.unwrapped.state[13:]
    gamma_dot = (gamma_after - gamma_before) / PERIOD
    for gamma in (gamma_before, gamma_after):
        omega_dot = gamma_dot / (2.0 * np.sqrt(gamma))
        assert np.all(np.abs(omega_dot) <= 180.0 + 1e-9)


def test_rate_command_inside_the_limits_is_reached_in_one_step():
    env = gym.make("UAVPerception/Follow-v0")
    env.reset(seed=0)
    quad = env.unwrapped.platform
    target = quad.hover_omega + np.array([1.0, -2.0, 0.5, 2.5])
    action = 2.0 * (target - quad.omega_min) / (quad.omega_max - quad.omega_min) - 1.0
    _, _, _, _, info = env.step(action)
    np.testing.assert_allclose(rotor_rates(env), target, rtol=1e-12)
    assert info["saturations"] == {"action_clipped": 0, "rotor_rate": 0, "rotor_acceleration": 0}


def test_repeated_full_scale_steps_reach_the_rate_bounds():
    env = UAVPerceptionEnv(scenario="follow_obstacles")
    env.reset(seed=0)
    for _ in range(25):  # (110 - 65.5) / 2.7 = 16.5 steps to the top
        env.step(np.ones(4))
    np.testing.assert_allclose(rotor_rates(env), 110.0, rtol=1e-12)
    _, _, _, _, info = env.step(np.ones(4))
    assert info["saturations"]["rotor_acceleration"] == 0  # already there: nothing to limit


def test_acceleration_mode_zero_holds_the_rates():
    env = gym.make("UAVPerception/Follow-v0", action_mode="acceleration")
    env.reset(seed=0)
    start = env.unwrapped.state[13:].copy()
    layout = env.unwrapped.observation_layout
    for _ in range(50):
        obs, _, _, _, info = env.step(np.zeros(4, dtype=np.float32))
        np.testing.assert_array_equal(env.unwrapped.state[13:], start)
        assert info["saturations"] == {"action_clipped": 0, "rotor_rate": 0, "rotor_acceleration": 0}
        assert info["reward_terms"]["control_effort"] == 0.0
    np.testing.assert_allclose(layout.unpack(obs)["rotor_rates"], env.unwrapped.platform.hover_omega, rtol=1e-6)


def test_acceleration_mode_maps_the_action_to_omega_dot():
    """a = 0.5 commands Omega_dot = 90 Hz/s at the start of the period: gamma_dot = 2 Omega Omega_dot."""
    env = gym.make("UAVPerception/Follow-v0", action_mode="acceleration")
    env.reset(seed=0)
    gamma = env.unwrapped.state[13:].copy()
    action = np.array([0.5, -0.5, 0.25, 0.0], dtype=np.float32)
    env.step(action)
    omega_dot = action.astype(np.float64) * 180.0  # the bounds are symmetric, +-180 Hz/s
    expected = gamma + 2.0 * np.sqrt(gamma) * omega_dot * PERIOD
    np.testing.assert_allclose(env.unwrapped.state[13:], expected, rtol=1e-12)


def test_acceleration_mode_counts_the_rate_bound():
    env = UAVPerceptionEnv(scenario="follow_obstacles", action_mode="acceleration")
    env.reset(seed=0)
    saturated = []
    for _ in range(25):
        _, _, _, _, info = env.step(np.ones(4))
        saturated.append(info["saturations"]["rotor_rate"])
        assert np.all(rotor_rates(env) <= 110.0 + 1e-9)
    np.testing.assert_allclose(rotor_rates(env), 110.0, rtol=1e-12)
    assert saturated[0] == 0 and saturated[-1] == 4


def test_acceleration_mode_holds_the_deceleration_bound_to_the_end_of_the_period():
    """a = -1 at 20 Hz: with gamma_dot = 2 Omega_0 (-180) held, Omega_dot = gamma_dot / (2 Omega) would reach
    -210.7 Hz/s by the end of the 0.015 s period. The bound holds at the end instead, and is counted."""
    env = UAVPerceptionEnv(action_mode="acceleration")
    env.reset(seed=0)
    env._world.state[0, 13:] = 20.0**2
    _, _, _, _, info = env.step(-np.ones(4))
    gamma_end = env.state[13:]
    gamma_dot = (gamma_end - 20.0**2) / PERIOD
    np.testing.assert_allclose(gamma_dot / (2.0 * np.sqrt(gamma_end)), -180.0, rtol=1e-9)
    assert np.all(np.sqrt(gamma_end) > env.platform.omega_min)  # the rate bound plays no part
    assert info["saturations"] == {"action_clipped": 0, "rotor_rate": 0, "rotor_acceleration": 4}


@pytest.mark.parametrize("mode", ["rate", "acceleration"])
def test_rotor_acceleration_bound_holds_at_both_ends_of_every_period(mode):
    """Random actions in either mode: |Omega_dot| <= 180 Hz/s at the start and at the end of each period
    (Omega_dot is monotonic in between, gamma_dot being constant), and the rotors at the bound are counted."""
    env = UAVPerceptionEnv(action_mode=mode)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    limited_steps = 0
    for _ in range(120):
        gamma_start = env.state[13:]
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 4))
        gamma_end = env.state[13:]
        gamma_dot = (gamma_end - gamma_start) / PERIOD
        peak = np.maximum(np.abs(gamma_dot / (2.0 * np.sqrt(gamma_start))),
                          np.abs(gamma_dot / (2.0 * np.sqrt(gamma_end))))
        assert np.all(peak <= 180.0 * (1.0 + 1e-9))
        at_bound = int(np.isclose(peak, 180.0, rtol=1e-9).sum())
        counted = info["saturations"]["rotor_acceleration"]
        # a rotor limited in acceleration and then by the rate bound ends below 180 Hz/s, still counted
        assert at_bound <= counted <= at_bound + info["saturations"]["rotor_rate"]
        limited_steps += int(counted > 0)
        if terminated or truncated:
            env.reset()
    assert limited_steps >= 5  # the bound was exercised


def test_robustness_episode_starts_at_the_perturbed_plants_hover():
    """Under model mismatch the rotors start at the sampled plant's hover rate: no net force or torque, so
    without wind the vehicle stays at rest with the rates held (it used to start with up to -22 %..+29 %
    of its weight in net thrust)."""
    windless = Realism(mass_scale=(0.85, 1.15), inertia_scale=(0.8, 1.2), thrust_scale=(0.9, 1.1))
    env = UAVPerceptionEnv(scenario="follow_random", realism=windless, action_mode="acceleration")
    masses = set()
    for seed in range(4):
        _, info = env.reset(seed=seed)
        plant = info["plant"]
        masses.add(plant.mass)
        np.testing.assert_allclose(rotor_rates(env), plant.hover_omega, rtol=1e-12)
        wrench = plant.allocation_matrix @ env.state[13:] - np.array([0.0, 0.0, plant.mass * plant.gravity, 0, 0, 0])
        np.testing.assert_allclose(wrench, 0.0, atol=1e-9)
        for _ in range(20):
            env.step(np.zeros(4))
        np.testing.assert_allclose(env.state[7:13], 0.0, atol=1e-9)  # velocity and body rates
    assert len(masses) == 4 and env.platform.mass not in masses  # really perturbed


@pytest.mark.parametrize("scale", [1.5, 7.0])
def test_out_of_range_actions_are_clipped_and_counted(scale):
    clipped_env = gym.make("UAVPerception/Follow-v0")
    reference_env = gym.make("UAVPerception/Follow-v0")
    clipped_env.reset(seed=0)
    reference_env.reset(seed=0)
    action = np.array([scale, -scale, 0.3, scale])
    obs, reward, _, _, info = clipped_env.unwrapped.step(action)
    ref_obs, ref_reward, _, _, ref_info = reference_env.unwrapped.step(np.clip(action, -1, 1))
    np.testing.assert_array_equal(obs, ref_obs)
    assert reward == ref_reward
    assert info["saturations"]["action_clipped"] == 3
    assert ref_info["saturations"]["action_clipped"] == 0


def test_hover_action_reports_no_saturation():
    env = UAVPerceptionEnv()
    env.reset(seed=0)
    _, _, _, _, info = env.step(hover_action(env.platform))
    assert info["saturations"] == {"action_clipped": 0, "rotor_rate": 0, "rotor_acceleration": 0}


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.zeros(3), r"action must have shape \(4,\)"),
        (np.zeros((1, 4)), r"action must have shape \(4,\)"),
        (np.zeros(6), r"action must have shape \(4,\)"),
        (np.array([0.0, np.nan, 0.0, 0.0]), "action must be finite"),
        (np.array([0.0, 0.0, np.inf, 0.0]), "action must be finite"),
        (np.array([-np.inf, 0.0, 0.0, 0.0]), "action must be finite"),
    ],
)
def test_bad_actions_raise_a_clear_value_error(action, match):
    env = gym.make("UAVPerception/Follow-v0")
    env.reset(seed=0)
    state = env.unwrapped.state
    with pytest.raises(ValueError, match=match):
        env.unwrapped.step(action)
    np.testing.assert_array_equal(env.unwrapped.state, state)  # nothing was stepped


def test_step_before_reset_is_an_error():
    env = UAVPerceptionEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))
