"""bench/params_training_speed.py trains both settings, times their phases and reports the ratio."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "bench"))
from params_training_speed import PROFILED  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.slow
def test_params_training_speed_bench_runs(tmp_path):
    out = tmp_path / "speed.json"
    cmd = [sys.executable, str(ROOT / "bench" / "params_training_speed.py"), "--worlds", "2", "--hold", "5",
           "--steps", "10", "--residual-steps", "2", "--batch-size", "4", "--residual-batch-size", "4",
           "--gradient-steps", "2", "--learning-starts", "4", "--settings", "residual,params,params_1x1024",
           "--profile", "--profile-steps", "4",
           "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(out.read_text())
    assert result["residual"]["vec_env"] == "DummyVecEnv" and result["params"]["vec_env"] == "ParamsVecEnv"
    assert result["params"]["updates_per_env_step"] == pytest.approx(0.2)
    assert result["residual"]["updates_per_env_step"] == 1
    # The params window is whole steps of all worlds: one step of 2 worlds x 5 control steps.
    assert result["params"]["env_steps"] == 10
    # The lever: one update of 1024 per step of all worlds instead of 2 of 4.
    assert result["params_1x1024"]["updates_per_env_step"] == pytest.approx(0.1)
    assert result["params_1x1024"]["batch_size"] == 1024
    for name in ("residual", "params", "params_1x1024"):
        r = result[name]
        assert r["env_steps_per_s"] > 0
        assert r["seconds"]["nmpc"] > 0 and r["seconds"]["sac_updates"] > 0
        assert sum(r["fraction"].values()) == pytest.approx(1.0)
    # The solve profile: one row per profiled (env, base), three timed solves each (the first left out).
    assert [(p["env_id"], p["base"]) for p in result["profile"]] == [p[:2] for p in PROFILED]
    for p in result["profile"]:
        assert p["steps"] == 3 and p["qp_iterations_mean"] >= 1 and 0 < p["qp_median_ms"] <= p["median_ms"]
    rates = [result[name]["env_steps_per_s"] for name in ("params", "residual")]
    assert result["speedup"]["params"] == pytest.approx(rates[0] / rates[1])
