"""Every registered id in the three modes of ``gym.make_vec``: equal step for step, and ``close()`` returns.

The randomized ids draw a different number of obstacles per episode: fixed-shape info entries
(padded to ``max_obstacles``) are what lets ``SyncVectorEnv`` and ``AsyncVectorEnv`` stack them.
"""

from __future__ import annotations

import threading

import gymnasium as gym
import numpy as np
import pytest
from envtest_utils import assert_info_equal, unstack_info

import uav_perception_env
from uav_perception_env import UAVPerceptionVectorEnv
from uav_perception_env.info import RESET_KEYS

ENV_IDS = sorted(uav_perception_env.ENV_IDS)
MODES = ("vector_entry_point", "sync", "async")
NUM_ENVS = 3
CLOSE_TIMEOUT_S = 60.0


def close_within(env: gym.vector.VectorEnv, timeout: float = CLOSE_TIMEOUT_S) -> None:
    """``env.close()`` returns within ``timeout`` (run in a thread: a blocked async close would hang the suite)."""
    closer = threading.Thread(target=env.close, daemon=True)
    closer.start()
    closer.join(timeout)
    assert not closer.is_alive(), f"close() of {env} did not return within {timeout} s"


def run_modes_in_lockstep(env_id: str, num_steps: int, seed: int = 5, **kwargs) -> dict[str, int]:
    """Reset and step the three modes with the same actions, asserting equal results at every step.

    Returns counts of terminations, truncations and autoreset steps (of the vector_entry_point env).
    """
    envs = {mode: gym.make_vec(env_id, num_envs=NUM_ENVS, vectorization_mode=mode, **kwargs) for mode in MODES}
    counts = {"terminated": 0, "truncated": 0, "autoreset_steps": 0, "obstacle_counts": set()}
    try:
        assert isinstance(envs["vector_entry_point"].unwrapped, UAVPerceptionVectorEnv)
        results = {mode: env.reset(seed=seed) for mode, env in envs.items()}
        reference_obs, reference_info = results["vector_entry_point"]
        assert sorted(k for k in reference_info if k in RESET_KEYS) == sorted(RESET_KEYS)
        for mode in ("sync", "async"):
            np.testing.assert_array_equal(results[mode][0], reference_obs, err_msg=mode)
            assert_info_equal(results[mode][1], reference_info, f"{mode} reset info")
        rng = np.random.default_rng(seed)
        pending = np.zeros(NUM_ENVS, dtype=bool)
        for step in range(num_steps):
            actions = rng.uniform(-1, 1, envs["sync"].action_space.shape).astype(np.float32)
            results = {mode: env.step(actions) for mode, env in envs.items()}
            obs, reward, terminated, truncated, info = results["vector_entry_point"]
            for mode in ("sync", "async"):
                other = results[mode]
                where = f"{mode}, step {step}"
                np.testing.assert_array_equal(other[0], obs, err_msg=where)
                for name, got, want in zip(("reward", "terminated", "truncated"), other[1:4], (reward, terminated,
                                                                                            truncated), strict=True):
                    assert got.dtype == want.dtype, f"{where}: {name} dtype"
                    np.testing.assert_array_equal(got, want, err_msg=f"{where}: {name}")
                assert_info_equal(other[4], info, f"{where} info")
            # the autoreset step of a world reports its new episode's draw, and only then
            if pending.any():
                np.testing.assert_array_equal(info["_scenario"], pending)
                counts["obstacle_counts"].update(int(info["obstacle_mask"][i].sum()) for i in np.flatnonzero(pending))
            else:
                assert not set(RESET_KEYS) & set(info)
            counts["autoreset_steps"] += int(pending.sum())
            counts["terminated"] += int(terminated.sum())
            counts["truncated"] += int(truncated.sum())
            pending = terminated | truncated
    finally:
        for env in envs.values():
            close_within(env)
    return counts


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_mode_gives_the_same_steps_through_autoresets(env_id):
    # random rotor commands crash the vehicle within ~30-70 steps: several episodes per world
    counts = run_modes_in_lockstep(env_id, num_steps=200)
    assert counts["terminated"] >= NUM_ENVS
    assert counts["autoreset_steps"] >= NUM_ENVS


def test_randomized_obstacle_counts_vary_and_every_mode_stacks_them():
    """The crash of issue 11: episodes with different obstacle counts in one batch, in every mode."""
    counts = run_modes_in_lockstep("UAVPerception/FollowObstaclesRandom-v0", num_steps=200, seed=11,
                                   max_episode_steps=15)
    assert counts["truncated"] >= 3 * NUM_ENVS
    assert len(counts["obstacle_counts"]) >= 2


def test_info_is_fixed_shape_with_the_obstacle_mask():
    env = gym.make("UAVPerception/FollowObstaclesRandom-v0")
    slots = env.unwrapped.observation_layout.max_obstacles
    seen = set()
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        n = len(env.unwrapped.episode_scenario.obstacles)
        seen.add(n)
        for _ in range(2):
            assert info["obstacle_distances"].shape == info["obstacle_mask"].shape == (slots,)
            np.testing.assert_array_equal(info["obstacle_mask"], np.arange(slots) < n)
            np.testing.assert_array_equal(info["obstacle_mask"], env.unwrapped.observation_layout.unpack(obs)[
                "obstacle_mask"] > 0.5)
            assert np.all(np.isfinite(info["obstacle_distances"][:n]))
            assert np.all(info["obstacle_distances"][n:] == np.inf)
            obs, _, _, _, info = env.step(env.action_space.sample())
    assert len(seen) >= 2
    env.close()


@pytest.mark.parametrize("env_id", ["UAVPerception/Follow-v0", "UAVPerception/TrackTrajectoryRandom-v0"])
def test_vector_info_has_the_single_env_keys(env_id):
    """One schema: the vector env's info keys are the single env's, each with Gymnasium's mask."""
    single_info = gym.make(env_id).reset(seed=0)[1]
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    info = vec.reset(seed=0)[1]

    def keys(d: dict) -> set:
        return {k if not isinstance(v, dict) else (k, frozenset(keys(v))) for k, v in d.items()
                if not k.startswith("_")}

    assert keys(info) == keys(single_info)
    _, _, _, _, info = vec.step(np.full((2, 4), -1.0, dtype=np.float32))  # full-scale slow-down: limited
    assert keys(info) == keys(single_info) - set(RESET_KEYS)
    for key in ("constraint_violations", "saturations", "reward_terms"):
        assert info["_" + key].all()
        for name in info[key]:
            if not name.startswith("_"):
                assert info[key][name].shape == (2,) and info[key]["_" + name].all()
    assert unstack_info(info, 1)["saturations"] == {"action_clipped": 0, "rotor_rate": 0, "rotor_acceleration": 4}
    close_within(vec)


def test_vector_step_before_reset_raises():
    vec = gym.make_vec("UAVPerception/Follow-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 4), dtype=np.float32))
    obs, _ = vec.reset(seed=0)
    obs, *_ = vec.step(np.zeros((2, 4), dtype=np.float32))
    assert np.all(np.isfinite(obs))


def test_gymnasium_vector_info_wrappers_agree_across_modes():
    """``DictInfoToList`` reads the masks and ``RecordEpisodeStatistics`` adds its own keys: both work on
    the stacked info, and give the same per-world dicts in vector_entry_point and sync mode."""
    from gymnasium.wrappers.vector import DictInfoToList, RecordEpisodeStatistics

    envs = [DictInfoToList(RecordEpisodeStatistics(gym.make_vec(
        "UAVPerception/FollowObstaclesRandom-v0", num_envs=2, vectorization_mode=mode, max_episode_steps=20)))
        for mode in ("vector_entry_point", "sync")]
    infos = [env.reset(seed=2)[1] for env in envs]
    episodes = 0
    for _ in range(45):
        steps = [env.step(np.full((2, 4), -0.2, dtype=np.float32)) for env in envs]
        infos = [s[4] for s in steps]
        assert isinstance(infos[0], list) and len(infos[0]) == 2
        for world in range(2):
            first, second = (dict(i[world]) for i in infos)
            if "episode" in first:
                episodes += 1
                assert first.pop("episode")["l"] == second.pop("episode")["l"] == 20
            assert_info_equal(first, second, f"world {world}")
    assert episodes == 4
    for env in envs:
        close_within(env)
