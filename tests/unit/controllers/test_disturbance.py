"""The disturbance observer: zero for a plant equal to the model, the mismatch's acceleration otherwise."""

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401
from controllers.disturbance import DisturbanceObserver, ModelErrorObserver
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


def test_model_error_splits_a_thrust_factor_from_the_wind():
    """Heavier plant and wind under the hover command: theta = m_nom / m - 1, d_v = the wind's acceleration."""
    env = gym.make("UAVPerception/Follow-v0", realism={"mass_scale": (1.15, 1.15), "wind_force": 1.0})
    u = env.unwrapped
    policy, observer = HoverPolicy.from_env(env), ModelErrorObserver(u.platform, u.observation_layout, 0.015)
    obs, _ = env.reset(seed=3)
    action, _ = policy.predict(obs)
    observer.reset(obs)
    for _ in range(150):
        obs, *_ = env.step(action)
        estimate = observer.update(obs)
    force = u._world.wind[0, 0]  # mean force of world 0 [N]
    np.testing.assert_allclose(estimate[0], 1 / 1.15 - 1, atol=2e-3)
    np.testing.assert_allclose(estimate[1:3], force[:2] / (1.15 * u.platform.mass), atol=3e-3)
    np.testing.assert_allclose(estimate[3], 0.0, atol=1e-6)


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


def _tracking_errors(disturbance_observer: bool, realism: dict, steps: int = 300):
    """TrackTrajectory-v0 on a perturbed plant: the NMPC's tracking error per step, and the policy."""
    from controllers import NMPCConfig, NMPCPolicy

    env = gym.make("UAVPerception/TrackTrajectory-v0", realism=realism)
    policy = NMPCPolicy.from_env(env, NMPCConfig(disturbance_observer=disturbance_observer))
    obs, info = env.reset(seed=0)
    policy.reset(info)
    errors = []
    for _ in range(steps):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        assert not terminated
        errors.append(info["tracking_error"])
    return np.array(errors), policy


@pytest.mark.parametrize(("realism", "theta"), [({"mass_scale": (1.15, 1.15)}, 1 / 1.15 - 1),
                                                ({"thrust_scale": (1.1, 1.1)}, 0.1)])
def test_offset_free_nmpc_removes_the_tracking_offset_of_a_mismatched_plant(realism, theta):
    """The nominal NMPC sags under a heavier (or stronger) plant; with the thrust factor estimated
    (theta = m_nom / m - 1 or c_f / c_f,nom - 1) in its model it tracks the reference closely."""
    nominal, _ = _tracking_errors(False, realism)
    offset_free, policy = _tracking_errors(True, realism)
    np.testing.assert_allclose(policy.last_info["model_error"][0], theta, atol=0.01)
    np.testing.assert_allclose(policy.last_info["model_error"][1:4], 0.0, atol=0.02)
    assert nominal[100:].mean() > 0.1
    assert offset_free[100:].mean() < 0.3 * nominal[100:].mean()


def test_model_error_observer_is_zero_on_the_nominal_plant():
    _, policy = _tracking_errors(True, {}, steps=100)
    np.testing.assert_allclose(policy.last_info["model_error"], 0.0, atol=1e-4)  # trapezoidal-rule error


def test_nominal_nmpc_does_not_read_the_model_error_parameters():
    """disturbance_observer off: the OCP's model ignores the model-error slots (the thesis's model)."""
    import casadi as ca

    from controllers import OCPOptions, PerceptionOCP
    from uav_perception_env.camera import Camera
    from uav_perception_env.presets import get_platform

    ocp = PerceptionOCP(get_platform("quad_x"), Camera(), OCPOptions())
    assert not ca.depends_on(ocp.x_next, ocp.p[ocp.params.model_error])
    ocp = PerceptionOCP(get_platform("quad_x"), Camera(), OCPOptions(model_error=True))
    assert ca.depends_on(ocp.x_next, ocp.p[ocp.params.model_error])
