"""Early ends of the NMPCs under model mismatch: per randomized id and NMPC, over scenario seeds.

For each id (default: the three randomized ids, ``realism="robustness"``) and each NMPC base
(``training.config.NMPC_BASES``: the thesis's ``nmpc`` and ``nmpc_offset_free``), one episode per
scenario seed; counted: episodes that ended early by ``termination_reason``, the QP statuses and
the fallback rungs over all steps, and the episodes in which the ``recover`` rung flew. Writes
``results/nmpc_robustness/robustness.md`` (the table of docs/nmpc.md, "Robustness") and
``episodes.csv`` (one row per episode).

Usage::

    python bench/nmpc_robustness.py --seeds 200:250          # the held-out count (docs/nmpc.md)
    python bench/nmpc_robustness.py --seeds 0:5 --ids UAVPerception/FollowObstaclesRandom-v0 --no-plan-check
    python bench/nmpc_robustness.py --seeds 200:250 --workers 8   # episodes in 8 processes
    python bench/nmpc_robustness.py --seeds 250:275 --fast-qp     # RiccatiSettings.fast() (opt-in QP start)
    python bench/nmpc_robustness.py --seeds 100:125 --warm-qp     # RiccatiSettings(warm_start=True)
    python bench/nmpc_robustness.py --seeds 300:350 --terminal-velocity 10 --arena-check 2  # "Arena exits"
"""

from __future__ import annotations

import argparse
import collections
import csv
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np

import uav_perception_env  # noqa: F401  (registers the ids)
from controllers import NMPCConfig, NMPCPolicy, RiccatiSettings, RTIOptions
from controllers.plan_check import ArenaCheck, PlanCheck
from controllers.weights import get_weights, task_preset
from training.config import NMPC_BASES

RANDOM_IDS = ("UAVPerception/FollowRandom-v0", "UAVPerception/FollowObstaclesRandom-v0",
              "UAVPerception/TrackTrajectoryRandom-v0")
DEFAULT_NMPCS = ("nmpc", "nmpc_offset_free")
OUT = Path(__file__).resolve().parents[1] / "results" / "nmpc_robustness"


def seed_range(text: str) -> range:
    """``"a:b"`` -> range(a, b) (b excluded)."""
    try:
        lo, hi = (int(v) for v in text.split(":"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--seeds must be 'start:stop' (got {text!r})") from exc
    if not 0 <= lo < hi:
        raise argparse.ArgumentTypeError(f"--seeds needs 0 <= start < stop (got {text!r})")
    return range(lo, hi)


def make_policy(env: gym.Env, nmpc: str, plan_check: bool, fast_qp: bool = False,
                warm_qp: bool = False, terminal_velocity: float | None = None,
                arena_deceleration: float | None = None) -> NMPCPolicy:
    """The NMPC base ``nmpc`` for ``env``; ``plan_check=False`` is the ladder without the envelope checks,
    ``fast_qp=True`` the QP solver's opt-in start ``RiccatiSettings.fast()``, ``warm_qp=True`` its warm start,
    ``terminal_velocity`` the follower's opt-in terminal w_v (``NMPCWeights.terminal_velocity``; follow ids only),
    ``arena_deceleration`` the opt-in arena check's a_b (``PlanCheck.arena``, ``ArenaCheck(deceleration=...)``)."""
    offset_free, weights = NMPC_BASES[nmpc]
    task = env.unwrapped.scenario.task
    if terminal_velocity is not None and task != "track":
        weights = get_weights(weights or task_preset(task)).with_changes(terminal_velocity=terminal_velocity)
    riccati = replace(RiccatiSettings.fast() if fast_qp else RiccatiSettings(), warm_start=warm_qp)
    arena = None if arena_deceleration is None else ArenaCheck(deceleration=arena_deceleration)
    config = NMPCConfig(disturbance_observer=offset_free,
                        plan_check=replace(PlanCheck(), enabled=plan_check, arena=arena),
                        rti=RTIOptions(riccati=riccati))
    kw = {} if weights is None else {"weights": weights}
    return NMPCPolicy.from_env(env, config, **kw)


def run_episodes(env_id: str, nmpc: str, seeds: list[int], plan_check: bool, fast_qp: bool = False,
                 warm_qp: bool = False, terminal_velocity: float | None = None,
                 arena_deceleration: float | None = None) -> list[dict]:
    """One episode per seed; a row per episode with the outcome, status and rung counts, the steps whose plan or
    state the arena check refused, and the closest the UAV came to the arena's walls [m]."""
    env = gym.make(env_id)
    policy = make_policy(env, nmpc, plan_check, fast_qp, warm_qp, terminal_velocity, arena_deceleration)
    rows = []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        policy.reset(info)
        statuses: collections.Counter = collections.Counter()
        rungs: collections.Counter = collections.Counter()
        t0 = time.perf_counter()
        steps, terminated, reason = 0, False, ""
        lo, hi = np.asarray(info["scenario"].arena_low), np.asarray(info["scenario"].arena_high)
        arena_steps, min_wall = 0, np.inf
        while True:
            action, _ = policy.predict(obs)
            statuses[policy.last_info["status"]] += 1
            rungs[policy.last_info["fallback"]] += 1
            arena_steps += "stopping point" in policy.last_info["plan_check"]
            p = np.asarray(obs[:3], dtype=float)
            min_wall = min(min_wall, float(np.min(np.r_[p - lo, hi - p])))
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            if terminated or truncated:
                reason = info.get("termination_reason", "") if terminated else ""
                break
        rows.append({"env_id": env_id, "nmpc": nmpc, "seed": seed, "steps": steps, "early_end": int(terminated),
                     "reason": reason, "seconds": round(time.perf_counter() - t0, 2),
                     "statuses": ";".join(f"{k}={v}" for k, v in sorted(statuses.items())),
                     "fallbacks": ";".join(f"{k}={v}" for k, v in sorted(rungs.items()) if k != "none"),
                     "arena_steps": arena_steps, "min_wall": round(min_wall, 2)})
        print(" ".join(str(v) for v in rows[-1].values()), flush=True)
    env.close()
    return rows


def _counts(rows: list[dict], column: str) -> collections.Counter:
    out: collections.Counter = collections.Counter()
    for row in rows:
        for item in filter(None, row[column].split(";")):
            key, value = item.split("=")
            out[key] += int(value)
    return out


def table(rows: list[dict], seeds: range, plan_check: bool) -> str:
    """Markdown: per id and NMPC, early ends (by reason), non-solved QPs, fallback steps, episodes recovered."""
    lines = [f"Scenario seeds {seeds.start}-{seeds.stop - 1}, plan check {'on' if plan_check else 'off'}.", "",
             "| id | NMPC | episodes | early ends | by reason | QP steps not `solved` | fallback steps (rung) "
             "| episodes with `recover` |", "|---|---|---|---|---|---|---|---|"]
    keys = list(dict.fromkeys((r["env_id"], r["nmpc"]) for r in rows))
    for env_id, nmpc in keys:
        group = [r for r in rows if (r["env_id"], r["nmpc"]) == (env_id, nmpc)]
        reasons = collections.Counter(r["reason"] for r in group if r["early_end"])
        statuses = _counts(group, "statuses")
        total = sum(statuses.values())
        not_solved = {k: v for k, v in statuses.items() if k != "solved"}
        rungs = _counts(group, "fallbacks")
        recovered = sum("recover=" in r["fallbacks"] for r in group)
        fmt = lambda c: ", ".join(f"{k} {v}" for k, v in sorted(c.items())) or "-"  # noqa: E731
        lines.append(f"| {env_id.split('/')[-1]} | {nmpc} | {len(group)} | {sum(r['early_end'] for r in group)} "
                     f"| {fmt(reasons)} | {sum(not_solved.values())} of {total} ({fmt(not_solved)}) | {fmt(rungs)} "
                     f"| {recovered} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=seed_range, default=seed_range("200:250"),
                        help="scenario seeds start:stop (default: 200:250, the held-out ones)")
    parser.add_argument("--ids", nargs="+", default=list(RANDOM_IDS), help="env ids (default: the randomized ids)")
    parser.add_argument("--nmpcs", nargs="+", default=list(DEFAULT_NMPCS), choices=sorted(NMPC_BASES),
                        help="NMPC bases (default: %(default)s)")
    parser.add_argument("--no-plan-check", action="store_true", help="the ladder without the envelope checks")
    parser.add_argument("--fast-qp", action="store_true",
                        help="the QP solver's opt-in start RiccatiSettings.fast() (default: RiccatiSettings())")
    parser.add_argument("--warm-qp", action="store_true",
                        help="the QP solver's warm start from the previous QP (RiccatiSettings.warm_start)")
    parser.add_argument("--terminal-velocity", type=float, default=None, metavar="W",
                        help="the follow ids' opt-in terminal w_v (NMPCWeights.terminal_velocity; "
                             "docs/nmpc.md uses 10, FOLLOWER_TERMINAL_VELOCITY); default: the thesis's W_N")
    parser.add_argument("--arena-check", type=float, default=None, metavar="A_B",
                        help="the opt-in arena check (PlanCheck.arena) with this deceleration [m/s^2] "
                             "(docs/nmpc.md uses 2); default: none")
    parser.add_argument("--workers", type=int, default=1, help="processes (default: 1)")
    parser.add_argument("--out", type=Path, default=OUT, help="output folder (default: results/nmpc_robustness)")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers must be >= 1 (got {args.workers})")
    plan_check = not args.no_plan_check
    seeds = list(args.seeds)
    groups = [[s] for s in seeds] if args.workers > 1 else [seeds]  # one env and policy per job
    if args.arena_check is not None and not args.arena_check > 0:
        parser.error(f"--arena-check must be > 0 m/s^2 (got {args.arena_check})")
    jobs = [(env_id, nmpc, g, plan_check, args.fast_qp, args.warm_qp, args.terminal_velocity, args.arena_check)
            for env_id in args.ids for nmpc in args.nmpcs for g in groups]
    if args.workers == 1:
        results = [run_episodes(*job) for job in jobs]
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(run_episodes, *zip(*jobs, strict=True)))
    rows = [row for result in results for row in result]
    args.out.mkdir(parents=True, exist_ok=True)
    suffix = ("" if plan_check else "_no_plan_check") + ("_fast_qp" if args.fast_qp else "") + (
        "_warm_qp" if args.warm_qp else "")
    with open(args.out / f"episodes{suffix}.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    text = table(rows, args.seeds, plan_check).replace(
        ".\n", f", QP start {'RiccatiSettings.fast()' if args.fast_qp else 'RiccatiSettings() (defaults)'}"
        f"{', warm-started' if args.warm_qp else ''}"
        f"{'' if args.terminal_velocity is None else f', terminal w_v {args.terminal_velocity:g} (follow ids)'}"
        f"{'' if args.arena_check is None else f', arena check a_b {args.arena_check:g} m/s^2'}.\n", 1)
    (args.out / f"robustness{suffix}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
