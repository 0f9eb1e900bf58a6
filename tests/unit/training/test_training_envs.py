"""make_env, the hover band and the SB3 batch VecEnv (equal to single envs, same-step autoreset)."""

import gymnasium as gym
import numpy as np
import pytest

from training.envs import BatchVecEnv, HoverActionMap, HoverActionWrapper, make_env
from uav_perception_env import kernels as K
from uav_perception_env.presets import get_platform


@pytest.mark.parametrize("platform", ["quad_x", "tilted_hexa"])
def test_hover_map_centres_on_hover(platform):
    p = get_platform(platform)
    m = HoverActionMap(p, 0.3)
    zero = m(np.zeros(p.num_rotors))
    omega = p.omega_min + (zero + 1) / 2 * (p.omega_max - p.omega_min)
    np.testing.assert_allclose(omega, p.hover_omega, rtol=1e-12)
    np.testing.assert_allclose(m(np.ones(p.num_rotors)) - zero, 0.3)
    np.testing.assert_allclose(m.inverse(m(np.full(p.num_rotors, 0.5))), 0.5)
    assert np.all(m(np.full(p.num_rotors, 1e3)) == 1.0)


def test_zero_action_hovers_in_place():
    env = make_env("UAVPerception/Follow-v0", hover_band=0.3)
    assert isinstance(env, HoverActionWrapper)
    obs, _ = env.reset(seed=0)
    p0 = obs[:3].copy()
    for _ in range(200):
        obs, _, terminated, truncated, _ = env.step(np.zeros(4, np.float32))
        assert not terminated
    assert np.linalg.norm(obs[:3] - p0) < 1e-6


def test_bad_env_id_is_a_value_error():
    with pytest.raises(ValueError, match="env_id must be a registered id"):
        make_env("UAVPerception/Nope-v0")


def test_batch_vec_env_equals_single_envs_across_autoreset():
    env_id, n, limit = "UAVPerception/FollowObstaclesRandom-v0", 3, 7
    venv = BatchVecEnv(env_id, n, max_episode_steps=limit)
    venv.seed(5)
    obs = venv.reset()
    singles = [gym.make(env_id, max_episode_steps=limit) for _ in range(n)]
    single_obs = [e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(2 * limit + 3):
        actions = rng.uniform(-0.1, 0.2, (n, 4)).astype(np.float32)
        obs, rewards, dones, infos = venv.step(actions)
        for i, e in enumerate(singles):
            o, r, term, trunc, _ = e.step(actions[i])
            assert rewards[i] == pytest.approx(r, abs=1e-5)
            assert dones[i] == (term or trunc)
            if term or trunc:
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o)
                assert infos[i]["TimeLimit.truncated"] == (trunc and not term)
                o, _ = e.reset()
                resets += 1
            np.testing.assert_array_equal(obs[i], o)
    assert resets >= 2 * n  # every world went through at least two autoresets


def test_constraint_penalty_only_lowers_rewards_beyond_the_bounds():
    plain = BatchVecEnv("UAVPerception/Follow-v0", 2, seed=0)
    shaped = BatchVecEnv("UAVPerception/Follow-v0", 2, seed=0, constraint_penalty=2.0)
    plain.seed(0)
    shaped.seed(0)
    plain.reset()
    shaped.reset()
    hover = HoverActionMap(plain.platform, 0.3)(np.zeros((2, 4)))
    _, r0, _, _ = plain.step(hover)
    _, r1, _, _ = shaped.step(hover)
    np.testing.assert_array_equal(r0, r1)  # hovering is inside every bound
    roll = hover + np.array([[0.05, -0.05, -0.05, 0.05]] * 2)  # a roll torque: body rate grows past 1 rad/s
    exceeded = 0
    for _ in range(30):
        _, r0, d0, _ = plain.step(roll)
        _, r1, _, _ = shaped.step(roll)
        if d0.any():
            break
        excess = np.maximum(plain._world.metrics[K.M_BODY_RATE] / plain.platform.max_body_rate - 1.0, 0.0)
        np.testing.assert_allclose(r0 - r1, 2.0 * excess, rtol=1e-4, atol=1e-5)
        exceeded += int(np.all(excess > 0))
    assert exceeded > 0
    with pytest.raises(ValueError, match="constraint_penalty must be >= 0"):
        from training.config import EnvConfig

        EnvConfig(constraint_penalty=-1.0)
