"""What the slowest 1 % of RTI steps are made of: QP iterations, QP and linearisation time, Python, preemption.

    python bench/step_tail.py                        # FollowObstacles-v0 seed 0, N = 50, fast() warm-started QP
    python bench/step_tail.py --defaults             # the QP's default settings

One episode; per step (the first one, with its SQP iterations, skipped): wall and thread CPU time of
``NMPCPolicy.predict``, thread CPU inside the Riccati QP and the compiled linearisation, the rest
(Python and the small glue calls), QP iterations, the thread's minor page faults and involuntary
context switches (``getrusage(RUSAGE_THREAD)``), garbage collections. The slowest 1 % (by wall and by
thread CPU) is compared with the middle half, and p99 / median is given per QP iteration count and for
the steps no other process preempted.
"""

from __future__ import annotations

import argparse
import gc
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not the installed one

import uav_perception_env  # noqa: E402, F401
from controllers import NMPCConfig, NMPCPolicy, RTIOptions  # noqa: E402
from controllers.riccati import RiccatiSettings  # noqa: E402

COLUMNS = ("wall", "cpu", "qp", "lin", "iterations", "faults", "preempted", "gc")


class ThreadCPU:
    """Thread CPU time inside one wrapped callable, reset per step."""

    def __init__(self, owner: object, attr: str) -> None:
        self.seconds = 0.0
        fun = getattr(owner, attr)

        def timed(*args):
            c0 = time.thread_time()
            out = fun(*args)
            self.seconds += time.thread_time() - c0
            return out

        setattr(owner, attr, timed)


def run(env_id: str, seed: int, horizon: int, defaults: bool) -> np.ndarray:
    """One episode; a row per step with :data:`COLUMNS`."""
    env = gym.make(env_id)
    settings = RiccatiSettings() if defaults else replace(RiccatiSettings.fast(), warm_start=True)
    policy = NMPCPolicy.from_env(env, NMPCConfig(rti=RTIOptions(riccati=settings)), horizon=horizon)
    solver = policy.solver
    if getattr(solver.stage, "_native", None) is None or not hasattr(solver.backend, "_solve_c"):
        raise SystemExit("needs gcc and the Riccati backend (the compiled calls are what is timed)")
    qp, lin = ThreadCPU(solver.backend, "_solve_c"), ThreadCPU(solver.stage._native, "_fun")
    collections = [0]
    gc.callbacks.append(lambda phase, info: collections.__setitem__(0, collections[0] + (phase == "start")))
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    rows = []
    while True:
        qp.seconds = lin.seconds = 0.0
        g0, r0 = collections[0], resource.getrusage(resource.RUSAGE_THREAD)
        t0, c0 = time.perf_counter(), time.thread_time()
        action, _ = policy.predict(obs)
        c1, t1 = time.thread_time(), time.perf_counter()
        r1 = resource.getrusage(resource.RUSAGE_THREAD)
        rows.append((t1 - t0, c1 - c0, qp.seconds, lin.seconds, policy.last_info["qp_iterations"],
                     r1.ru_minflt - r0.ru_minflt, r1.ru_nivcsw - r0.ru_nivcsw, collections[0] - g0))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    env.close()
    return np.array(rows[1:], dtype=float)


def report(R: np.ndarray) -> str:
    c = dict(zip(COLUMNS, R.T, strict=True))
    wall, cpu = c["wall"], c["cpu"]
    python = cpu - c["qp"] - c["lin"]
    ratio = lambda v: np.percentile(v, 99) / np.median(v)  # noqa: E731
    lines = [f"{len(R)} steps; p99/median: wall {ratio(wall):.2f}x (median {1e3 * np.median(wall):.2f} ms), "
             f"thread CPU {ratio(cpu):.2f}x (median {1e3 * np.median(cpu):.2f} ms)", "",
             "| mean over | wall ms | thread CPU ms | QP ms | linearisation ms | rest (Python) ms | QP iterations | "
             "page faults | preemptions | gc runs |", "|---|---|---|---|---|---|---|---|---|---|"]
    middle = (cpu > np.percentile(cpu, 25)) & (cpu < np.percentile(cpu, 75))
    for label, mask in (("slowest 1 % by wall", wall >= np.percentile(wall, 99)),
                        ("slowest 1 % by thread CPU", cpu >= np.percentile(cpu, 99)), ("middle half", middle)):
        v = [1e3 * wall[mask].mean(), 1e3 * cpu[mask].mean(), 1e3 * c["qp"][mask].mean(), 1e3 * c["lin"][mask].mean(),
             1e3 * python[mask].mean()]
        lines.append(f"| {label} ({mask.sum()}) | " + " | ".join(f"{x:.3f}" for x in v) + " | " +
                     " | ".join(f"{c[k][mask].mean():.2f}" for k in ("iterations", "faults", "preempted", "gc")) + " |")
    lines.append("")
    for k in np.unique(c["iterations"]).astype(int):
        m = c["iterations"] == k
        if m.sum() >= 20:
            lines.append(f"{k} QP iterations: {m.sum()} steps, thread CPU median {1e3 * np.median(cpu[m]):.2f} ms, "
                         f"p99 {1e3 * np.percentile(cpu[m], 99):.2f} ms ({ratio(cpu[m]):.2f}x)")
    quiet = c["preempted"] == 0
    if quiet.sum() >= 20:
        lines.append(f"steps no other process preempted: {quiet.sum()}; p99/median wall {ratio(wall[quiet]):.2f}x, "
                     f"thread CPU {ratio(cpu[quiet]):.2f}x")
    return "\n".join(lines)


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="UAVPerception/FollowObstacles-v0")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--horizon", type=int, default=50)
    parser.add_argument("--defaults", action="store_true", help="the QP's default settings (default: fast(), warm)")
    args = parser.parse_args(argv)
    text = report(run(args.env_id, args.seed, args.horizon, args.defaults))
    print(text)
    return text


if __name__ == "__main__":
    main()
