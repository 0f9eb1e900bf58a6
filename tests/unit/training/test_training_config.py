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
    (lambda: ResidualConfig(base="pid"), "residual base must be one of"),
    (lambda: ResidualConfig(scale=0.0), "residual scale must be in"),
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
