"""The batched vector env equals n single envs (seeded seed + i) step for step, autoresets included."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from envtest_utils import assert_info_equal, hover_action, unstack_info

import uav_perception_env
from uav_perception_env import UAVPerceptionVectorEnv, get_scenario, simulator, static
from uav_perception_env.lane_integrator import LANES

ENV_IDS = sorted(uav_perception_env.ENV_IDS)


def make_vec(env_id: str, num_envs: int, **kwargs):
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def compare_with_single_envs(env_id: str, num_envs: int, num_steps: int, seed: int = 3, **kwargs) -> dict:
    """Step a vector env and ``num_envs`` single envs with the same actions; assert equality.

    Returns counts of the episode ends seen, so callers can check the autoreset was exercised.
    """
    vec = make_vec(env_id, num_envs, **kwargs)
    singles = [gym.make(env_id, **kwargs) for _ in range(num_envs)]
    assert isinstance(vec.unwrapped, UAVPerceptionVectorEnv)
    obs, info = vec.reset(seed=seed)
    assert obs.dtype == np.float32 and obs.shape == (num_envs,) + vec.single_observation_space.shape
    for i, env in enumerate(singles):
        single_obs, single_info = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], single_obs)
        assert_info_equal(unstack_info(info, i), single_info)
    rng = np.random.default_rng(seed)
    done = np.zeros(num_envs, dtype=bool)
    counts = {"terminated": 0, "truncated": 0, "autoreset_steps": 0}
    for _ in range(num_steps):
        actions = rng.uniform(-1, 1, vec.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, info = vec.step(actions)
        for i, env in enumerate(singles):
            if done[i]:
                # next-step autoreset: this step returns the reset observation, reward 0, no end
                single_obs, single_info = env.reset()
                np.testing.assert_array_equal(obs[i], single_obs)
                assert_info_equal(unstack_info(info, i), single_info)
                assert reward[i] == 0.0
                assert not terminated[i] and not truncated[i]
                counts["autoreset_steps"] += 1
                done[i] = False
                continue
            single_obs, single_reward, single_term, single_trunc, single_info = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], single_obs)
            assert reward[i] == single_reward
            assert terminated[i] == single_term and truncated[i] == single_trunc
            np.testing.assert_array_equal(vec.unwrapped.states[i], env.unwrapped.state)
            assert_info_equal(unstack_info(info, i), single_info)
            done[i] = single_term or single_trunc
            counts["terminated"] += int(single_term)
            counts["truncated"] += int(single_trunc)
    vec.close()
    for env in singles:
        env.close()
    return counts


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_equals_single_envs_across_autoresets(env_id):
    # random rotor commands crash the vehicle within ~30-70 steps: several terminations per world
    counts = compare_with_single_envs(env_id, num_envs=3, num_steps=120)
    assert counts["terminated"] >= 3
    assert counts["autoreset_steps"] >= 3


@pytest.mark.parametrize("kwargs", [{"platform": "tilted_hexa", "action_mode": "acceleration"},
                                    {"platform": "hexa", "control_period": 0.01, "max_obstacles": 6}])
def test_vector_env_equals_single_envs_with_options(kwargs):
    counts = compare_with_single_envs("UAVPerception/FollowObstaclesRandom-v0", num_envs=2, num_steps=150, **kwargs)
    assert counts["terminated"] + counts["truncated"] >= 1


def test_vector_observation_unpacks_per_world():
    vec = make_vec("UAVPerception/FollowObstaclesRandom-v0", 3)
    obs, _ = vec.reset(seed=0)
    layout = vec.unwrapped.observation_layout
    fields = layout.unpack(obs)
    assert fields["obstacle_rel_positions"].shape == (3, layout.max_obstacles, 3)
    assert fields["position"].shape == (3, 3)
    for i in range(3):
        single = layout.unpack(obs[i])
        np.testing.assert_array_equal(single["obstacle_rel_positions"], fields["obstacle_rel_positions"][i])


def test_vector_env_equals_single_envs_across_truncations():
    counts = compare_with_single_envs("UAVPerception/FollowObstaclesRandom-v0", num_envs=2, num_steps=40,
                                      max_episode_steps=12)
    assert counts["truncated"] >= 2


def test_terminal_step_at_the_time_limit_matches_time_limit():
    """A collision on the last allowed step: TimeLimit reports terminated and truncated; so must the vector env."""
    scenario = replace(get_scenario("follow"), obstacles=(static([0.0, 0.0, 1.0]),))
    counts = compare_with_single_envs("UAVPerception/Follow-v0", num_envs=2, num_steps=6, scenario=scenario,
                                      max_episode_steps=1)
    assert counts["terminated"] == counts["truncated"] == 6


def test_sharded_threaded_step_equals_single_envs(monkeypatch):
    """Large batches are stepped in shards on a thread pool; every world must keep its single env's numbers.

    The threshold is lowered and two threads forced so that a batch of 2 LANES + 3 worlds (3 blocks
    of the lane integrator, the last one partly padding) takes that path: shards of 1 and 2 blocks,
    while the single envs (1 world) step in one call.
    """
    monkeypatch.setattr(simulator, "PARALLEL_MIN_WORLDS", 2)
    monkeypatch.setattr(simulator.numba, "get_num_threads", lambda: 2)
    num_envs = 2 * LANES + 3
    vec = make_vec("UAVPerception/Follow-v0", num_envs)
    assert vec.unwrapped._world._num_shards == 2
    counts = compare_with_single_envs("UAVPerception/TrackTrajectoryRandom-v0", num_envs=num_envs, num_steps=90)
    assert counts["terminated"] >= num_envs


def test_threads_claim_every_block_once_whoever_claims_it(monkeypatch):
    """The step's threads claim blocks from one counter (``kernels.claim_blocks``). With the calling thread
    held up by its ``during`` work (as the vector env's autoreset draws hold it), the pool's thread claims most
    blocks or all; with none, both claim. Every world must advance exactly one step per call and end bit for bit
    where one thread stepping every block leaves it."""
    import time

    monkeypatch.setattr(simulator, "PARALLEL_MIN_WORLDS", 2)
    monkeypatch.setattr(simulator.numba, "get_num_threads", lambda: 2)
    num_envs = 9 * LANES + 5  # 10 blocks: claims of CLAIM_BLOCKS blocks, the last one short
    envs = [make_vec("UAVPerception/FollowObstaclesRandom-v0", num_envs, sensing="camera") for _ in range(3)]
    worlds = [env.unwrapped._world for env in envs]
    for env in envs:
        env.reset(seed=11)
    hover = np.tile(hover_action(envs[0].unwrapped.platform), (num_envs, 1))
    rng = np.random.default_rng(5)
    for step in range(1, 31):
        action = np.clip(hover + 0.3 * rng.standard_normal(hover.shape), -1.0, 1.0)
        for w in worlds:
            w.action[:] = action
        worlds[0]._step_shard(0, worlds[0].num_blocks)  # one thread, every block in order
        assert worlds[1].step(during=lambda: time.sleep(0.01) or "drawn") == "drawn"  # the pool's thread first
        worlds[2].step()
        for w in worlds[1:]:
            assert w._num_shards == 2
            np.testing.assert_array_equal(w.step_index, step)
            for name in ("state", "obs", "metrics", "rng", "filt", "reward", "termination"):
                np.testing.assert_array_equal(getattr(w, name), getattr(worlds[0], name), err_msg=name)


def test_vector_reset_without_seed_continues_each_generator():
    """Like SyncVectorEnv: reset() after reset(seed=s) continues the worlds' generators."""
    env_id = "UAVPerception/FollowObstaclesRandom-v0"
    vec = make_vec(env_id, 2)
    singles = [gym.make(env_id) for _ in range(2)]
    vec.reset(seed=21)
    for i, env in enumerate(singles):
        env.reset(seed=21 + i)
    obs, _ = vec.reset()
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset()[0])


def test_vector_reset_accepts_a_list_of_seeds():
    env_id = "UAVPerception/FollowRandom-v0"
    vec = make_vec(env_id, 2)
    obs, _ = vec.reset(seed=[40, 7])
    np.testing.assert_array_equal(obs[0], gym.make(env_id).reset(seed=40)[0])
    np.testing.assert_array_equal(obs[1], gym.make(env_id).reset(seed=7)[0])
    with pytest.raises(ValueError, match="seed"):
        vec.reset(seed=[1, 2, 3])


@pytest.mark.parametrize("bad", [np.zeros((3, 4)), np.zeros(4), np.full((2, 4), np.nan), np.full((2, 4), np.inf)])
def test_vector_env_rejects_bad_actions(bad):
    vec = make_vec("UAVPerception/Follow-v0", 2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="actions must"):
        vec.step(bad)


def test_vector_spaces_are_batched():
    vec = make_vec("UAVPerception/FollowObstacles-v0", 5)
    assert vec.action_space.shape == (5, 4)
    assert vec.observation_space.shape == (5,) + vec.single_observation_space.shape
    obs, _ = vec.reset(seed=0)
    assert vec.observation_space.contains(obs)
