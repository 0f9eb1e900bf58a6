"""The lean PPO and the pure-RL observation: the batched disturbance observer equals the single-world one,
the evaluation-time observation equals the training wrappers', GAE with next-step autoreset, the running
statistics, a tiny run saved and read back through the existing evaluation path."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import training.lean_ppo as lean_ppo
from controllers.disturbance import DisturbanceObserver
from training.agents import make_policy
from training.cli import main as cli_main
from training.config import ConfigError, TrainConfig, default_config
from training.curriculum import CurriculumConfig
from training.evaluate import evaluate
from training.lean_ppo import (
    LeanAgentPolicy,
    RunningNorm,
    env_action,
    gae,
    gaussian_log_prob,
    load_agent,
    train_lean_ppo,
)
from training.observers import BatchDisturbanceObserver, PureRLObservation, VectorDisturbanceObservation
from training.train import train
from uav_perception_env.wrappers import VectorActionHistoryObservation

ENV_ID = "UAVPerception/FollowRandom-v0"


def make_vec(num_envs: int):
    return gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point")


def test_batch_observer_equals_the_single_world_observer_on_a_rollout():
    n = 3
    vec = make_vec(n)
    base = vec.unwrapped
    batch = BatchDisturbanceObserver(base.platform, base.observation_layout, base.sim_config.control_period, n)
    singles = [DisturbanceObserver(base.platform, base.observation_layout, base.sim_config.control_period)
               for _ in range(n)]
    obs, _ = vec.reset(seed=2)
    d = batch.reset(obs)
    np.testing.assert_array_equal(d, np.stack([o.reset(obs[b]) for b, o in enumerate(singles)]))
    action = np.tile(env_action(np.zeros(4), None), (n, 1)) + 0.02
    for _ in range(60):
        obs, *_ = vec.step(action)
        d = batch.update(obs)
        # compiled vs numpy rounding of the nominal model, amplified by 1 / T: far below the estimate's noise
        np.testing.assert_allclose(d, np.stack([o.update(obs[b]) for b, o in enumerate(singles)]), atol=1e-6)
    assert np.abs(d[:, 2]).max() > 0.1  # the mismatch shows


def test_evaluation_observation_equals_the_training_wrappers_for_each_world_across_resets():
    """What LeanAgentPolicy composes for one env equals what the vector wrappers give world i (seed + i)."""
    n, length = 2, 3
    vec = VectorDisturbanceObservation(VectorActionHistoryObservation(make_vec(n), length))
    envs = [gym.make(ENV_ID) for _ in range(n)]
    composers = [PureRLObservation(env, length, disturbance=True) for env in envs]
    obs, _ = vec.reset(seed=9)
    for i, (env, compose) in enumerate(zip(envs, composers, strict=True)):
        np.testing.assert_array_equal(obs[i], compose(env.reset(seed=9 + i)[0], first=True))
    rng = np.random.default_rng(0)
    done, resets = np.zeros(n, dtype=bool), 0
    for _ in range(120):
        actions = rng.uniform(-1, 1, (n, 4)).astype(np.float32)  # crashes: episodes end, worlds autoreset
        obs, _, terminated, truncated, _ = vec.step(actions)
        for i, (env, compose) in enumerate(zip(envs, composers, strict=True)):
            if done[i]:
                expected = compose(env.reset()[0], first=True)
                resets += 1
            else:
                compose.record(actions[i])
                single_obs, _, term, trunc, _ = env.step(actions[i])
                expected = compose(single_obs, first=False)
            np.testing.assert_allclose(obs[i], expected, atol=1e-6)
        done = terminated | truncated
    assert resets >= 2


def reference_gae(rewards, values, next_value, terminated, done, gamma, lam):
    """GAE written out per world: delta_t = r_t + gamma V(s_t+1) (1 - term_t) - V(s_t), the sum stops at an end."""
    t_steps, n = rewards.shape
    out = np.zeros((t_steps, n))
    v_next = np.vstack([values[1:], next_value[None]])
    for b in range(n):
        for t in range(t_steps):
            acc, k = 0.0, t
            while k < t_steps:
                delta = rewards[k, b] + gamma * v_next[k, b] * (1 - terminated[k, b]) - values[k, b]
                acc += (gamma * lam) ** (k - t) * delta
                if done[k, b]:
                    break
                k += 1
            out[t, b] = acc
    return out


def test_gae_equals_the_written_out_sum_with_terminations_and_truncations():
    rng = np.random.default_rng(5)
    t_steps, n = 7, 3
    rewards, values, next_value = rng.normal(size=(t_steps, n)), rng.normal(size=(t_steps, n)), rng.normal(size=n)
    terminated = np.zeros((t_steps, n))
    terminated[2, 0] = 1.0
    done = terminated.copy()
    done[4, 1] = 1.0  # a truncation: bootstraps on V of the last observation, then stops
    got = gae(*(torch.tensor(a) for a in (rewards, values, next_value, terminated, done)), 0.9, 0.8)
    np.testing.assert_allclose(got.numpy(), reference_gae(rewards, values, next_value, terminated, done, 0.9, 0.8),
                               atol=1e-12)


def test_a_termination_of_probability_p_is_the_p_mixture_of_ending_and_flying_on():
    """A constraint termination taken in expectation (CaT): GAE with terminated = done = p at one step equals
    p GAE(the episode ends there) + (1 - p) GAE(it flies on) at every step up to it, and leaves the steps after it
    as they are (the advantage is linear in the weight 1 - p that the bootstrap and the chain carry there)."""
    rng = np.random.default_rng(8)
    t_steps, n, s, p = 9, 4, 5, 0.3
    rewards, values, next_value = rng.normal(size=(t_steps, n)), rng.normal(size=(t_steps, n)), rng.normal(size=n)
    flying, ending = np.zeros((t_steps, n)), np.zeros((t_steps, n))
    ending[s] = 1.0
    soft = flying.copy()
    soft[s] = p
    tensors = [torch.tensor(a) for a in (rewards, values, next_value)]
    got = gae(*tensors, torch.tensor(soft), torch.tensor(soft), 0.95, 0.9).numpy()
    end = gae(*tensors, torch.tensor(ending), torch.tensor(ending), 0.95, 0.9).numpy()
    fly = gae(*tensors, torch.tensor(flying), torch.tensor(flying), 0.95, 0.9).numpy()
    np.testing.assert_allclose(got, p * end + (1 - p) * fly, atol=1e-12)
    np.testing.assert_allclose(got[s + 1:], fly[s + 1:], atol=1e-12)
    assert np.all(np.abs(end[: s + 1] - fly[: s + 1]) > 1e-6)  # the mixture is not trivially one of them


def test_the_loop_folds_the_termination_probability_into_its_gae(tmp_path, monkeypatch):
    """With ``info["termination_probability"]`` from the training env, the rollout's terminated and done entries the
    GAE receives are max(env flag, probability): the probability on surviving steps, 1 where the env ended."""
    import training.curriculum as curriculum_module

    original_step = curriculum_module.VectorSurvivalReward.step

    def step_with_probability(self, actions):
        obs, reward, terminated, truncated, info = original_step(self, actions)
        info["termination_probability"] = np.full(self.num_envs, 0.25)
        return obs, reward, terminated, truncated, info

    monkeypatch.setattr(curriculum_module.VectorSurvivalReward, "step", step_with_probability)
    seen = []
    original_gae = lean_ppo.gae

    def recording_gae(rewards, values, next_value, terminated, done, gamma, lam):
        seen.append((terminated.clone(), done.clone()))
        return original_gae(rewards, values, next_value, terminated, done, gamma, lam)

    monkeypatch.setattr(lean_ppo, "gae", recording_gae)
    cfg = tiny_lean_config(tmp_path / "run", eval_freq=0, total_timesteps=2 * 32 * 8)
    lean_ppo.train_lean_ppo(cfg, curriculum=CurriculumConfig.flat(0.1))
    assert len(seen) == 2
    for terminated, done in seen:
        assert set(np.unique(terminated.numpy())) <= {0.25, 1.0} and set(np.unique(done.numpy())) <= {0.25, 1.0}
        assert np.all(done.numpy() >= terminated.numpy())
        assert (terminated.numpy() == 0.25).mean() > 0.5


def test_running_norm_equals_the_statistics_of_all_batches_and_log_prob_the_gaussian():
    rng = np.random.default_rng(6)
    batches = [rng.normal(3.0, 2.0, size=(m, 4)) for m in (5, 17, 40)]
    norm = RunningNorm(4)
    for x in batches:
        norm.update(torch.tensor(x))
    data = np.concatenate(batches)
    np.testing.assert_allclose(norm.mean.numpy(), data.mean(0), rtol=1e-4)
    np.testing.assert_allclose(norm.var.numpy(), data.var(0), rtol=1e-4)
    mean, log_std, a = torch.randn(6, 4), torch.randn(4) * 0.3, torch.randn(6, 4)
    expected = torch.distributions.Normal(mean, log_std.exp()).log_prob(a).sum(1)
    torch.testing.assert_close(gaussian_log_prob(mean, log_std, a), expected)


def test_a_fleet_that_truncates_together_keeps_finite_statistics(tmp_path):
    """Worlds reset together and never crashing truncate at the same step, so the next step has no valid world: the
    reward statistics' update gets an empty batch and must leave them finite (it made them NaN, then the actions)."""
    norm = RunningNorm(2)
    norm.update(torch.tensor([[1.0, 2.0], [3.0, 2.0]]))
    before = [t.clone() for t in (norm.mean, norm.var, norm.count)]
    norm.update(torch.zeros(0, 2))
    for old, new in zip(before, (norm.mean, norm.var, norm.count), strict=True):
        torch.testing.assert_close(new, old)
    cfg = tiny_lean_config(tmp_path / "run", eval_freq=0, total_timesteps=3 * 4 * 8, env__n_envs=4,
                           env__max_episode_steps=4)
    train_lean_ppo(cfg)
    agent = load_agent(tmp_path / "run" / "final_model.zip")
    assert all(torch.isfinite(p).all() for p in agent.parameters())
    assert all(torch.isfinite(b).all() for b in agent.buffers())


def tiny_lean_config(out, **overrides) -> TrainConfig:
    kw = {"total_timesteps": 512, "eval_freq": 256, "eval_episodes": 2, "progress_bar": False, "out": str(out),
          "env__n_envs": 32, "env__max_episode_steps": 40, "lean_ppo__num_steps": 8, "lean_ppo__action_history": 4,
          "lean_ppo__actor_arch": (16, 16), "lean_ppo__critic_arch": (16, 16), "torch_threads": 1, **overrides}
    return default_config("lean_ppo", ENV_ID, **kw)


def test_tiny_run_is_saved_and_acts_through_the_evaluation_path(tmp_path):
    cfg = tiny_lean_config(tmp_path / "run")
    result = train(cfg)
    assert result.timesteps == 512 and result.best_model is not None and result.vecnormalize is None
    data = np.load(tmp_path / "run" / "eval" / "evaluations.npz")
    assert data["timesteps"].tolist() == [256, 512] and data["results"].shape == (2, 2)
    assert (data["ep_lengths"] <= 40).all()
    assert TrainConfig.load(tmp_path / "run" / "config.json") == cfg
    env = gym.make(ENV_ID)
    policy = make_policy(str(tmp_path / "run"), env)
    assert isinstance(policy, LeanAgentPolicy)
    agent = load_agent(tmp_path / "run" / "best_model.zip")
    obs, info = env.reset(seed=0)
    policy.reset(info)
    action, _ = policy.predict(obs)
    x = PureRLObservation(env, 4, disturbance=True)(obs, first=True)
    with torch.no_grad():
        mean = agent.actor(agent.inputs(torch.from_numpy(x)[None], None)[0])[0].numpy()
    from training.envs import HoverActionMap

    np.testing.assert_array_equal(action, env_action(mean, HoverActionMap(env.unwrapped.platform, 0.3)))
    episodes = evaluate(str(tmp_path / "run"), [ENV_ID], [0], max_steps=30)
    assert len(episodes) == 1 and episodes[0].steps == 30


def test_two_runs_with_the_same_seed_give_the_same_agent(tmp_path):
    first = train(tiny_lean_config(tmp_path / "a", eval_freq=0))
    second = train(tiny_lean_config(tmp_path / "b", eval_freq=0))
    a, b = load_agent(first.final_model).state_dict(), load_agent(second.final_model).state_dict()
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)


def test_warm_start_loads_the_saved_agent_and_its_optimiser_and_the_actor_waits(tmp_path):
    """A run started from a saved model begins with its weights, statistics and optimiser state; with an
    actor delay covering the whole run the actor and its log std stay those of the saved model, the critic moves."""
    first = train(tiny_lean_config(tmp_path / "a", eval_freq=0))
    saved = torch.load(first.final_model, weights_only=True)
    assert {"optimizer", "return_norm"} <= set(saved)
    cfg = tiny_lean_config(tmp_path / "b", eval_freq=0, init_model=str(first.final_model), seed=7)
    train_lean_ppo(cfg, curriculum=CurriculumConfig.flat(0.5, excess_penalties=(2.0,), actor_delay=10**6))
    a, b = load_agent(first.final_model).state_dict(), load_agent(tmp_path / "b" / "final_model.zip").state_dict()
    actor = [k for k in a if k.startswith("actor.") or k == "log_std"]
    critic = [k for k in a if k.startswith("critic.")]
    for key in actor:
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)
    assert any(not torch.equal(a[k], b[k]) for k in critic)
    assert (tmp_path / "b" / "init_model.json").read_text().count("optimizer") == 1


def test_warm_start_refuses_a_model_of_other_dims(tmp_path):
    first = train(tiny_lean_config(tmp_path / "a", eval_freq=0))
    cfg = tiny_lean_config(tmp_path / "b", eval_freq=0, init_model=str(first.final_model),
                           lean_ppo__action_history=8)
    with pytest.raises(ValueError, match=r"has obs \d+; this run's env and config need \d+"):
        train(cfg)
    cfg = tiny_lean_config(tmp_path / "c", eval_freq=0, init_model=str(first.final_model),
                           lean_ppo__actor_arch=(32, 32))
    with pytest.raises(ValueError, match=r"has actor_arch \[16, 16\]; this run's env and config need \[32, 32\]"):
        train(cfg)


def test_cli_trains_and_evaluates_a_lean_run(tmp_path, capsys):
    run = tmp_path / "cli"
    assert cli_main(["train", "--algo", "lean_ppo", "--env", ENV_ID, "--timesteps", "256", "--n-envs", "32",
                     "--eval-freq", "256", "--eval-episodes", "1", "--max-episode-steps", "30", "--no-progress",
                     "--set", "lean_ppo.num_steps=8", "--set", "lean_ppo.privileged_critic=false",
                     "--out", str(run)]) == 0
    assert load_agent(run / "final_model.zip").dims.privileged == 0
    assert cli_main(["evaluate", "--policy", str(run), "--env", ENV_ID, "--seeds", "0", "--max-steps", "20",
                     "--out", str(tmp_path / "eval")]) == 0
    assert (tmp_path / "eval" / "episodes.csv").is_file()


@pytest.mark.parametrize(("overrides", "match"), [
    ({"lean_ppo__action_history": -1}, "lean_ppo.action_history"),
    ({"lean_ppo__violation_penalty": -0.5}, "lean_ppo.violation_penalty"),
    ({"lean_ppo__gae_lambda": 1.5}, "lean_ppo.gae_lambda"),
    ({"lean_ppo__critic_arch": ()}, "lean_ppo.critic_arch"),
    ({"total_timesteps": 100}, "lean_ppo.num_steps 32 x env.n_envs 1024"),
])
def test_bad_lean_config_names_the_field(overrides, match):
    with pytest.raises(ConfigError, match=match):
        default_config("lean_ppo", ENV_ID, **overrides)


def test_lean_ppo_is_pure_rl_only():
    with pytest.raises(ConfigError, match="pure RL only"):
        default_config("lean_ppo", ENV_ID, residual=True)
