"""The Ray Tune sweep on a local 2-CPU Ray (skipped only where the optional extra is absent)."""

import json

import pytest

pytest.importorskip("ray")

from training.sweep import run_sweep, trial_name  # noqa: E402


def test_trial_names():
    assert trial_name(0, {}) == "seed0"
    assert trial_name(1, {"ppo.learning_rate": 0.001}) == "seed1-ppo.learning_rate=0.001"


@pytest.mark.slow
def test_sweep_over_seeds_and_a_grid(tmp_path):
    rows = run_sweep("ppo", "UAVPerception/Follow-v0", [0, 1], 128, tmp_path, grid={"ppo.learning_rate": [1e-3]},
                     num_cpus=2, ppo__n_steps=64, ppo__batch_size=64, ppo__n_epochs=1, ppo__net_arch=[16, 16],
                     env__n_envs=2, eval_freq=64, eval_episodes=1, checkpoint_freq=0, env__max_episode_steps=40)
    assert sorted(r["seed"] for r in rows) == [0, 1]
    for r in rows:
        assert r["timesteps"] >= 128
        assert r["final_eval_return"] is not None
        cfg = json.loads((tmp_path / trial_name(r["seed"], {"ppo.learning_rate": 1e-3}) / "config.json").read_text())
        assert cfg["seed"] == r["seed"] and cfg["ppo"]["learning_rate"] == 1e-3
        assert (tmp_path / trial_name(r["seed"], {"ppo.learning_rate": 1e-3}) / "final_model.zip").exists()


def test_bad_sweep_input(tmp_path):
    with pytest.raises(ValueError, match="seeds must name at least one seed"):
        run_sweep("ppo", "UAVPerception/Follow-v0", [], 128, tmp_path)
    with pytest.raises(ValueError, match="unknown config field"):
        run_sweep("ppo", "UAVPerception/Follow-v0", [0], 128, tmp_path, grid={"ppo.nope": [1]})
