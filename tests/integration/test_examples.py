"""Each example runs end to end on a tiny budget and writes its figures and metrics."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = {
    "nmpc_rollout.py": ["trajectory_3d.png", "trajectory_2d.png", "distances.png", "rotor_rates.png", "slacks.png"],
    "follower_fov_comparison.py": ["trajectory_3d_linear.png", "slacks_fraction.png", "trajectory_2d_fraction.png"],
    "track_trajectory.py": ["trajectory_3d.png", "state_vs_reference.png", "distances.png"],
}


@pytest.mark.parametrize("script", sorted(EXAMPLES))
def test_example_runs(script, tmp_path, compiled_kernels):
    cmd = [sys.executable, str(ROOT / "examples" / script), "--max-steps", "8", "--horizon", "10", "--out",
           str(tmp_path)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in EXAMPLES[script] + ["metrics.json", "metrics.md"]:
        assert (tmp_path / name).stat().st_size > 0, name
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics


def test_quickstart_hovers_and_writes_a_frame(tmp_path, compiled_kernels):
    """examples/quickstart.py: 0.3 s of the hover command on FollowObstacles-v0 keeps the quad near its
    start (the origin), not terminated, and writes the env's rgb_array frame."""
    import matplotlib.image as mpimg

    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import quickstart
    finally:
        sys.path.pop(0)
    summary = quickstart.main(["--seconds", "0.3", "--out", str(tmp_path)])
    assert summary["steps"] == 20
    assert summary["termination_reason"] == ""
    assert np.linalg.norm(summary["final_position"]) < 0.05
    assert 0.0 <= summary["target_in_view_fraction"] <= 1.0
    frame = mpimg.imread(tmp_path / "trajectory.png")
    assert frame.ndim == 3 and frame.shape[0] >= 400 and frame.shape[1] >= 500


def test_speed_benchmark_runs(tmp_path, compiled_kernels):
    cmd = [sys.executable, str(ROOT / "bench" / "nmpc_speed.py"), "--max-steps", "15", "--ipopt-every", "10",
           "--out", str(tmp_path / "speed.json")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((tmp_path / "speed.json").read_text())
    assert result["rti"]["median_ms"] > 0 and result["ipopt"]["median_ms"] > 0
