"""Config dataclasses: defaults, overrides, validation and the JSON round trip."""

import pytest

from training.config import EnvConfig, PPOConfig, ResidualConfig, SACConfig, TrainConfig, default_config


def test_defaults_are_valid_and_per_algo():
    ppo = default_config("ppo", "UAVPerception/Follow-v0")
    sac = default_config("sac", "UAVPerception/Follow-v0")
    res = default_config("sac", "UAVPerception/FollowObstaclesRandom-v0", residual=True)
    assert ppo.algo_config is ppo.ppo and sac.algo_config is sac.sac
    assert ppo.env.hover_band == pytest.approx(0.3)
    assert res.residual.enabled and res.residual.base == "nmpc" and res.env.hover_band is None
    assert res.env.n_envs == 2 and sac.env.n_envs == 4


def test_overrides_use_double_underscore_paths():
    cfg = default_config("sac", total_timesteps=123, sac__batch_size=64, env__n_envs=3)
    assert (cfg.total_timesteps, cfg.sac.batch_size, cfg.env.n_envs) == (123, 64, 3)
    with pytest.raises(ValueError, match="unknown config field 'sac.nope'"):
        default_config("sac", sac__nope=1)


@pytest.mark.parametrize("build, match", [
    (lambda: TrainConfig(algo="dqn"), "algo must be one of"),
    (lambda: TrainConfig(total_timesteps=0), "total_timesteps must be > 0"),
    (lambda: TrainConfig(seed=-1), "seed must be an integer >= 0"),
    (lambda: EnvConfig(hover_band=3.0), "hover_band must be in"),
    (lambda: EnvConfig(n_envs=0), "n_envs must be an integer >= 1"),
    (lambda: PPOConfig(batch_size=0), "batch_size must be > 0"),
    (lambda: SACConfig(learning_starts=-1), "learning_starts must be >= 0"),
    (lambda: ResidualConfig(base="pid"), "residual.base must be one of"),
    (lambda: ResidualConfig(scale=0.0), "residual.scale must be in"),
])
def test_bad_values_raise_value_error_naming_the_field(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_json_round_trip(tmp_path):
    cfg = default_config("ppo", "UAVPerception/TrackTrajectory-v0", seed=3, ppo__net_arch=(32, 16))
    cfg.save(tmp_path / "c.json")
    back = TrainConfig.load(tmp_path / "c.json")
    assert back.to_dict() == cfg.to_dict()
    assert back.ppo.net_arch == (32, 16)
    assert back.ppo.sb3_kwargs()["policy_kwargs"] == {"log_std_init": -1.0, "net_arch": [32, 16]}


@pytest.mark.parametrize("overrides, match", [
    ({"env__normalize_obs": "maybe"}, r"env.normalize_obs must be a bool \(true or false\) \(got 'maybe'\)"),
    ({"ppo__n_steps": 64.5}, r"ppo.n_steps must be an integer \(got 64.5\)"),
    ({"ppo__net_arch": (16, "x")}, "ppo.net_arch must be a list of integers"),
    ({"env__hover_band": "wide"}, "env.hover_band must be a number or null"),
    ({"sac__ent_coef": "auto_-1"}, "sac.ent_coef must be a number > 0, 'auto' or 'auto_<number > 0>'"),
    ({"nope__x": 3}, r"unknown config field 'nope.x' \(fields: algo, "),
    ({"total_timesteps": 100}, r"total_timesteps must be at least one rollout of 4096 env steps \(ppo.n_steps 512"),
])
def test_every_field_is_type_checked_from_python_too(overrides, match):
    with pytest.raises(ValueError, match=match):
        default_config("ppo", **overrides)


def test_values_are_conformed_to_their_annotations():
    cfg = default_config("sac", sac__learning_rate=1, sac__net_arch=[8, 8], total_timesteps=1e4)
    assert isinstance(cfg.sac.learning_rate, float) and cfg.sac.net_arch == (8, 8)
    assert cfg.total_timesteps == 10_000 and isinstance(cfg.total_timesteps, int)


def test_planned_timesteps_are_whole_rollouts():
    ppo = default_config("ppo", total_timesteps=5000, ppo__n_steps=100, env__n_envs=8)
    assert (ppo.rollout_steps, ppo.planned_timesteps) == (800, 5600)
    sac = default_config("sac", total_timesteps=401, env__n_envs=4)
    assert (sac.rollout_steps, sac.planned_timesteps) == (4, 404)
    assert default_config("sac", total_timesteps=400, env__n_envs=4).planned_timesteps == 400


def test_a_config_json_with_an_unknown_or_mistyped_field_is_refused(tmp_path):
    data = default_config("ppo").to_dict()
    with pytest.raises(ValueError, match="unknown config field 'ppo.nope'"):
        TrainConfig.from_dict({**data, "ppo": {**data["ppo"], "nope": 1}})
    with pytest.raises(ValueError, match="env.n_envs must be an integer"):
        TrainConfig.from_dict({**data, "env": {**data["env"], "n_envs": "8"}})
