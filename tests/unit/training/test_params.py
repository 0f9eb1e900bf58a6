"""The NMPC-parameter agent (training.params): action 0 is the searched schedule, the hold, saving and evaluation."""

import dataclasses
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecNormalize
from training_test_utils import tiny_config

from controllers.schedule import SEARCH_WEIGHTS, searched_schedule
from training.agents import make_policy
from training.cli import main
from training.config import PARAMS_ACTIONS, ParamsConfig, default_config
from training.envs import make_env
from training.monitor import EpisodeMetricsWrapper
from training.params import (
    ACTION_ENTRIES,
    PAIRED_SEED_LOW,
    TIME_FEATURES,
    ParamsController,
    ParamsVecEnv,
    action_names,
    goal_reward,
    shifted_schedule,
)
from training.residual import make_base_policy
from training.train import train
from uav_perception_env.errors import ConfigError

ENV_ID = "UAVPerception/FollowRandom-v0"


def _envs(n, limit):
    return [EpisodeMetricsWrapper(make_env(ENV_ID, max_episode_steps=limit)) for _ in range(n)]


def _reference(seed, steps, limit):
    """The scheduled NMPC (``nmpc_schedule``) alone on one env: its commands, rewards, observations, and the
    next episode's first observation."""
    env = make_env(ENV_ID, max_episode_steps=limit)
    obs, info = env.reset(seed=seed)
    policy = make_base_policy("nmpc_schedule", env)
    policy.reset(info)
    commands, rewards, observations = [], [], []
    for _ in range(steps):
        action, _ = policy.predict(obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        commands.append(action)
        rewards.append(reward)
        observations.append(obs)
        assert not terminated
    assert truncated
    return np.array(commands), np.array(rewards), np.array(observations), env.reset()[0]


def test_action_zero_is_the_scheduled_nmpc_and_an_episode_ends_inside_a_hold():
    # Hold 5 over 12-step episodes: holds of 5, 5, then 2 steps that end the episode (time limit).
    hold, limit = 5, 12
    venv = ParamsVecEnv(_envs(2, limit), ParamsConfig(enabled=True, hold=hold), threads=2)
    venv.seed(1000)
    first = venv.reset()
    obs_dim = venv.envs[0].observation_space.shape[0]
    zero = np.zeros((2, len(action_names())), np.float32)
    results = [venv.step(zero) for _ in range(3)]
    venv.close()
    for i in range(2):
        commands, rewards, observations, next_first = _reference(1000 + i, limit, limit)
        spans = [(0, 5), (5, 10), (10, 12)]
        for (lo, hi), (obs, reward, done, infos) in zip(spans, results, strict=True):
            info = infos[i]
            assert info["hold_steps"] == hi - lo
            np.testing.assert_array_equal(info["hold_actions"][:hi - lo], commands[lo:hi])
            assert np.all(np.isnan(info["hold_actions"][hi - lo:]))
            assert reward[i] == pytest.approx(float(np.sum(rewards[lo:hi], dtype=np.float32)), rel=1e-6)
            assert bool(done[i]) == (hi == limit)
            if hi < limit:
                np.testing.assert_array_equal(obs[i, :obs_dim], observations[hi - 1])
                assert obs[i, obs_dim] == pytest.approx(hi * 0.015)
        _, _, _, infos = results[-1]
        terminal = infos[i]["terminal_observation"]
        np.testing.assert_array_equal(terminal[:obs_dim], observations[-1])
        assert terminal[obs_dim:obs_dim + len(TIME_FEATURES)] == pytest.approx([limit * 0.015, 1.0])
        assert infos[i]["TimeLimit.truncated"] is True
        # Same-step autoreset: the next episode's first observation, at t = 0 (the approach) and action 0.
        np.testing.assert_array_equal(results[-1][0][i, :obs_dim], next_first)
        np.testing.assert_array_equal(results[-1][0][i, obs_dim:], [0.0, 1.0, *np.zeros(zero.shape[1])])
        np.testing.assert_array_equal(first[i, :obs_dim], make_env(ENV_ID).reset(seed=1000 + i)[0])


class _CrashAt(gym.Wrapper):
    """Ends the episode as terminated (a crash) at step ``step`` (what a collision does)."""

    def __init__(self, env, step):
        super().__init__(env)
        self.step_at, self.count = step, 0

    def reset(self, **kwargs):
        self.count = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.count += 1
        return obs, reward, terminated or self.count == self.step_at, truncated, info


def test_a_termination_inside_a_hold_is_not_a_truncation():
    venv = ParamsVecEnv([_CrashAt(make_env(ENV_ID), 7)], ParamsConfig(enabled=True, hold=5), threads=1)
    venv.seed(1000)
    venv.reset()
    zero = np.zeros((1, len(action_names())), np.float32)
    _, _, done, _ = venv.step(zero)
    assert not done[0]
    _, reward, done, infos = venv.step(zero)
    venv.close()
    commands, rewards, observations, _ = _reference(1000, 12, 12)
    assert done[0] and infos[0]["hold_steps"] == 2 and infos[0]["TimeLimit.truncated"] is False
    assert reward[0] == pytest.approx(float(np.sum(rewards[5:7], dtype=np.float32)), rel=1e-6)
    np.testing.assert_array_equal(infos[0]["terminal_observation"][:observations.shape[1]], observations[6])


class _BodyRateViolated(gym.Wrapper):
    """Marks the body-rate bound violated at every step (what an aggressive flight does)."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["constraint_violations"] = {**info["constraint_violations"], "body_rate": True}
        return obs, reward, terminated, truncated, info


def test_the_violation_penalty_prices_each_violated_step_and_is_checked():
    config = ParamsConfig(enabled=True, hold=5)
    venv = ParamsVecEnv([_BodyRateViolated(make_env(ENV_ID))], config, threads=1, violation_penalty=0.75)
    venv.seed(1000)
    venv.reset()
    _, reward, _, _ = venv.step(np.zeros((1, len(action_names())), np.float32))
    venv.close()
    _, rewards, _, _ = _reference(1000, 12, 12)
    expected = float(np.sum(np.float32(rewards[:5] - 0.75), dtype=np.float32))
    assert reward[0] == pytest.approx(expected, rel=1e-6)
    with pytest.raises(ValueError, match="violation_penalty must be finite and >= 0"):
        ParamsVecEnv([make_env(ENV_ID)], config, violation_penalty=-1.0)
    with pytest.raises(ConfigError, match="params.violation_penalty must be >= 0"):
        ParamsConfig(violation_penalty=-0.5)


class _Infos(gym.Wrapper):
    """Keeps every step's info of its first episode (the goal reward's inputs)."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if not hasattr(self, "infos"):
            self.infos, self.d_target = [], info["scenario"].d_target
        self.first = len(self.infos) == 0
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        if self.first:
            self.infos.append(out[4])
        return out


def _goal_cost(info, d_target):
    cv = info["constraint_violations"]
    return (abs(info["target_distance"] - d_target) + 5.0 * (not info["target_in_fov"])
            + 50.0 * (cv["obstacle"] or cv["speed"] or cv["body_rate"]))


def test_the_goal_reward_is_minus_the_search_objective_per_step_and_prices_an_early_end():
    # A hold of 5 on two worlds, one violating the body-rate bound at every step (50 per step) and one
    # crashing at step 7 (J's early-end price 10 times the 533 steps of an 8 s episode at 0.015 s).
    config = ParamsConfig(enabled=True, hold=5, reward="goal")
    worlds = [_Infos(_BodyRateViolated(make_env(ENV_ID))), _Infos(_CrashAt(make_env(ENV_ID), 7))]
    venv = ParamsVecEnv(worlds, config, threads=2)
    venv.seed(1000)
    venv.reset()
    zero = np.zeros((2, len(action_names())), np.float32)
    _, first, _, _ = venv.step(zero)
    _, second, done, _ = venv.step(zero)
    venv.close()
    violated, crashed = worlds
    costs = [np.array([_goal_cost(info, w.d_target) for info in w.infos]) for w in worlds]
    assert np.all(costs[0] >= 50.0)
    assert first[0] == pytest.approx(-costs[0][:5].sum(), rel=1e-5)
    assert second[0] == pytest.approx(-costs[0][5:10].sum(), rel=1e-5)
    assert done[1] and len(crashed.infos) == 7
    assert second[1] == pytest.approx(-costs[1][5:7].sum() - 10.0 * 533, rel=1e-5)
    assert goal_reward(crashed.infos[0], crashed.d_target, False, 533) == pytest.approx(-costs[1][0])
    with pytest.raises(ConfigError, match=r"params.reward must be one of \('env', 'goal', 'paired'\)"):
        ParamsConfig(reward="return")


def test_an_action_scales_the_searched_weights_of_both_phases_and_offsets_the_distance():
    start = searched_schedule()
    assert shifted_schedule(start, np.zeros(len(action_names()))) == start
    a = np.array([0.5, -0.25, 0.1, -0.2], np.float32)
    controller = ParamsController(make_env(ENV_ID), ParamsConfig(enabled=True))
    controller.set_action(a)
    held = controller.policy.schedule
    for phase in ("approach", "follow"):
        for name, log_factor in zip(SEARCH_WEIGHTS, a[:3], strict=True):
            assert getattr(getattr(held, phase), name) == pytest.approx(getattr(getattr(start, phase), name)
                                                                        * np.exp(log_factor))
        assert getattr(held, f"{phase}_offset") == pytest.approx(getattr(start, f"{phase}_offset") - 0.2)
    assert held.follow.obstacle == start.follow.obstacle  # the weights outside the action stay
    with pytest.raises(ValueError, match="params action must lie in"):
        controller.set_action(np.array([1.5, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="4 finite values"):
        controller.set_action(np.zeros(3))


@pytest.mark.parametrize("field, value, message", [
    ("hold", 0, r"params.hold must be an integer >= 1"),
    ("log_scale_bound", 4.0, r"params.log_scale_bound must be in \(0, 3\]"),
    ("offset_bound", 0.0, r"params.offset_bound must be in \(0, 2\] m"),
    ("base", "nmpc", r"params.base must be one of \('nmpc_offset_free_view',\)"),
    ("actor_lr_scale", 2.0, r"params.actor_lr_scale must be in \(0, 1\]"),
])
def test_bad_options_name_the_parameter_and_its_range(field, value, message):
    with pytest.raises(ConfigError, match=message):
        ParamsConfig(enabled=True, **{field: value})
    with pytest.raises(ConfigError, match=message):
        default_config("sac", ENV_ID, base="nmpc_offset_free_view", params=True, **{f"params__{field}": value})


def test_params_needs_sac_without_residual(capsys):
    with pytest.raises(ConfigError, match="algo must be 'sac'"):
        default_config("ppo", ENV_ID, base="nmpc_offset_free_view", params=True)
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--nmpc-params", "--residual", "--env", ENV_ID, "--out", "/tmp/never"])
    assert exit_info.value.code == 2
    assert "--nmpc-params and --residual" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("action, reward", [("all", "env"), ("offset", "paired")])
def test_a_saved_run_loads_and_evaluates_to_the_training_env_actions(tmp_path, action, reward):
    # A short run (some actor updates), then its final model through make_policy against the training env
    # (one world, the saved statistics) driven by the same model; also the offset alone on the paired reward.
    cfg = tiny_config("sac", tmp_path / "run", env_id=ENV_ID, base="nmpc_offset_free_view", params=True,
                      total_timesteps=160, eval_freq=0, checkpoint_freq=0, env__n_envs=2, env__max_episode_steps=20,
                      params__hold=5, params__actor_delay=0, sac__learning_starts=4, sac__batch_size=8,
                      sac__gradient_steps=4, params__action=action, params__reward=reward)
    result = train(cfg)
    assert result.timesteps == 160
    policy = make_policy(str(result.final_model), make_env(ENV_ID, max_episode_steps=20))
    venv = VecNormalize.load(str(tmp_path / "run" / "vecnormalize.pkl"),
                             ParamsVecEnv(_envs(1, 20), cfg.params, threads=1,
                                          shadow_envs=_envs(1, 20) if reward == "paired" else None))
    venv.training, venv.norm_reward = False, False
    seed = 123
    venv.seed(seed)
    obs = venv.reset()
    trained, params = [], []
    for _ in range(4):
        action, _ = policy.model.predict(obs, deterministic=True)
        params.append(action[0])
        obs, _, done, infos = venv.step(action)
        trained.append(infos[0]["hold_actions"][:infos[0]["hold_steps"]])
    venv.close()
    env = make_env(ENV_ID, max_episode_steps=20)
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    evaluated = []
    for k in range(20):
        action, _ = policy.predict(obs)
        if k % 5 == 0:
            np.testing.assert_array_equal(policy.last_info["params"], params[k // 5])
        evaluated.append(action)
        obs, *_ = env.step(action)
    np.testing.assert_array_equal(np.concatenate(trained), np.array(evaluated))
    assert np.abs(np.array(params)).max() > 0  # the actor moved off action 0


def test_cli_nmpc_params_names_the_base_it_needs(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--nmpc-params", "--env", ENV_ID, "--out", "/tmp/never"])
    assert exit_info.value.code == 2
    assert "params.base must be one of ('nmpc_offset_free_view',) (got 'nmpc')" in capsys.readouterr().err


def test_an_action_over_some_entries_holds_the_others_at_the_searched_schedule():
    start = searched_schedule()
    assert tuple(ACTION_ENTRIES) == PARAMS_ACTIONS
    assert ACTION_ENTRIES["all"] == action_names()
    offset = ParamsController(make_env(ENV_ID), ParamsConfig(enabled=True, action="offset", offset_bound=0.4))
    assert offset.space.shape == (1,) and offset.space.high.tolist() == pytest.approx([0.4])
    offset.set_action(np.array([-0.2], np.float32))
    assert offset.policy.schedule == shifted_schedule(start, np.array([0, 0, 0, -0.2], np.float32))
    assert offset.extra == len(TIME_FEATURES) + 1
    both = ParamsController(make_env(ENV_ID), ParamsConfig(enabled=True, action="offset_distance",
                                                           log_scale_bound=0.5))
    assert both.space.high.tolist() == pytest.approx([0.5, 0.5])
    both.set_action(np.array([0.3, -0.1], np.float32))
    assert both.policy.schedule == shifted_schedule(start, np.array([0.3, 0, 0, -0.1], np.float32))
    with pytest.raises(ValueError, match=r"params action must lie in"):
        both.set_action(np.array([0.6, 0.0]))
    with pytest.raises(ValueError, match=r"2 finite values \('log_target_distance', 'offset'\)"):
        both.set_action(np.zeros(4))
    with pytest.raises(ConfigError, match=r"params.action must be one of \('all', 'offset', 'offset_distance'\)"):
        ParamsConfig(action="distance")


class _ResetInfos(gym.Wrapper):
    """Keeps every reset's (seed, observation, info) and every step's info of the first episode."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if not hasattr(self, "resets"):
            self.resets, self.infos, self.d_target = [], [], info["scenario"].d_target
        self.resets.append((kwargs.get("seed"), obs, info))
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        if len(self.resets) == 1:
            self.infos.append(out[4])
        return out


class _PerfectDistance(gym.Wrapper):
    """Reports the desired distance as the flown one (a world with zero distance error)."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.d_target = info["scenario"].d_target
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["target_distance"] = self.d_target
        return obs, reward, terminated, truncated, info


def _same(a, b) -> bool:
    """Equality of nested dataclasses, tuples and arrays (the reset info's plant and scenario)."""
    if dataclasses.is_dataclass(a):
        return type(a) is type(b) and all(_same(getattr(a, f.name), getattr(b, f.name))
                                          for f in dataclasses.fields(a))
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(np.array_equal(a, b))


def _paired(worlds, shadows, hold):
    venv = ParamsVecEnv(worlds, ParamsConfig(enabled=True, hold=hold, reward="paired", action="offset"),
                        threads=2, shadow_envs=shadows)
    venv.seed(1000)
    venv.reset()
    return venv


def test_the_paired_shadow_flies_the_same_scenario_and_action_zero_earns_zero():
    # Hold 5 over 12-step episodes: the third hold ends both episodes (the time limit) and both worlds reset
    # together with a new, shared seed.
    worlds = [_ResetInfos(make_env(ENV_ID, max_episode_steps=12)) for _ in range(2)]
    shadows = [_ResetInfos(make_env(ENV_ID, max_episode_steps=12)) for _ in range(2)]
    venv = _paired(worlds, shadows, 5)
    zero = np.zeros((2, 1), np.float32)
    results = [venv.step(zero) for _ in range(3)]
    venv.close()
    for world, shadow in zip(worlds, shadows, strict=True):
        assert len(world.resets) == len(shadow.resets) == 2
        for (seed, obs, info), (shadow_seed, shadow_obs, shadow_info) in zip(world.resets, shadow.resets, strict=True):
            assert seed == shadow_seed
            np.testing.assert_array_equal(obs, shadow_obs)
            assert _same(info["plant"], shadow_info["plant"]) and _same(info["scenario"], shadow_info["scenario"])
        assert world.resets[1][0] >= PAIRED_SEED_LOW
    assert worlds[0].resets[1][0] != worlds[1].resets[1][0]
    for _, reward, _, infos in results:
        np.testing.assert_array_equal(reward, [0.0, 0.0])
        assert all(info["base_reward"] < 0 for info in infos)
    assert results[-1][2].tolist() == [True, True]


def test_the_paired_reward_is_the_base_cost_minus_the_agent_cost_with_early_ends():
    # World 0: zero distance error at every step (positive reward, the shadow's distance cost), the agent
    # crashing at step 7 (the shadow flown on to its time limit, 20, inside that step). World 1: its shadow
    # crashes at step 3 (J's early-end price, 10 x 533 steps, paid to the agent), then costs nothing more.
    limit = 20
    worlds = [_ResetInfos(_CrashAt(_PerfectDistance(make_env(ENV_ID, max_episode_steps=limit)), 7)),
              _ResetInfos(make_env(ENV_ID, max_episode_steps=limit))]
    shadows = [_ResetInfos(make_env(ENV_ID, max_episode_steps=limit)),
               _ResetInfos(_CrashAt(make_env(ENV_ID, max_episode_steps=limit), 3))]
    venv = _paired(worlds, shadows, 5)
    zero = np.zeros((2, 1), np.float32)
    _, first, done_first, _ = venv.step(zero)
    _, second, done, infos = venv.step(zero)
    venv.close()
    agent = [np.array([_goal_cost(i, w.d_target) for i in w.infos]) for w in worlds]
    base = [np.array([_goal_cost(i, w.d_target) for i in w.infos]) for w in shadows]
    assert np.all(agent[0] == 0.0) and base[0].min() > 0  # the better-distance world
    assert len(worlds[0].infos) == 7 and len(shadows[0].infos) == limit and len(shadows[1].infos) == 3
    assert first[0] == pytest.approx(base[0][:5].sum(), rel=1e-5) and first[0] > 0
    assert done[0] and not done_first.any() and not done[1]
    assert second[0] == pytest.approx(base[0][5:].sum() - 10.0 * 533, rel=1e-5)
    assert infos[0]["base_reward"] == pytest.approx(-base[0][5:].sum(), rel=1e-5)
    assert len(worlds[0].resets) == len(shadows[0].resets) == 2  # reset together
    assert first[1] == pytest.approx(base[1].sum() + 10.0 * 533 - agent[1][:5].sum(), rel=1e-5)
    assert second[1] == pytest.approx(-agent[1][5:10].sum(), rel=1e-5)
    with pytest.raises(ValueError, match="shadow_envs must be one env per world"):
        ParamsVecEnv([make_env(ENV_ID)], ParamsConfig(enabled=True, reward="paired"))
    with pytest.raises(ValueError, match="shadow_envs must be one env per world"):
        ParamsVecEnv([make_env(ENV_ID)], ParamsConfig(enabled=True), shadow_envs=[make_env(ENV_ID)])


def test_the_violation_price_replaces_j_s_fifty_in_the_goal_and_paired_rewards():
    # The agent's world violates the body-rate bound at every step; its shadow does not: the paired reward of a
    # hold is minus the violated steps at the configured price (the flights are the same, so the rest cancels).
    config = ParamsConfig(enabled=True, hold=5, reward="paired", action="offset", violation_price=5.0)
    venv = ParamsVecEnv([_BodyRateViolated(make_env(ENV_ID))], config, threads=1, shadow_envs=[make_env(ENV_ID)])
    venv.seed(1000)
    venv.reset()
    _, reward, _, _ = venv.step(np.zeros((1, 1), np.float32))
    venv.close()
    assert reward[0] == pytest.approx(-5.0 * 5, rel=1e-6)
    info = {"constraint_violations": {"obstacle": False, "speed": True, "body_rate": False},
            "target_distance": 2.5, "target_in_fov": True}
    assert goal_reward(info, 2.0, False, 533, violation_price=5.0) == pytest.approx(-5.5)
    assert goal_reward(info, 2.0, False, 533) == pytest.approx(-50.5)
    with pytest.raises(ConfigError, match=r"params.violation_price must be a finite number >= 0 or null"):
        ParamsConfig(violation_price=-1.0)


def test_the_headroom_bench_reprices_the_paired_gain_of_recorded_episodes():
    sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "bench"))
    from params_headroom import paired_gains, paired_signal

    base = [{"distance_error": 0.8, "in_view": 1.0, "violations": 0.0, "ended_early": 0.0},
            {"distance_error": 0.6, "in_view": 0.9, "violations": 0.01, "ended_early": 0.0}]
    rule = [{"distance_error": 0.7, "in_view": 1.0, "violations": 0.002, "ended_early": 0.0},
            {"distance_error": 0.5, "in_view": 1.0, "violations": 0.0, "ended_early": 1.0}]
    np.testing.assert_allclose(paired_gains(rule, base, 50.0), [0.0, 0.1 + 0.5 + 0.5 - 10.0], atol=1e-12)
    np.testing.assert_allclose(paired_gains(rule, base, 5.0), [0.1 - 0.01, 0.1 + 0.5 + 0.05 - 10.0], atol=1e-12)
    table = paired_signal({"schedule (action 0)": {"episodes": base}, "offset": {"episodes": rule}})
    assert "| offset | 5 | -4.6300 |" in table


def test_the_headroom_bench_compares_its_rules_with_a_benchmark_policy_on_the_same_seeds(tmp_path):
    sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "bench"))
    from params_headroom import compare_to_benchmark

    csv_path = tmp_path / "episodes.csv"
    csv_path.write_text("policy,seed,distance_error,in_view_fraction,constraint_violation_fraction\n"
                        "base,7,0.9,1.0,0.0\nbase,8,0.7,0.5,0.01\nother,7,0.0,0.0,0.0\n")
    result = {"seeds": [7, 8], "rules": {"offset": {"episodes": [
        {"distance_error": 0.8, "in_view": 1.0, "violations": 0.0},
        {"distance_error": 0.6, "in_view": 0.5, "violations": 0.01}]}}}
    table = compare_to_benchmark(result, str(csv_path), "base")
    assert "| offset | -0.100 [-0.100, -0.100] * | +0.000 [+0.000, +0.000] | +0.000 [+0.000, +0.000] |" in table
    with pytest.raises(ValueError, match=r"no 'other' episodes on seeds \[8\]"):
        compare_to_benchmark(result, str(csv_path), "other")
