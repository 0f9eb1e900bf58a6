"""Each NMPC example runs end to end on a tiny budget and writes its figures and metrics."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = {
    "nmpc_rollout.py": ["trajectory_3d.png", "trajectory_2d.png", "distances.png", "rotor_rates.png", "slacks.png"],
    "follower_fov_comparison.py": ["trajectory_3d_linear.png", "slacks_fraction.png", "trajectory_2d_fraction.png"],
    "track_trajectory.py": ["trajectory_3d.png", "state_vs_reference.png", "distances.png"],
}


@pytest.mark.parametrize("script", sorted(EXAMPLES))
def test_example_runs(script, tmp_path):
    cmd = [sys.executable, str(ROOT / "examples" / script), "--max-steps", "8", "--horizon", "10", "--out",
           str(tmp_path)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in EXAMPLES[script] + ["metrics.json", "metrics.md"]:
        assert (tmp_path / name).stat().st_size > 0, name
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics


def test_speed_benchmark_runs(tmp_path):
    cmd = [sys.executable, str(ROOT / "bench" / "nmpc_speed.py"), "--max-steps", "15", "--ipopt-every", "10",
           "--out", str(tmp_path / "speed.json")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((tmp_path / "speed.json").read_text())
    assert result["rti"]["median_ms"] > 0 and result["ipopt"]["median_ms"] > 0
