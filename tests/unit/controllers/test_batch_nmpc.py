"""BatchNMPCPolicy: B worlds over threads equal B independent NMPCPolicy objects, autoresets included."""

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401  (registers the ids)
from controllers import BatchNMPCPolicy, NMPCPolicy
from controllers.batch import world_info
from uav_perception_env.errors import ConfigError

ENV_ID = "UAVPerception/FollowObstacles-v0"


def _vec(num_envs, **kwargs):
    return gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def test_batch_equals_independent_policies_through_autoresets():
    num_worlds, steps = 3, 10
    vec = _vec(num_worlds, max_episode_steps=4)  # two autoresets per world within the run
    batch = BatchNMPCPolicy.from_env(vec, threads=2, horizon=10)
    single = [NMPCPolicy.from_env(vec, horizon=10) for _ in range(num_worlds)]
    obs, infos = vec.reset(seed=3)
    batch.reset(infos)
    for i, p in enumerate(single):
        p.reset(world_info(infos, i))
    done = np.zeros(num_worlds, dtype=bool)
    resets = 0
    for _ in range(steps):
        actions, state = batch.predict(obs, episode_start=done)
        assert state is None
        assert actions.shape == (num_worlds, 4) and actions.dtype == np.float32
        expected = np.stack([p.predict(obs[i], episode_start=done[i])[0] for i, p in enumerate(single)])
        np.testing.assert_array_equal(actions, expected)
        for i, p in enumerate(single):
            info = batch.last_info[i]
            assert info["status"] == p.last_info["status"]
            assert info["fallback"] == p.last_info["fallback"]
            np.testing.assert_array_equal(info["predicted_states"], p.last_info["predicted_states"])
        obs, _, terminated, truncated, infos = vec.step(actions)
        done = terminated | truncated
        resets += int(done.sum())
    assert resets == 2 * num_worlds
    batch.close()
    vec.close()


def test_per_world_reset_restarts_only_the_masked_worlds():
    vec = _vec(2)
    batch = BatchNMPCPolicy.from_env(vec, threads=2, horizon=10)
    obs, infos = vec.reset(seed=0)
    batch.reset(infos)
    for _ in range(3):
        actions, _ = batch.predict(obs)
        obs, *_ = vec.step(actions)
    batch.reset(infos, mask=np.array([True, False]))
    batch.predict(obs)
    # a restarted world runs the initial SQP iterations from a hover guess, the other one RTI step
    assert batch.last_info[0]["sqp_iterations"] > 1
    assert batch.last_info[1]["sqp_iterations"] == 1
    vec.close()


def test_world_info_reads_vector_infos_with_masks():
    infos = {"scenario": np.array(["a", "b"], dtype=object), "_scenario": np.array([False, True]),
             "time": np.array([0.0, 1.5]), "reward_terms": {"fov": np.array([1.0, 2.0])}}
    assert world_info(infos, 0) == {"time": 0.0, "reward_terms": {"fov": 1.0}}
    assert world_info(infos, 1) == {"scenario": "b", "time": 1.5, "reward_terms": {"fov": 2.0}}
    assert world_info([{"x": 1}, {"x": 2}], 1) == {"x": 2}
    assert world_info(None, 0) is None


def test_bad_shapes_and_arguments_are_refused():
    vec = _vec(2)
    batch = BatchNMPCPolicy.from_env(vec, threads=1, horizon=10)
    obs, _ = vec.reset(seed=0)
    with pytest.raises(ValueError, match="observation must have shape"):
        batch.predict(obs[:1])
    with pytest.raises(ValueError, match="episode_start must have shape"):
        batch.predict(obs, episode_start=np.zeros(3, dtype=bool))
    with pytest.raises(ValueError, match="mask must have shape"):
        batch.reset(mask=[True])
    with pytest.raises(ConfigError, match="threads"):
        BatchNMPCPolicy(batch.policies, threads=0)
    with pytest.raises(ConfigError, match="own NMPCPolicy"):
        BatchNMPCPolicy([batch.policies[0], batch.policies[0]])
    with pytest.raises(ConfigError, match="num_worlds"):
        BatchNMPCPolicy.from_config(0, *[getattr(batch.policies[0], k) for k in
                                         ("platform", "camera", "layout", "default_scenario")])
    vec.close()


def test_stable_baselines3_evaluate_policy_runs_both_policies():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    env = gym.make(ENV_ID, max_episode_steps=4)
    single = NMPCPolicy.from_env(env, horizon=10)
    rewards, lengths = evaluate_policy(single, env, n_eval_episodes=2, return_episode_rewards=True, warn=False)
    assert lengths == [4, 4] and np.all(np.isfinite(rewards))
    vec = make_vec_env(ENV_ID, n_envs=2, env_kwargs={"max_episode_steps": 4})
    batch = BatchNMPCPolicy.from_env(vec, threads=2, horizon=10)
    rewards, lengths = evaluate_policy(batch, vec, n_eval_episodes=2, return_episode_rewards=True, warn=False)
    assert lengths == [4, 4] and np.all(np.isfinite(rewards))
    vec.close()


def test_a_world_that_raises_stops_the_step_after_every_thread_finished():
    vec = _vec(4)
    batch = BatchNMPCPolicy.from_env(vec, threads=3, horizon=10)
    obs, infos = vec.reset(seed=1)
    batch.reset(infos)
    stepped = []

    def broken(*args, **kwargs):
        raise FloatingPointError("world 1")

    for i, p in enumerate(batch.policies):
        def counted(*args, _p=p, _i=i, **kwargs):
            out = _p.__class__.predict(_p, *args, **kwargs)
            stepped.append(_i)
            return out
        p.predict = broken if i == 1 else counted
    with pytest.raises(FloatingPointError, match="world 1"):
        batch.predict(obs)
    assert sorted(stepped) == [0, 2, 3]  # every other world was stepped, none after predict returned
    batch.close()
    vec.close()
