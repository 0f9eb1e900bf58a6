"""Tiny PPO, SAC and residual-SAC runs: save, load, identical actions; seeded determinism."""

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv
from training_test_utils import tiny_config

from training.agents import AgentPolicy, make_policy, resolve_model_path
from training.envs import make_env
from training.residual import HoverPolicy, ResidualObservation, make_base_policy, residual_action
from training.train import ALGORITHMS, train

CASES = {
    "ppo": dict(algo="ppo"),
    "sac": dict(algo="sac"),
    "residual_sac": dict(algo="sac", env_id="UAVPerception/FollowObstacles-v0", residual=True, base="geometric",
                         env__n_envs=2),
}


@pytest.mark.parametrize("case", list(CASES))
def test_train_save_load_identical_actions(tmp_path, case, monkeypatch):
    # The residual agent's worker processes, in this process: the same envs, without 15 s of spawning.
    monkeypatch.setattr("training.envs.SubprocVecEnv", lambda env_fns, start_method: DummyVecEnv(env_fns))
    cfg = tiny_config(out=tmp_path / case, **CASES[case])
    result = train(cfg)
    for name in ("final_model.zip", "vecnormalize.pkl", "best_model.zip", "best_vecnormalize.pkl", "config.json",
                 "eval/evaluations.npz"):
        assert (tmp_path / case / name).exists(), name
    assert list((tmp_path / case / "checkpoints").glob("model_*_steps.zip"))
    assert list((tmp_path / case / "tb").iterdir())
    assert result.timesteps == cfg.planned_timesteps == cfg.total_timesteps

    env = make_env(cfg.env.env_id)
    a = AgentPolicy(result.final_model, env)
    b = make_policy(str(result.final_model), env)
    model = ALGORITHMS[cfg.algo].load(result.final_model, device="cpu")
    if a.residual:  # the tuned residual agent also sees the disturbance estimate
        assert model.observation_space.shape[0] == env.observation_space.shape[0] + env.action_space.shape[0] + 6
    ref_base = make_base_policy("geometric", env)
    ref_compose = ResidualObservation(env, cfg.residual.disturbance, cfg.residual.time_constant)
    obs, info = env.reset(seed=1)
    for p in (a, b, ref_base):
        p.reset(info)
    for step in range(30):
        act_a, _ = a.predict(obs)
        act_b, _ = b.predict(obs)
        np.testing.assert_array_equal(act_a, act_b)
        assert env.action_space.contains(act_a)
        # The policy equals a fresh load of the zip applied by hand: normalise, predict, compose.
        if a.residual:
            base_action, _ = ref_base.predict(obs)
            x = ref_compose(obs, base_action, first=step == 0)
            raw, _ = model.predict(a.obs_rms.normalize_obs(x), deterministic=True)
            expected = residual_action(base_action, raw, cfg.residual.scale)
        else:
            raw, _ = model.predict(a.obs_rms.normalize_obs(obs), deterministic=True)
            expected = a.action_map(raw).astype(np.float32)
        np.testing.assert_array_equal(act_a, expected)
        obs, _, term, trunc, _ = env.step(act_a)
        if term or trunc:
            break
    if a.residual:  # another base in place of the config's: the correction is composed on its action
        hover = HoverPolicy.from_env(env)
        c = AgentPolicy(result.final_model, env, base=hover)
        obs, info = env.reset(seed=1)
        c.reset(info)
        act_c, _ = c.predict(obs)
        base_action, _ = hover.predict(obs)
        fresh = ResidualObservation(env, cfg.residual.disturbance, cfg.residual.time_constant)
        raw, _ = model.predict(c.obs_rms.normalize_obs(fresh(obs, base_action, first=True)), deterministic=True)
        np.testing.assert_array_equal(act_c, residual_action(base_action, raw, cfg.residual.scale))


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_seeded_training_is_deterministic(tmp_path, algo):
    runs = [train(tiny_config(algo, tmp_path / f"r{i}", eval_freq=0, checkpoint_freq=0, seed=7)) for i in range(2)]
    cls = ALGORITHMS[algo]
    params = [torch.cat([p.detach().flatten() for p in cls.load(r.final_model, device="cpu").policy.parameters()])
              for r in runs]
    assert torch.equal(params[0], params[1])
    other = train(tiny_config(algo, tmp_path / "other", eval_freq=0, checkpoint_freq=0, seed=8))
    p_other = torch.cat([p.detach().flatten() for p in cls.load(other.final_model, device="cpu").policy.parameters()])
    assert not torch.equal(params[0], p_other)


def test_model_paths_resolve_and_fail_clearly(tmp_path):
    result = train(tiny_config("ppo", tmp_path / "run", checkpoint_freq=0))
    assert resolve_model_path(tmp_path / "run") == tmp_path / "run" / "best_model.zip"
    assert resolve_model_path(tmp_path / "run" / "final_model") == result.final_model
    with pytest.raises(ValueError, match="model must be a saved .zip"):
        resolve_model_path(tmp_path / "missing.zip")
    with pytest.raises(ValueError, match="was trained on UAVPerception/Follow-v0"):
        AgentPolicy(result.final_model, make_env("UAVPerception/FollowObstacles-v0"))
    with pytest.raises(ValueError, match="policy must be one of"):
        make_policy("not-a-policy", make_env("UAVPerception/Follow-v0"))
    env = make_env("UAVPerception/Follow-v0")
    with pytest.raises(ValueError, match="base is only for residual agents"):
        AgentPolicy(result.final_model, env, base=HoverPolicy.from_env(env))


def test_fine_tuning_starts_from_the_saved_agent_and_its_statistics(tmp_path):
    """init_model: the new run's agent before any update equals the saved one (weights, entropy
    coefficient, observation statistics); a mismatched model is refused with the reason."""
    from stable_baselines3.common.vec_env import VecNormalize

    from training.envs import make_vec_env
    from training.train import build_agent, init_from_saved, vecnormalize_path

    first = train(tiny_config("sac", tmp_path / "first", eval_freq=0, checkpoint_freq=0))
    saved = ALGORITHMS["sac"].load(first.final_model, device="cpu")
    cfg = tiny_config("sac", tmp_path / "second", init_model=str(first.final_model))
    venv = make_vec_env(cfg, subprocess=False)
    model = build_agent(cfg, venv)
    for p, q in zip(model.policy.parameters(), saved.policy.parameters(), strict=True):
        assert torch.equal(p, q)
    assert torch.equal(model.log_ent_coef, saved.log_ent_coef)
    with vecnormalize_path(first.final_model).open("rb") as f:
        import pickle

        stats = pickle.load(f)
    assert isinstance(venv, VecNormalize)
    np.testing.assert_array_equal(venv.obs_rms.mean, stats.obs_rms.mean)
    np.testing.assert_array_equal(venv.obs_rms.var, stats.obs_rms.var)
    venv.close()

    other = train(tiny_config("sac", tmp_path / "other", env_id="UAVPerception/FollowObstacles-v0", eval_freq=0,
                              checkpoint_freq=0))
    venv = make_vec_env(cfg, subprocess=False)
    fresh = build_agent(cfg.replace(init_model=None), venv)
    with pytest.raises(ValueError, match="observation_space"):
        init_from_saved(fresh, venv, other.final_model)
    with pytest.raises(ValueError, match="no file"):
        init_from_saved(fresh, venv, tmp_path / "missing.zip")
    venv.close()


def test_benchmark_pairs_each_agent_with_its_benchmarked_base(tmp_path):
    """A residual agent's base is its ``residual.base``, an NMPC-parameter agent's its ``params.base``; the
    benchmark pairs an agent with the label under which that base runs beside it, and leaves out an agent whose
    base is not benchmarked and the policies that act alone."""
    from training.agents import policy_base
    from training.benchmark import benchmarked_bases
    from training.config import default_config

    runs = {}
    for name, kwargs in (("residual", dict(algo="sac", residual=True, base="nmpc_offset_free_view")),
                         ("residual_geo", dict(algo="sac", residual=True, base="geometric")),
                         ("params", dict(algo="sac", params=True, base="nmpc_offset_free_view")),
                         ("pure", dict(algo="ppo"))):
        run = tmp_path / name
        run.mkdir()
        default_config(env_id="UAVPerception/FollowRandom-v0", **kwargs).save(run / "config.json")
        (run / "final_model.zip").write_bytes(b"")  # never loaded: only the config is read
        runs[name] = str(run)
    assert [policy_base(runs[n]) for n in ("residual", "residual_geo", "params", "pure")] == [
        "nmpc_offset_free_view", "geometric", "nmpc_offset_free_view", None]
    assert policy_base("nmpc") is None
    policies = {"base": "nmpc_offset_free_view", "thesis": "nmpc", "res_s0": runs["residual"],
                "res_geo": runs["residual_geo"], "par_s0": runs["params"], "ppo": runs["pure"]}
    assert benchmarked_bases(policies) == {"res_s0": "base", "par_s0": "base"}
