"""bench/rl_throughput.py runs SB3 PPO and the lean PPO in one process and splits their wall time."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_rl_throughput_bench_runs_both_loops(tmp_path, compiled_kernels):
    out = tmp_path / "throughput.json"
    cmd = [sys.executable, str(ROOT / "bench" / "rl_throughput.py"), "--env", "UAVPerception/Follow-v0",
           "--sb3-steps", "4096", "--lean-steps", "4096", "--worlds", "128", "--threads", "1", "--json", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = {r["loop"]: r for r in json.loads(out.read_text())["rows"]}
    assert set(rows) == {"sb3_ppo", "lean_ppo"}
    assert rows["sb3_ppo"]["steps"] == 4096 and rows["sb3_ppo"]["worlds"] == 8
    assert rows["lean_ppo"]["steps"] == 4096 and rows["lean_ppo"]["worlds"] == 128
    for r in rows.values():
        parts = [r["env_s"], r["policy_s"], r["update_s"]]
        assert all(p > 0 for p in parts) and sum(parts) <= r["wall_s"] * 1.001
        assert r["steps_per_s"] == pytest.approx(r["steps"] / r["wall_s"])
    assert "| sb3_ppo | 8 |" in proc.stdout and "| lean_ppo | 128 |" in proc.stdout
