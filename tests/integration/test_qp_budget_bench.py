"""bench/qp_budget.py flies the same episode with and without an iteration budget per QP, and reports what the budget
stopped: with a tight budget QPs stop at the cap and are still applied (within the RTI's residual acceptance), none
does with the defaults, and the episodes' rows pair up for ``uavpe report``."""

import csv
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(tmp_path, *args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, str(ROOT / "bench" / "qp_budget.py"), *args], capture_output=True,
                          text=True, timeout=600, cwd=tmp_path, env=env)


def test_budget_stops_qps_at_the_cap_and_pairs_the_episodes(tmp_path, compiled_kernels):
    out = tmp_path / "budget"
    proc = _run(tmp_path, "--max-iter", "3", "--ids", "UAVPerception/FollowObstacles-v0", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    qp = {row["policy"]: row for row in csv.DictReader(open(out / "qp.csv"))}
    assert set(qp) == {"nmpc", "nmpc_budget3"}
    default, budget = qp["nmpc"], qp["nmpc_budget3"]
    assert int(default["qp_capped"]) == 0  # the default cap (30) is not reached on the thesis scenario
    assert int(budget["qp_capped"]) > 100  # the median QP there takes 5 iterations
    assert 0 < int(budget["qp_capped_applied"]) <= int(budget["qp_capped"])
    statuses = dict(item.split("=") for item in budget["statuses"].split(";"))
    assert int(statuses["max_iterations"]) == int(budget["qp_capped"])
    assert sum(int(v) for v in statuses.values()) == int(budget["steps"]) == 800
    episodes = list(csv.DictReader(open(out / "episodes.csv")))
    assert [(e["policy"], e["seed"]) for e in episodes] == [("nmpc", "0"), ("nmpc_budget3", "0")]
    assert "| FollowObstacles-v0 | nmpc_budget3 | 1 | 0 |" in (out / "budget.md").read_text()


def test_a_budget_at_or_above_the_default_cap_is_refused(tmp_path):
    proc = _run(tmp_path, "--max-iter", "30", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "--max-iter must lie in [1, 29]" in proc.stderr
