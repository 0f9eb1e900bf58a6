"""Seeding: same seed, same rollout (bit for bit); other seed, other episode; pickle round trip."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env

ENV_IDS = sorted(uav_perception_env.ENV_IDS)
RANDOM_IDS = [env_id for env_id in ENV_IDS if "Random" in env_id]


def rollout(env_id: str, seed: int, num_steps: int = 100, action_seed: int = 123):
    """Observations, rewards, flags and info metrics of a random-action rollout, and its reset count.

    Random rotor commands crash the vehicle within a few dozen steps, so the rollout spans
    several episodes (the draws of the later resets are covered too).
    """
    env = gym.make(env_id)
    actions = np.random.default_rng(action_seed).uniform(-1, 1, (num_steps, env.action_space.shape[0]))
    obs, info = env.reset(seed=seed)
    record = [obs, info["target_distance"], info["plant"].mass, info["plant"].inertia,
              info["scenario"].start_position]
    resets = 0
    for a in actions.astype(np.float32):
        obs, reward, terminated, truncated, info = env.step(a)
        record += [obs, reward, terminated, truncated, info["target_distance"], info["cos_beta_tgt"],
                   tuple(info["reward_terms"].values()), env.unwrapped.state]
        if terminated or truncated:
            obs, info = env.reset()
            resets += 1
            record += [obs, info["plant"].mass]
    env.close()
    return record, resets


def assert_identical(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_rollouts_are_bit_identical(env_id):
    first, resets = rollout(env_id, seed=7)
    second, _ = rollout(env_id, seed=7)
    assert resets >= 1
    assert_identical(first, second)


@pytest.mark.parametrize("env_id", RANDOM_IDS)
def test_different_seeds_differ_on_random_ids(env_id):
    env = gym.make(env_id)
    obs_a, info_a = env.reset(seed=1)
    obs_b, info_b = env.reset(seed=2)
    assert not np.array_equal(obs_a, obs_b)
    assert info_a["scenario"].start_position != info_b["scenario"].start_position
    # the realism draws mass, inertia and thrust per episode (robustness preset on the Random ids)
    assert info_a["plant"].mass != info_b["plant"].mass
    assert info_a["plant"].thrust_coefficient != info_b["plant"].thrust_coefficient
    env.close()


@pytest.mark.parametrize("env_id", RANDOM_IDS)
def test_random_ids_perturb_the_plant_within_the_robustness_ranges(env_id):
    env = gym.make(env_id)
    nominal = env.unwrapped.platform
    realism = uav_perception_env.ROBUSTNESS
    masses = []
    for seed in range(8):
        _, info = env.reset(seed=seed)
        plant = info["plant"]
        masses.append(plant.mass)
        assert realism.mass_scale[0] <= plant.mass / nominal.mass <= realism.mass_scale[1]
        c_f_ratio = plant.thrust_coefficient / nominal.thrust_coefficient
        assert realism.thrust_scale[0] <= c_f_ratio <= realism.thrust_scale[1]
    assert len(set(masses)) == 8
    env.close()


@pytest.mark.parametrize("env_id", ["UAVPerception/Follow-v0", "UAVPerception/FollowObstacles-v0",
                                    "UAVPerception/TrackTrajectory-v0"])
def test_thesis_ids_are_not_randomized(env_id):
    env = gym.make(env_id)
    obs_a, info_a = env.reset(seed=1)
    obs_b, info_b = env.reset(seed=2)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert info_a["plant"] is env.unwrapped.platform
    env.close()


def test_reset_without_seed_continues_the_generator():
    """reset() after reset(seed=s) draws the next episode from the same stream."""
    env_id = "UAVPerception/FollowObstaclesRandom-v0"
    env = gym.make(env_id)
    env.reset(seed=11)
    second = env.reset()[0]
    env.reset(seed=11)
    np.testing.assert_array_equal(env.reset()[0], second)
    env.close()


@pytest.mark.parametrize("env_id", ["UAVPerception/FollowObstaclesRandom-v0", "UAVPerception/TrackTrajectory-v0"])
def test_pickle_round_trip_mid_episode(env_id):
    env = gym.make(env_id)
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    k = env.action_space.shape[0]
    for _ in range(10):
        env.step(rng.uniform(-0.2, 0.2, k).astype(np.float32))
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(clone.unwrapped.state, env.unwrapped.state)
    for _ in range(30):
        a = rng.uniform(-0.2, 0.2, k).astype(np.float32)
        out_a = env.step(a)
        out_b = clone.step(a)
        for x, y in zip(out_a[:4], out_b[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        assert out_a[4]["reward_terms"] == out_b[4]["reward_terms"]
        if out_a[2] or out_a[3]:
            break
    np.testing.assert_array_equal(clone.unwrapped.state, env.unwrapped.state)
    # the next episode is drawn from the pickled generator too
    np.testing.assert_array_equal(env.reset()[0], clone.reset()[0])
    env.close()
    clone.close()
