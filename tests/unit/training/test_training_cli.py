"""The ``uavpe`` command line: --help of every subcommand, a tiny train then evaluate (errors:
``test_cli_errors.py``)."""

import json
import subprocess
import sys

import pytest

from training.cli import build_parser, main


@pytest.mark.parametrize("command", ["train", "evaluate", "benchmark", "report", "sweep"])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert f"usage: uavpe {command}" in capsys.readouterr().out


def test_console_script_help():
    out = subprocess.run([sys.executable, "-m", "training.cli", "--help"], capture_output=True, text=True, check=True)
    assert "train" in out.stdout and "benchmark" in out.stdout


def test_train_then_evaluate_then_benchmark(tmp_path, capsys):
    run = tmp_path / "run"
    code = main(["train", "--algo", "ppo", "--env", "UAVPerception/Follow-v0", "--timesteps", "200", "--seed", "0",
                 "--out", str(run), "--n-envs", "2", "--eval-freq", "128", "--eval-episodes", "1",
                 "--max-episode-steps", "50", "--set", "ppo.n_steps=64", "--set", "ppo.batch_size=64",
                 "--set", "ppo.net_arch=[16,16]", "--no-progress"])
    assert code == 0
    assert (run / "final_model.zip").exists() and (run / "vecnormalize.pkl").exists()
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["ppo"]["n_steps"] == 64 and cfg["env"]["n_envs"] == 2 and cfg["total_timesteps"] == 200
    # PPO learns in whole rollouts of 64 x 2 steps: 200 is rounded up to 256, and says so.
    captured = capsys.readouterr()
    assert "training 256 env steps" in captured.err and "(256 steps" in captured.out
    ev = tmp_path / "eval"
    assert main(["evaluate", "--policy", str(run / "final_model.zip"), "--env", "UAVPerception/Follow-v0",
                 "--seeds", "0,1", "--out", str(ev), "--max-steps", "30"]) == 0
    assert (ev / "episodes.csv").exists() and (ev / "summary.md").exists()
    bench = tmp_path / "bench"
    assert main(["benchmark", "--policy", f"ppo={run}", "--policy", "geometric", "--env", "UAVPerception/Follow-v0",
                 "--seeds", "0:2", "--out", str(bench), "--reference", "geometric", "--run", f"ppo={run}",
                 "--max-steps", "30", "--resamples", "100"]) == 0
    for name in ("episodes.csv", "summary.json", "summary.csv", "summary.md", "metrics.png", "learning_curves.png"):
        assert (bench / name).exists(), name
    assert "Paired differences to `geometric`" in (bench / "summary.md").read_text()
    # report re-aggregates the episodes without rollouts, to the same numbers.
    again = tmp_path / "again"
    assert main(["report", "--episodes", str(bench / "episodes.csv"), "--out", str(again), "--reference", "geometric",
                 "--resamples", "100"]) == 0
    first = json.loads((bench / "summary.json").read_text())["policies"]
    second = json.loads((again / "summary.json").read_text())["policies"]
    assert second["geometric"]["return"]["point"] == pytest.approx(first["geometric"]["return"]["point"])
    assert second["ppo"]["terminated"] == first["ppo"]["terminated"]
    # a pool of one member is that member, under its own label
    pooled = tmp_path / "pooled"
    assert main(["report", "--episodes", str(bench / "episodes.csv"), "--out", str(pooled), "--reference", "geometric",
                 "--resamples", "100", "--pool", "ppo_runs=ppo"]) == 0
    third = json.loads((pooled / "summary.json").read_text())["policies"]
    assert third["ppo_runs"]["return"]["point"] == pytest.approx(first["ppo"]["return"]["point"])
    # --base: the table of a policy minus the policy it acts on (here a pool against geometric)
    based = tmp_path / "based"
    assert main(["report", "--episodes", str(bench / "episodes.csv"), "--out", str(based), "--resamples", "100",
                 "--pool", "ppo_runs=ppo", "--base", "ppo_runs=geometric"]) == 0
    fourth = json.loads((based / "summary.json").read_text())
    assert fourth["bases"] == {"ppo_runs": "geometric"} and not fourth["differences"]
    ret = fourth["base_differences"]["ppo_runs"]["return"]["point"]
    assert ret == pytest.approx(first["ppo"]["return"]["point"] - first["geometric"]["return"]["point"], abs=1e-6)
    assert "| ppo_runs | geometric |" in (based / "summary.md").read_text()


def test_parser_defaults():
    args = build_parser().parse_args(["train", "--residual", "--out", "x"])
    assert args.algo is None and args.base == "nmpc" and args.residual
