"""What an iteration budget per QP changes in closed loop: the NMPC with ``RiccatiSettings(max_iter=K)`` against
the defaults (``max_iter=30``), on the same episodes.

The RTI applies a QP stopped at its iteration cap when its primal residual is within
``RTIOptions.accept_primal_residual`` (5e-2; otherwise the fallback ladder acts), so a budget bounds the slowest
steps' QP (``bench/nmpc_speed.py --qp-max-iter K``: the p99 of a step) at the price of an inexact QP solution on
the steps that reach it. This script measures that price: per id and scenario seed, one episode with each setting
(the thesis NMPC, ``NMPCPolicy.from_env``); per episode the benchmark's metrics (``training.evaluate``: in view,
distance error, closest approach, violations, early ends), the QPs stopped at the cap and whether they were
applied, the fallback rungs, and the step's thread CPU time (median, p99). Writes ``episodes.csv`` (the
benchmark's columns, labels ``nmpc`` and ``nmpc_budget<K>``, so ``uavpe report --episodes OUT/episodes.csv
--reference nmpc`` gives the paired differences), ``qp.csv`` (the QP outcomes per episode) and ``budget.md``.

    python bench/qp_budget.py                                     # K = 7; nominal ids seed 0, randomized 200-249
    python bench/qp_budget.py --max-iter 7 --seeds 200:220 --workers 2 --out results/qp_budget
"""

from __future__ import annotations

import argparse
import collections
import csv
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not the installed one

import uav_perception_env  # noqa: E402, F401  (registers the ids)
from bench.nmpc_robustness import seed_range  # noqa: E402  (the bench folder as a namespace package)
from controllers import NMPCConfig, NMPCPolicy, RiccatiSettings, RTIOptions  # noqa: E402
from training.evaluate import EpisodeSums  # noqa: E402

NOMINAL_IDS = ("UAVPerception/Follow-v0", "UAVPerception/FollowObstacles-v0", "UAVPerception/TrackTrajectory-v0")
RANDOM_IDS = ("UAVPerception/FollowRandom-v0", "UAVPerception/FollowObstaclesRandom-v0",
              "UAVPerception/TrackTrajectoryRandom-v0")
OUT = Path(__file__).resolve().parents[1] / "results" / "qp_budget"


def play(env_id: str, max_iter: int, seeds: list[int]) -> tuple[list[dict], list[dict]]:
    """One episode per seed of the thesis NMPC with the QP's ``max_iter``; (benchmark rows, QP rows)."""
    label = "nmpc" if max_iter == RiccatiSettings().max_iter else f"nmpc_budget{max_iter}"
    env = gym.make(env_id)
    config = NMPCConfig(rti=RTIOptions(riccati=RiccatiSettings(max_iter=max_iter)))
    policy = NMPCPolicy.from_env(env, config)
    rows, qp_rows = [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        policy.reset({**info, "episode_seed": int(seed)})
        sums = EpisodeSums(info["scenario"])
        statuses: collections.Counter = collections.Counter()
        rungs: collections.Counter = collections.Counter()
        capped = capped_applied = 0
        cpu_ms = []
        while True:
            wall, cpu = time.perf_counter(), time.thread_time()
            action, _ = policy.predict(obs)
            cpu_ms.append(1e3 * (time.thread_time() - cpu))
            dt = time.perf_counter() - wall
            li = policy.last_info
            statuses[li["status"]] += 1
            rungs[li["fallback"]] += 1
            if li["status"] == "max_iterations":
                capped += 1
                capped_applied += bool(li["accepted"])
            obs, reward, terminated, truncated, info = env.step(action)
            sums.add(reward, info, dt)
            if terminated or truncated:
                break
        rows.append(sums.metrics(label, env_id, seed, terminated, info).as_row())
        steady = np.asarray(cpu_ms[1:])  # the first step runs extra SQP iterations from a hover guess
        qp_rows.append({"policy": label, "env_id": env_id, "seed": seed, "steps": sums.steps,
                        "early_end": int(terminated), "qp_capped": capped, "qp_capped_applied": capped_applied,
                        "statuses": ";".join(f"{k}={v}" for k, v in sorted(statuses.items())),
                        "fallbacks": ";".join(f"{k}={v}" for k, v in sorted(rungs.items()) if k != "none"),
                        "cpu_median_ms": round(float(np.median(steady)), 4),
                        "cpu_p99_ms": round(float(np.percentile(steady, 99)), 4)})
        r = qp_rows[-1]
        print(f"{label} {env_id.split('/')[-1]} seed {seed}: {r['steps']} steps, early end {r['early_end']}, "
              f"capped {capped} (applied {capped_applied}), fallbacks {r['fallbacks'] or '-'}, "
              f"cpu p99/median {r['cpu_p99_ms'] / r['cpu_median_ms']:.2f}", flush=True)
    env.close()
    return rows, qp_rows


def table(qp_rows: list[dict], episode_rows: list[dict]) -> str:
    """Markdown: per id and setting, episodes, early ends, QPs capped and applied, fallback steps, in view and
    closest approach (means over the episodes), the step's CPU p99 / median (pooled steps' per-episode medians)."""
    lines = ["| id | NMPC | episodes | early ends | QPs at the cap (applied) of steps | fallback steps "
             "| in view (mean) | closest approach [m] (min) | step CPU median [ms] | p99 / median (episode median) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    keys = list(dict.fromkeys((r["env_id"], r["policy"]) for r in qp_rows))
    for env_id, label in keys:
        group = [r for r in qp_rows if (r["env_id"], r["policy"]) == (env_id, label)]
        eps = [r for r in episode_rows if (r["env_id"], r["policy"]) == (env_id, label)]
        rungs: collections.Counter = collections.Counter()
        for r in group:
            for item in filter(None, r["fallbacks"].split(";")):
                k, v = item.split("=")
                rungs[k] += int(v)
        ratio = np.median([r["cpu_p99_ms"] / r["cpu_median_ms"] for r in group])
        lines.append(
            f"| {env_id.split('/')[-1]} | {label} | {len(group)} | {sum(r['early_end'] for r in group)} "
            f"| {sum(r['qp_capped'] for r in group)} ({sum(r['qp_capped_applied'] for r in group)}) of "
            f"{sum(r['steps'] for r in group)} | {', '.join(f'{k} {v}' for k, v in sorted(rungs.items())) or '-'} "
            f"| {np.mean([e['in_view_fraction'] for e in eps]):.3f} "
            f"| {min(e['min_obstacle_distance'] for e in eps):.3f} "
            f"| {np.median([r['cpu_median_ms'] for r in group]):.3f} | {ratio:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--max-iter", type=int, default=7, help="the budget K (iterations per QP; default 7)")
    parser.add_argument("--seeds", type=seed_range, default=seed_range("200:250"),
                        help="scenario seeds of the randomized ids, start:stop (default 200:250)")
    parser.add_argument("--nominal-seeds", type=seed_range, default=seed_range("0:1"),
                        help="scenario seeds of the nominal ids (default 0:1: their scenario is fixed)")
    parser.add_argument("--ids", nargs="+", default=[*NOMINAL_IDS, *RANDOM_IDS], help="env ids (default: all six)")
    parser.add_argument("--workers", type=int, default=1, help="processes (default: 1)")
    parser.add_argument("--out", type=Path, default=OUT, help="output folder (default: results/qp_budget)")
    args = parser.parse_args(argv)
    if not (1 <= args.max_iter < RiccatiSettings().max_iter):
        parser.error(f"--max-iter must lie in [1, {RiccatiSettings().max_iter - 1}] (got {args.max_iter})")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1 (got {args.workers})")
    jobs = []
    for env_id in args.ids:
        seeds = list(args.nominal_seeds if env_id in NOMINAL_IDS else args.seeds)
        groups = [seeds[i::args.workers] for i in range(args.workers)] if args.workers > 1 else [seeds]
        for max_iter in (RiccatiSettings().max_iter, args.max_iter):
            jobs += [(env_id, max_iter, g) for g in groups if g]
    if args.workers == 1:
        results = [play(*job) for job in jobs]
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(play, *zip(*jobs, strict=True)))
    rows = sorted((r for res in results for r in res[0]), key=lambda r: (r["env_id"], r["policy"] != "nmpc", r["seed"]))
    qp_rows = sorted((r for res in results for r in res[1]),
                     key=lambda r: (r["env_id"], r["policy"] != "nmpc", r["seed"]))
    args.out.mkdir(parents=True, exist_ok=True)
    for name, data in (("episodes.csv", rows), ("qp.csv", qp_rows)):
        with open(args.out / name, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(data[0]))
            writer.writeheader()
            writer.writerows(data)
    text = (f"QP iteration budget K = {args.max_iter} against the defaults (30), thesis NMPC; randomized ids seeds "
            f"{args.seeds.start}-{args.seeds.stop - 1}, nominal ids seeds {args.nominal_seeds.start}-"
            f"{args.nominal_seeds.stop - 1}.\n\n" + table(qp_rows, rows))
    (args.out / "budget.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
