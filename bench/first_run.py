"""The main job's first run against its second: cold caches (nothing compiled) vs warm.

    python bench/first_run.py [--runs 1] [-- extra arguments for the job]

Runs ``python examples/nmpc_rollout.py --out <tmp>`` (the README's first command) in a
subprocess with empty cache folders (``NUMBA_CACHE_DIR``: the simulator's numba kernels,
``UAVPE_CACHE_DIR``: the NMPC's gcc-compiled C), then again with the same folders, now filled.
Prints the wall time of each run, the ratio cold / warm, and the cold run's compile notices
(stderr) with their times. ``--runs`` repeats the pair (fresh folders each time) on a noisy
machine.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JOB = ROOT / "examples" / "nmpc_rollout.py"


def run_job(caches: Path, out: Path, extra: list[str]) -> tuple[float, str]:
    """Wall time [s] of one run of the job with its caches under ``caches``, and its stderr."""
    # PYTHONPATH: this checkout's packages, also where another one is installed in the environment
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(caches / "numba"), UAVPE_CACHE_DIR=str(caches / "casadi"),
               PYTHONPATH=path)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, str(JOB), "--out", str(out), *extra], cwd=ROOT, env=env,
                          capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"the job failed ({done.returncode}):\n{done.stderr}")
    return elapsed, done.stderr


def main(argv=None) -> list[tuple[float, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1, help="cold/warm pairs (default 1)")
    parser.add_argument("extra", nargs="*", help="arguments passed on to the job (after --)")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs must be >= 1 (got {args.runs})")
    pairs = []
    for i in range(args.runs):
        with tempfile.TemporaryDirectory(prefix="uavpe-first-run-") as tmp:
            tmp_path = Path(tmp)
            cold, notices = run_job(tmp_path, tmp_path / "out", args.extra)
            warm, _ = run_job(tmp_path, tmp_path / "out", args.extra)
        pairs.append((cold, warm))
        print(f"run {i + 1}: cold (empty caches) {cold:.1f} s, warm {warm:.1f} s, cold / warm {cold / warm:.1f} "
              f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
        for line in notices.splitlines():
            if line.startswith("uav_perception_env:") or line.startswith("nmpc_rollout:"):
                print("   ", line)
    return pairs


if __name__ == "__main__":
    main()
