"""The env's metrics in TensorBoard: per-episode metrics equal the evaluation's, the batch env's equal the
single env's, and a tiny training run's event file holds them for training and evaluation."""

import gymnasium as gym
import numpy as np
import pytest
from training_test_utils import tiny_config

from controllers.baselines import GeometricBaseline
from training.agents import RandomPolicy
from training.envs import BatchVecEnv
from training.evaluate import run_episode
from training.monitor import EPISODE_METRICS, EpisodeMetricsWrapper
from training.train import train

ENV = "UAVPerception/FollowObstaclesRandom-v0"


def _close(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("make_policy", [GeometricBaseline.from_env, RandomPolicy], ids=["geometric", "random"])
def test_episode_metrics_are_the_evaluations(make_policy):
    """The wrapper's per-episode numbers are run_episode's (a flown episode, and a random one that crashes)."""
    env = EpisodeMetricsWrapper(gym.make(ENV, max_episode_steps=120))
    policy = make_policy(env)
    obs, info = env.reset(seed=4)
    policy.reset({**info, "episode_seed": 4})
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        done = terminated or truncated
    fresh = gym.make(ENV, max_episode_steps=120)
    reference = run_episode(fresh, make_policy(fresh), seed=4)
    _close(info["episode_metrics"], {
        "in_view_fraction": reference.in_view_fraction, "distance_error": reference.distance_error,
        "violation_fraction": reference.constraint_violation_fraction,
        "terminated": float(reference.termination_reason != ""), "collision": reference.collision})
    assert list(info["episode_metrics"]) == list(EPISODE_METRICS)


def _parked_target() -> dict:
    """Follow-v0 with the target parked 0.4 m ahead, inside d_min = 0.5: the obstacle constraint is violated."""
    from dataclasses import replace

    from uav_perception_env import get_scenario, static

    return {"scenario": replace(get_scenario("follow"), target=static([0.4, 0.0, 1.0]))}


@pytest.mark.parametrize("env_id, env_kwargs", [(ENV, {}), ("UAVPerception/Follow-v0", "parked")],
                         ids=["obstacles_random", "parked_target"])
def test_batch_env_episode_metrics_equal_the_single_envs(env_id, env_kwargs):
    env_kwargs = _parked_target() if env_kwargs == "parked" else env_kwargs
    n, limit = 3, 40
    venv = BatchVecEnv(env_id, n, env_kwargs, max_episode_steps=limit)
    venv.seed(5)
    venv.reset()
    singles = [EpisodeMetricsWrapper(gym.make(env_id, max_episode_steps=limit, **env_kwargs)) for _ in range(n)]
    for i, e in enumerate(singles):
        e.reset(seed=5 + i)
    rng = np.random.default_rng(1)
    ended = {"terminated": 0, "truncated": 0}
    violations = []
    for _ in range(3 * limit):
        actions = rng.uniform(-0.3, 0.4, (n, 4)).astype(np.float32)
        actions[0] = -1.0  # world 0 falls and crashes; the others fly to the time limit
        _, _, dones, infos = venv.step(actions)
        for i, e in enumerate(singles):
            _, _, term, trunc, info = e.step(actions[i])
            assert dones[i] == (term or trunc)
            if term or trunc:
                _close(infos[i]["episode_metrics"], info["episode_metrics"])
                ended["terminated" if term else "truncated"] += 1
                violations.append(info["episode_metrics"]["violation_fraction"])
                e.reset()
            else:
                assert "episode_metrics" not in infos[i]
    assert ended["terminated"] > 0 and ended["truncated"] > 0
    if "scenario" in env_kwargs:
        assert max(violations) > 0.5


def test_training_logs_the_env_metrics_to_tensorboard(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = tiny_config("ppo", tmp_path, env__n_envs=2, env__max_episode_steps=20, eval_freq=200, eval_episodes=2,
                      checkpoint_freq=0, ppo__n_steps=100, ppo__batch_size=100, total_timesteps=400)
    train(cfg)
    (run,) = (tmp_path / "tb").iterdir()
    events = EventAccumulator(str(run))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    for prefix in ("env", "eval"):
        for metric in EPISODE_METRICS:
            values = [e.value for e in events.Scalars(f"{prefix}/{metric}")]
            assert values, f"{prefix}/{metric}"
            assert all(v >= 0 for v in values) and (metric == "distance_error" or all(v <= 1 for v in values))
    assert "eval/mean_reward" in tags and "rollout/ep_rew_mean" in tags
    assert len(events.Scalars("eval/in_view_fraction")) == 2  # one per periodic evaluation
