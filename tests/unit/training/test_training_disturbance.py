"""The disturbance observer: zero for a plant equal to the model, the mismatch's acceleration otherwise."""

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401
from training.disturbance import DisturbanceObserver
from training.residual import HoverPolicy, ResidualObservation, ResidualWrapper


def hover_estimates(realism: dict, steps: int = 150, seed: int = 0):
    """Disturbance estimates while the nominal hover command is held (rotors at the nominal hover rate)."""
    env = gym.make("UAVPerception/Follow-v0", realism=realism)
    policy, compose = HoverPolicy.from_env(env), ResidualObservation(env, disturbance=True)
    obs, _ = env.reset(seed=seed)
    action, _ = policy.predict(obs)
    out = [compose(obs, action, first=True)[-6:]]
    for _ in range(steps):
        obs, *_ = env.step(action)
        out.append(compose(obs, action, first=False)[-6:])
    return env, np.array(out)


def test_estimate_is_zero_when_the_plant_is_the_model():
    _, d = hover_estimates({})
    np.testing.assert_allclose(d, 0.0, atol=1e-6)


@pytest.mark.parametrize(("realism", "factor"), [({"mass_scale": (1.15, 1.15)}, 1 / 1.15),
                                                 ({"thrust_scale": (0.9, 0.9)}, 0.9)])
def test_estimate_is_the_missing_vertical_acceleration(realism, factor):
    """Hover thrust m_nom g on a plant with mass m or thrust factor c: a_z = g (factor - 1)."""
    env, d = hover_estimates(realism)
    g = env.unwrapped.platform.gravity
    np.testing.assert_allclose(d[-1, 2], g * (factor - 1.0), rtol=0.02)
    np.testing.assert_allclose(d[-1, [0, 1, 3, 4, 5]], 0.0, atol=1e-6)
    assert abs(d[5, 2]) < abs(d[-1, 2])  # the low-pass converges from zero


def test_estimate_sees_a_constant_wind_force():
    env, d = hover_estimates({"wind_force": 1.0}, seed=3)
    force = env.unwrapped._world.wind[0, 0]  # mean force of world 0 [N]
    assert np.linalg.norm(force[:2]) > 0.05
    np.testing.assert_allclose(d[-1, :3], force / env.unwrapped.platform.mass, atol=2e-3)


def test_estimate_noise_under_observation_noise_is_small():
    """The robustness preset's 0.02 m/s velocity noise: the filtered estimate's std is ~0.08 m/s^2."""
    _, d = hover_estimates({"velocity_noise": 0.02, "position_noise": 0.01}, steps=400)
    assert 0.02 < np.std(d[100:, :3]) < 0.15


def test_wrapper_appends_the_estimate_and_zero_correction_is_the_base_action():
    env = gym.make("UAVPerception/FollowRandom-v0")
    wrapped = ResidualWrapper(env, HoverPolicy.from_env(env), scale=0.1, disturbance=True)
    k, n = env.action_space.shape[0], env.observation_space.shape[0]
    obs, info = wrapped.reset(seed=4)
    assert obs.shape == wrapped.observation_space.shape == (n + k + 6,)
    np.testing.assert_array_equal(obs[-6:], 0.0)
    obs, *_, info = wrapped.step(np.zeros(k, np.float32))
    np.testing.assert_array_equal(info["residual_action"], info["base_action"])
    assert np.all(np.isfinite(obs[-6:])) and np.any(obs[-6:] != 0.0)  # perturbed plant: nonzero residual


def test_bad_time_constant_is_rejected():
    env = gym.make("UAVPerception/Follow-v0")
    u = env.unwrapped
    with pytest.raises(ValueError, match="time_constant"):
        DisturbanceObserver(u.platform, u.observation_layout, 0.015, time_constant=0.0)
