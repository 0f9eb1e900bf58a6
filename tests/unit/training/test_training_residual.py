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
