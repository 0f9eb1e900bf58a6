"""bench/residual_training_speed.py trains both settings, times their phases and reports the ratio."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_residual_training_speed_bench_runs(tmp_path, compiled_kernels):
    out = tmp_path / "speed.json"
    cmd = [sys.executable, str(ROOT / "bench" / "residual_training_speed.py"), "--worlds", "2", "--steps", "8",
           "--serial-steps", "4", "--batch-size", "16", "--serial-batch-size", "16", "--gradient-steps", "1",
           "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(out.read_text())
    assert result["serial"]["vec_env"] == "DummyVecEnv" and result["batched"]["vec_env"] == "BatchedBaseVecEnv"
    assert result["batched"]["updates_per_env_step"] == 0.5 and result["serial"]["updates_per_env_step"] == 1
    for name, steps in (("serial", 4), ("batched", 8)):
        r = result[name]
        assert 0 < r["env_steps"] <= steps and r["env_steps_per_s"] > 0
        assert r["seconds"]["nmpc"] > 0 and r["seconds"]["sac_updates"] > 0
        assert sum(r["fraction"].values()) == pytest.approx(1.0)
    rates = [result[name]["env_steps_per_s"] for name in ("batched", "serial")]
    assert result["speedup"] == pytest.approx(rates[0] / rates[1])
