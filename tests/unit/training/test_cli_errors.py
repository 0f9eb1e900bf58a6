"""Bad ``uavpe`` invocations: one line naming the key, the expected type and the allowed values, exit code 2,
before any work is done (in-process: ``main(argv)``)."""

import pytest

from training import benchmark as benchmark_module
from training import evaluate as evaluate_module
from training.cli import build_parser, main

FOLLOW = ["--env", "UAVPerception/Follow-v0"]

BAD = [
    # (argv, what the one line says)
    (["train", "--set", "nope.x=3", "--out", "r"], "unknown config field 'nope.x'"),
    (["train", "--set", "sac.batch_sise=3", "--out", "r"], "did you mean sac.batch_size"),
    (["train", "--set", "env.normalize_obs=maybe", "--timesteps", "100", "--out", "r"],
     "env.normalize_obs must be a bool (true or false) (got 'maybe')"),
    (["train", "--set", "ppo.n_steps=1.5", "--out", "r"], "ppo.n_steps must be an integer (got '1.5')"),
    (["train", "--set", "ppo.net_arch=[16,x]", "--out", "r"], "ppo.net_arch must be a list of integers"),
    (["train", "--set", "residual.base=pid", "--out", "r"], "residual.base must be one of ('nmpc',"),
    (["train", "--set", "sac.ent_coef=auto_x", "--algo", "sac", "--out", "r"], "sac.ent_coef must be a number > 0"),
    (["train", "--set", "ppo.batch_size=0", "--out", "r"], "ppo.batch_size must be > 0"),
    (["train", "--set", "sac.batch_size", "--out", "r"], "argument --set: must look like FIELD=VALUE"),
    (["train", "--set", "seed=1", "--set", "seed=2", "--out", "r"], "--set seed is given twice"),
    (["train", "--timesteps", "100", "--out", "r"], "total_timesteps must be at least one rollout of 4096 env steps"),
    (["train", "--timesteps", "0", "--out", "r"], "argument --timesteps: must be an integer >= 1 (got '0')"),
    (["train", "--seed", "-1", "--out", "r"], "argument --seed: must be an integer >= 0"),
    (["train", "--hover-band", "5", "--out", "r"], "env.hover_band must be in (0, 2] or null"),
    (["train", "--algo", "dqn", "--out", "r"], "argument --algo: invalid choice: 'dqn'"),
    (["train", "--env", "UAVPerception/Nope-v0", "--out", "r"], "env_id must be a registered id"),
    (["train", "--init-model", "missing.zip", "--out", "r"], "--init-model must be a saved model .zip"),
    (["evaluate", "--policy", "geometric", *FOLLOW, "--seeds", "a:b", "--out", "x"], "seeds must look like"),
    (["evaluate", "--policy", "pid", *FOLLOW, "--out", "x"], "policy must be one of ('nmpc',"),
    (["evaluate", "--policy", "missing.zip", *FOLLOW, "--out", "x"], "model must be a saved .zip or a run directory"),
    (["evaluate", "--policy", "geometric", *FOLLOW, "--env-kwargs", "[1]", "--out", "x"],
     "argument --env-kwargs: must be a JSON object"),
    (["evaluate", "--policy", "geometric", *FOLLOW, "--env-kwargs", "{x", "--out", "x"],
     "argument --env-kwargs: must be a JSON object"),
    (["benchmark", "--policy", "geometric", *FOLLOW, "--reference", "nmpc", "--out", "x"],
     "--reference must be one of the policy labels ['geometric']"),
    (["benchmark", "--policy", "a=geometric", "--policy", "a=hover", *FOLLOW, "--out", "x"],
     "--policy a is given twice"),
    (["benchmark", "--policy", "geometric", *FOLLOW, "--run", "r=no_such_run", "--out", "x"],
     "run 'r' must be a training run directory"),
    (["benchmark", "--policy", "geometric", *FOLLOW, "--run", "r", "--out", "x"],
     "argument --run: must look like LABEL=RUN_DIR"),
    (["benchmark", "--policy", "geometric", *FOLLOW, "--num-cpus", "2", "--out", "x"], "--num-cpus is for a local Ray"),
    (["benchmark", "--policy", "geometric", *FOLLOW, "--ray", "--num-cpus", "0", "--out", "x"],
     "argument --num-cpus: must be an integer >= 1"),
    (["benchmark", "--policy", "nmpc", *FOLLOW, "--ray", "--worlds", "4", "--out", "x"],
     "--worlds and --threads batch the episodes in this process"),
    (["evaluate", "--policy", "nmpc", *FOLLOW, "--worlds", "0", "--out", "x"],
     "argument --worlds: must be an integer >= 1"),
    (["benchmark", "--policy", "nmpc", *FOLLOW, "--threads", "x", "--out", "x"],
     "argument --threads: must be an integer >= 1"),
    (["train", "--residual", "--set", "residual.base_threads=0", "--out", "r"],
     "residual.base_threads must be an integer >= 1 or null (got 0)"),
    (["train", "--residual", "--set", "residual.batch_base=sometimes", "--out", "r"],
     "residual.batch_base must be a bool (true or false)"),
    (["report", "--episodes", "missing.csv", "--out", "x"], "--episodes must be an episodes.csv file"),
    (["report", "--episodes", "missing.csv", "--pool", "p", "--out", "x"], "argument --pool: must look like"),
    (["report", "--episodes", "not_episodes.csv", "--out", "x"],
     "--episodes must be an episodes.csv written by evaluate or benchmark"),
    (["sweep", "--grid", "ppo.learning_rate=1e-4,fast", "--out", "s"],
     "ppo.learning_rate must be a number (got 'fast')"),
    (["sweep", "--algo", "sac", "--residual", "--grid", "residual.base=nmpc,pid", "--out", "s"],
     "residual.base must be one of"),
    (["sweep", "--grid", "ppo.nope=1,2", "--out", "s"], "unknown config field 'ppo.nope'"),
]


@pytest.mark.parametrize("argv, message", BAD, ids=[" ".join(argv[:4]) for argv, _ in BAD])
def test_bad_invocation_is_one_line_and_exit_code_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "not_episodes.csv").write_text("a,b\n1,2\n")

    def no_rollouts(*args, **kwargs):
        raise AssertionError("bad input must be refused before any rollout")

    monkeypatch.setattr(evaluate_module, "evaluate", no_rollouts)
    monkeypatch.setattr(benchmark_module, "evaluate", no_rollouts)
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"uavpe {argv[0]}: error: ")
    assert [p.name for p in tmp_path.iterdir()] == ["not_episodes.csv"], "a refused invocation writes nothing"


def test_benchmark_refuses_a_run_without_evaluations_before_its_rollouts(tmp_path, capsys, monkeypatch):
    run = tmp_path / "run"
    (run / "eval").mkdir(parents=True)  # a run trained with eval_freq 0 has no evaluations.npz
    monkeypatch.setattr(benchmark_module, "evaluate", lambda *a, **k: pytest.fail("rollouts ran"))
    with pytest.raises(SystemExit) as exc:
        main(["benchmark", "--policy", "geometric", *FOLLOW, "--run", f"r={run}", "--out", str(tmp_path / "b")])
    assert exc.value.code == 2
    assert f"run 'r' has no periodic evaluations (no {run / 'eval' / 'evaluations.npz'})" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_values_are_parsed_by_the_field_types():
    parser = build_parser()
    args = parser.parse_args(["sweep", "--algo", "sac", "--residual", "--grid", "residual.base=nmpc,geometric",
                              "--grid", "sac.net_arch=[16,16],[32,32]", "--out", "s"])
    assert args.grids == [("residual.base", ["nmpc", "geometric"]), ("sac.net_arch", [(16, 16), (32, 32)])]
    sets = ["env.normalize_obs=false", "sac.ent_coef=0.1", "sac.ent_coef=auto", "env.hover_band=none",
            "total_timesteps=1e5", "out=123", 'env.env_kwargs={"max_obstacles": 2}']
    args = parser.parse_args(["train", "--out", "r", *(x for s in sets for x in ("--set", s))])
    assert args.overrides == [("env.normalize_obs", False), ("sac.ent_coef", 0.1), ("sac.ent_coef", "auto"),
                              ("env.hover_band", None), ("total_timesteps", 100_000), ("out", "123"),
                              ("env.env_kwargs", {"max_obstacles": 2})]


def test_version_and_help_text(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("uavpe 0.")
    with pytest.raises(SystemExit):
        main(["benchmark", "--help"])
    out = capsys.readouterr().out
    assert "95 % stratified" in " ".join(out.split()) and "%%" not in out
