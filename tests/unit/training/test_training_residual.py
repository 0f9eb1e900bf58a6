"""The residual wrapper's arithmetic and its rollouts."""

import numpy as np
import pytest

from controllers.baselines import GeometricBaseline
from training.envs import make_env
from training.residual import (
    BasePolicy,
    HoverPolicy,
    ResidualWrapper,
    make_base_policy,
    residual_action,
    residual_observation,
)


def test_zero_correction_is_the_base_action_exactly():
    rng = np.random.default_rng(0)
    for _ in range(100):
        base = rng.uniform(-1, 1, 6).astype(np.float32)
        out = residual_action(base, np.zeros(6), 0.1)
        assert out.dtype == np.float32
        np.testing.assert_array_equal(out, base)


def test_correction_scaling_and_clipping():
    base = np.array([0.0, 0.95, -0.95, 0.5], np.float32)
    out = residual_action(base, np.array([1.0, 1.0, -1.0, -0.5]), 0.1)
    np.testing.assert_allclose(out, [0.1, 1.0, -1.0, 0.45], atol=1e-7)
    # Corrections outside [-1, 1] are clipped before scaling.
    np.testing.assert_allclose(residual_action(base, np.full(4, 50.0), 0.1), np.clip(base + 0.1, -1, 1), atol=1e-7)
    np.testing.assert_array_equal(residual_observation(np.ones(3), base), np.concatenate([np.ones(3), base]))


def test_wrapper_with_zero_correction_reproduces_the_base_rollout():
    env_id = "UAVPerception/FollowObstaclesRandom-v0"
    ref_env = make_env(env_id)
    base = GeometricBaseline.from_env(ref_env)
    obs, info = ref_env.reset(seed=3)
    base.reset(info)
    ref_obs, ref_actions = [], []
    for _ in range(150):
        a, _ = base.predict(obs)
        ref_actions.append(a)
        obs, *_ = ref_env.step(a)
        ref_obs.append(obs)
    env = make_env(env_id)
    wrapped = ResidualWrapper(env, GeometricBaseline.from_env(env), scale=0.1)
    assert isinstance(wrapped.base, BasePolicy)
    obs, info = wrapped.reset(seed=3)
    assert obs.shape == (env.observation_space.shape[0] + 4,)
    assert wrapped.observation_space.contains(obs)
    for t in range(150):
        np.testing.assert_array_equal(obs[-4:], ref_actions[t])
        obs, _, term, trunc, info = wrapped.step(np.zeros(4, np.float32))
        np.testing.assert_array_equal(info["residual_action"], ref_actions[t])
        np.testing.assert_array_equal(obs[:-4], ref_obs[t])
        assert not (term or trunc)


def test_bad_scale_and_base_names():
    env = make_env("UAVPerception/Follow-v0")
    with pytest.raises(ValueError, match="scale must be in"):
        ResidualWrapper(env, HoverPolicy.from_env(env), scale=0.0)
    with pytest.raises(ValueError, match="base policy must be one of"):
        make_base_policy("lqr", env)


def test_offset_free_base_is_the_nmpc_with_the_model_error_estimate():
    """``nmpc_offset_free`` estimates the thrust factor of a heavier plant; ``nmpc`` keeps the nominal model."""
    env = make_env("UAVPerception/TrackTrajectory-v0", {"realism": {"mass_scale": (1.2, 1.2)}})
    nominal, offset_free = make_base_policy("nmpc", env), make_base_policy("nmpc_offset_free", env)
    assert nominal.observer is None and not nominal.config.ocp.model_error
    assert offset_free.config.ocp.model_error
    obs, info = env.reset(seed=0)
    offset_free.reset(info)
    for _ in range(120):
        action, _ = offset_free.predict(obs)
        obs, *_ = env.step(action)
    np.testing.assert_allclose(offset_free.last_info["model_error"][0], 1 / 1.2 - 1, atol=0.01)


def test_fresh_residual_sac_starts_at_the_base_policy_with_small_noise(tmp_path):
    """Zero-initialised mean, log-std at log_std_init everywhere, warm-up actions from that policy."""
    import torch
    from training_test_utils import tiny_config

    from training.envs import make_vec_env
    from training.train import PolicyWarmupSAC, build_agent

    cfg = tiny_config("sac", tmp_path, env_id="UAVPerception/FollowRandom-v0", residual=True, base="hover",
                      env__n_envs=1, sac__learning_starts=50)
    venv = make_vec_env(cfg, subprocess=False)
    model = build_agent(cfg, venv)
    assert isinstance(model, PolicyWarmupSAC)
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(action, 0.0)
    mean, log_std, _ = model.policy.actor.get_action_dist_params(torch.as_tensor(obs))
    np.testing.assert_array_equal(mean.detach().numpy(), 0.0)
    np.testing.assert_allclose(log_std.detach().numpy(), cfg.sac.log_std_init)
    # Before learning_starts a plain SAC acts uniformly in [-1, 1]; this one samples its policy.
    model.learn(40)
    corrections = model.replay_buffer.actions[:40, 0]
    assert np.max(np.abs(corrections)) < 5 * np.exp(cfg.sac.log_std_init)
    venv.close()


def test_actor_waits_for_the_critic_then_learns_slower(tmp_path):
    """PolicyWarmupSAC: during actor_delay only the critic moves; afterwards the actor lr is scaled."""
    import torch
    from training_test_utils import tiny_config

    from training.envs import make_vec_env
    from training.train import build_agent

    cfg = tiny_config("sac", tmp_path, env_id="UAVPerception/FollowRandom-v0", residual=True, base="hover",
                      env__n_envs=1, sac__learning_starts=20, residual__actor_delay=120,
                      residual__actor_lr_scale=0.1, sac__batch_size=16)
    venv = make_vec_env(cfg, subprocess=False)
    model = build_agent(cfg, venv)

    def flat(module):
        return torch.cat([p.detach().flatten().clone() for p in module.parameters()])

    actor0, critic0 = flat(model.actor), flat(model.critic)
    model.learn(100)
    assert torch.equal(flat(model.actor), actor0)
    assert not torch.equal(flat(model.critic), critic0)
    model.learn(60, reset_num_timesteps=False)
    assert not torch.equal(flat(model.actor), actor0)
    lrs = [g["lr"] for g in model.actor.optimizer.param_groups] + [g["lr"] for g in model.critic.optimizer.param_groups]
    np.testing.assert_allclose(lrs[0], 0.1 * lrs[-1])
    venv.close()


def test_collective_correction_adds_the_same_command_to_every_rotor():
    env = make_env("UAVPerception/Follow-v0")
    wrapped = ResidualWrapper(env, HoverPolicy.from_env(env), scale=0.05, space="collective")
    assert wrapped.action_space.shape == (1,)
    wrapped.reset(seed=0)
    _, _, _, _, info = wrapped.step(np.array([0.5], np.float32))
    np.testing.assert_allclose(info["residual_action"] - info["base_action"], 0.025, atol=1e-6)
    with pytest.raises(ValueError, match="space"):
        ResidualWrapper(env, HoverPolicy.from_env(env), space="wrench")


def test_correction_penalty_is_subtracted_and_reported():
    rewards = []
    for penalty in (0.0, 2.0):
        env = make_env("UAVPerception/Follow-v0")
        wrapped = ResidualWrapper(env, HoverPolicy.from_env(env), scale=0.03, correction_penalty=penalty)
        wrapped.reset(seed=0)
        _, reward, _, _, info = wrapped.step(np.array([1.0, -1.0, 0.5, 0.0], np.float32))
        rewards.append(reward)
    assert info["correction_penalty"] == pytest.approx(2.0 * (1 + 1 + 0.25) / 4)
    assert rewards[0] - rewards[1] == pytest.approx(info["correction_penalty"])


def test_violation_penalty_counts_the_violated_constraints():
    """A target parked 0.4 m ahead (inside d_min = 0.5, outside the 0.25 m collision distance): the
    obstacle constraint is violated at every step and costs exactly the penalty; evaluation envs
    (penalty 0) keep the env's reward."""
    from dataclasses import replace

    from uav_perception_env import get_scenario, static

    scenario = replace(get_scenario("follow"), target=static([0.4, 0.0, 1.0]))
    rewards, infos = [], []
    for penalty in (0.0, 3.0):
        env = make_env("UAVPerception/Follow-v0", {"scenario": scenario})
        wrapped = ResidualWrapper(env, HoverPolicy.from_env(env), scale=0.03, violation_penalty=penalty)
        wrapped.reset(seed=0)
        _, reward, terminated, _, info = wrapped.step(np.zeros(4, np.float32))
        assert not terminated
        rewards.append(reward)
        infos.append(info)
    assert infos[1]["constraint_violations"]["obstacle"]
    violated = sum(infos[1]["constraint_violations"][k] for k in ("obstacle", "speed", "body_rate"))
    assert infos[1]["violation_penalty"] == pytest.approx(3.0 * violated)
    assert rewards[0] - rewards[1] == pytest.approx(3.0 * violated)
    assert "violation_penalty" not in infos[0]
    with pytest.raises(ValueError, match="violation_penalty"):
        ResidualWrapper(env, HoverPolicy.from_env(env), violation_penalty=-1.0)


def test_shield_fades_the_correction_out_at_d_min_and_the_body_rate_bound():
    from training.residual import CorrectionShield

    env = make_env("UAVPerception/FollowObstacles-v0")
    layout = env.unwrapped.observation_layout
    sl = layout.slices
    shield = CorrectionShield(env, margin=0.5)
    d_min, rate_max = shield.d_min, shield.max_rate
    obs, _ = env.reset(seed=0)
    obs = obs.copy()
    obs[sl["obstacle_mask"]] = 0.0
    for d, expected in ((d_min + 1.0, 1.0), (d_min + 0.25, 0.5), (d_min, 0.0), (0.5 * d_min, 0.0)):
        obs[sl["target_rel_position"]] = [d, 0.0, 0.0]
        assert shield.gain(obs) == pytest.approx(expected, abs=1e-6)
    obs[sl["target_rel_position"]] = [d_min + 1.0, 0.0, 0.0]
    obs[sl["obstacle_mask"]][0] = 1.0  # a present obstacle closer than the target counts
    obs[sl["obstacle_rel_positions"]][:3] = [0.0, d_min + 0.25, 0.0]
    assert shield.gain(obs) == pytest.approx(0.5, abs=1e-6)
    obs[sl["obstacle_mask"]][0] = 0.0
    obs[sl["body_rates"]] = [0.0, -0.9 * rate_max, 0.0]  # half-way into the last 20 % of the bound
    assert shield.gain(obs) == pytest.approx(0.5, abs=1e-6)
    obs[sl["body_rates"]] = [rate_max, 0.0, 0.0]
    assert shield.gain(obs) == 0.0
    with pytest.raises(ValueError, match="margin"):
        CorrectionShield(env, 0.0)


def test_shielded_wrapper_applies_the_gain_to_the_correction():
    from dataclasses import replace

    from uav_perception_env import get_scenario, static

    scenario = replace(get_scenario("follow"), target=static([0.4, 0.0, 1.0]))  # inside d_min: gain 0
    env = make_env("UAVPerception/Follow-v0", {"scenario": scenario})
    wrapped = ResidualWrapper(env, HoverPolicy.from_env(env), scale=0.03, shield_margin=0.25)
    wrapped.reset(seed=0)
    _, _, _, _, info = wrapped.step(np.ones(4, np.float32))
    assert info["shield_gain"] == 0.0
    np.testing.assert_array_equal(info["residual_action"], info["base_action"])
    far = make_env("UAVPerception/Follow-v0")  # target 4 m away: full correction
    wrapped = ResidualWrapper(far, HoverPolicy.from_env(far), scale=0.03, shield_margin=0.25)
    wrapped.reset(seed=0)
    _, _, _, _, info = wrapped.step(np.ones(4, np.float32))
    assert info["shield_gain"] == 1.0
    np.testing.assert_allclose(info["residual_action"] - info["base_action"], 0.03, atol=1e-6)
