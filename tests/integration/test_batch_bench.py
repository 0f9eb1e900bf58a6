"""bench/batch_nmpc.py runs, checks the batch against the sequential policies, and reports its rates."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_batch_benchmark_runs(tmp_path, compiled_kernels):
    out = tmp_path / "batch.json"
    cmd = [sys.executable, str(ROOT / "bench" / "batch_nmpc.py"), "--num-worlds", "2", "--threads", "1", "2",
           "--steps", "4", "--horizon", "10", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(out.read_text())
    assert result["steps"] == 3 and set(result["speedup"]) == {"1", "2"}
    assert all(v > 0 for v in result["solves_per_second"].values())
