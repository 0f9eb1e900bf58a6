"""CMA-ES over a phase schedule of the NMPC's runtime parameters: the best fixed schedule (issue 13, section 2).

Every candidate (:meth:`controllers.schedule.PhaseSchedule.from_vector`: per phase, approach t < 1.5 s
and follow, log-factors on the ``follower_view`` distance, centering and velocity weights and an
offset on the desired distance) flies the same scenarios, ``--seeds`` of the development range
100-199, with the base policy ``nmpc_offset_free_view`` (the offset-free NMPC). The policies are
built once: a candidate only changes their runtime parameters (no code generation). A generation
is flown at once: one world per (candidate, seed), popsize x seeds worlds stepped in one
:class:`controllers.BatchNMPCPolicy` call per step (``--speedup`` times this against one candidate
after the other and checks that both give the same episodes). Minimised objective, the mean over
the seeds of

    J = distance error [m] + 5 (1 - in-view fraction) + 50 violation fraction + 10 [ended early]

(violations: obstacle, speed or body rate; 1 % of view lost costs as much as 5 cm of distance
error). Vector 0 is the base itself, evaluated first. Writes, under ``--out``, ``curve.json`` and
``curve.png`` after every generation and ``best.json`` (the best schedule, the base's and the
best's metrics on the search seeds with their paired differences, the command); ``--holdout``
then flies base and best on development seeds the search did not use (``holdout.json``).

    python bench/schedule_search.py --env UAVPerception/FollowObstaclesRandom-v0 --seeds 100-107 \\
        --generations 4 --popsize 6 --holdout 150-165 --out results/schedule_search/FollowObstaclesRandom-v0
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from controllers import NMPCConfig
from controllers.schedule import SEARCH_PRICES, PhaseSchedule, ScheduledNMPCPolicy, vector_names
from controllers.weights import follower_view
from training.envs import make_env
from training.evaluate import EpisodeMetrics, WorldPolicies, iqm, run_episodes_batched, stratified_bootstrap, summarize

LOG_BOUND = 3.0  # log-factor bounds: weights within e^-3 .. e^3 of the base's
OFFSET_BOUNDS = (-0.4, 1.5)  # m, desired distance d_target + offset (d_min is 0.5 m below d_target)
BASE_LABEL, BEST_LABEL = "nmpc_offset_free_view", "nmpc_schedule"
TIMING_FIELDS = ("compute_ms", "compute_ms_max")
"""Episode fields that are wall times, not outcomes (excluded from the batched = serial check)."""
COMPARED = ("distance_error", "in_view_fraction", "constraint_violation_fraction", "terminated")
"""The metrics whose paired differences best - base the reports give."""


def parse_seeds(text: str) -> list[int]:
    """``"100-115"`` or ``"100,104,110"``; every seed in the development range 100-199."""
    if "-" in text:
        lo, hi = (int(v) for v in text.split("-"))
        seeds = list(range(lo, hi + 1))
    else:
        seeds = [int(v) for v in text.split(",")]
    if not seeds or min(seeds) < 100 or max(seeds) > 199:
        raise SystemExit(f"--seeds must lie in the development range 100-199 (got {text!r})")
    return seeds


def cma_options(popsize: int, seed: int) -> dict[str, Any]:
    """CMA-ES options: population, seed and the box of the vector (``LOG_BOUND``, ``OFFSET_BOUNDS``)."""
    names = vector_names()
    lower = [OFFSET_BOUNDS[0] if n.endswith("offset") else -LOG_BOUND for n in names]
    upper = [OFFSET_BOUNDS[1] if n.endswith("offset") else LOG_BOUND for n in names]
    return {"popsize": popsize, "seed": seed, "bounds": [lower, upper], "verbose": -9}


def episode_objective(e: EpisodeMetrics) -> float:
    """One episode's penalised distance error J (module docstring)."""
    return (e.distance_error + SEARCH_PRICES["view"] * (1.0 - e.in_view_fraction)
            + SEARCH_PRICES["violation"] * e.constraint_violation_fraction
            + SEARCH_PRICES["early_end"] * float(e.termination_reason != ""))


def objective(episodes: list[EpisodeMetrics]) -> float:
    """Mean over the episodes of the penalised distance error (module docstring)."""
    return float(np.mean([episode_objective(e) for e in episodes]))


def summary(episodes: list[EpisodeMetrics]) -> dict:
    """The metrics the issue compares, over the search seeds."""
    d = np.array([e.distance_error for e in episodes])
    v = np.array([e.in_view_fraction for e in episodes])
    return {"objective": objective(episodes), "distance_error_mean": float(d.mean()),
            "distance_error_iqm": float(iqm(d)), "in_view_mean": float(v.mean()), "in_view_iqm": float(iqm(v)),
            "violation_fraction_mean": float(np.mean([e.constraint_violation_fraction for e in episodes])),
            "ended_early": int(sum(e.termination_reason != "" for e in episodes)),
            "per_seed": {str(e.seed): {"distance_error": e.distance_error, "in_view": e.in_view_fraction,
                                       "violations": e.constraint_violation_fraction,
                                       "ended": e.termination_reason} for e in episodes}}


def paired(base: list[EpisodeMetrics], best: list[EpisodeMetrics]) -> dict[str, dict[str, float]]:
    """Paired differences best - base on the same seeds: the objective's mean and ``COMPARED``'s
    aggregates (``training.evaluate.summarize``), each with its 95 % bootstrap interval."""
    if [e.seed for e in base] != [e.seed for e in best]:
        raise ValueError("paired differences need the same seeds in the same order")
    diff = stratified_bootstrap([np.array([episode_objective(b) - episode_objective(a)
                                           for a, b in zip(base, best, strict=True)])], "mean")
    out = {"objective": asdict(diff)}
    labelled = [replace(e, policy=BASE_LABEL) for e in base] + [replace(e, policy=BEST_LABEL) for e in best]
    differences = summarize(labelled, reference=BASE_LABEL)["differences"][BEST_LABEL]
    out.update({m: asdict(differences[m]) for m in COMPARED})
    return out


def _same(x: Any, y: Any) -> bool:
    return x == y or (isinstance(x, float) and isinstance(y, float) and np.isnan(x) and np.isnan(y))


def same_episodes(a: list[EpisodeMetrics], b: list[EpisodeMetrics]) -> bool:
    """Whether two runs gave the same episodes, every field but the wall times compared exactly (NaN = NaN)."""
    names = [f.name for f in fields(EpisodeMetrics) if f.name not in TIMING_FIELDS]
    return len(a) == len(b) and all(_same(getattr(x, n), getattr(y, n)) for x, y in zip(a, b, strict=True)
                                    for n in names)


class Evaluator:
    """``candidates`` x ``len(seeds)`` worlds and their scheduled NMPCs, built once.

    :meth:`__call__` flies up to ``candidates`` schedules on every seed at once (world ``c S + j``:
    schedule ``c`` on seed ``j``); :meth:`serially` flies them one after the other on the first ``S``
    worlds (the first search's way), giving the same episodes.
    """

    def __init__(self, env_id: str, seeds: Sequence[int], candidates: int, threads: int,
                 max_steps: int | None) -> None:
        if candidates < 1:
            raise ValueError(f"candidates must be >= 1 (got {candidates})")
        self.env_id, self.seeds, self.max_steps, self.threads = env_id, list(seeds), max_steps, threads
        self.envs = [make_env(env_id) for _ in range(candidates * len(self.seeds))]
        first = ScheduledNMPCPolicy.from_env(self.envs[0], NMPCConfig(disturbance_observer=True),
                                             weights=follower_view())
        self.policies = [first] + [ScheduledNMPCPolicy(first.platform, first.camera, first.layout,
                                                       first.default_scenario, first.config, first.preview_times)
                                   for _ in self.envs[1:]]

    @property
    def capacity(self) -> int:
        """The most schedules one call flies at once."""
        return len(self.envs) // len(self.seeds)

    def _fly(self, schedules: Sequence[PhaseSchedule]) -> list[list[EpisodeMetrics]]:
        s, n = len(self.seeds), len(schedules) * len(self.seeds)
        for c, schedule in enumerate(schedules):
            for j in range(s):
                self.policies[c * s + j].set_schedule(schedule)
        batch = WorldPolicies(self.policies[:n], threads=self.threads)
        try:
            episodes = run_episodes_batched(self.envs[:n], batch, self.seeds * len(schedules), BEST_LABEL,
                                            self.max_steps)
        finally:
            batch.close()
        return [episodes[c * s:(c + 1) * s] for c in range(len(schedules))]

    def __call__(self, schedules: Sequence[PhaseSchedule]) -> list[list[EpisodeMetrics]]:
        """Each schedule's episodes on the seeds, all flown at once."""
        if not 1 <= len(schedules) <= self.capacity:
            raise ValueError(f"schedules: 1 to {self.capacity} at once (got {len(schedules)})")
        return self._fly(schedules)

    def serially(self, schedules: Sequence[PhaseSchedule]) -> list[list[EpisodeMetrics]]:
        """The same episodes, one schedule after the other (its seeds' worlds batched)."""
        return [self._fly([schedule])[0] for schedule in schedules]

    def close(self) -> None:
        for env in self.envs:
            env.close()


def plot_curve(curve: list[dict], base_j: float, env_id: str, path: Path) -> None:
    """Best-so-far and per-generation objective against evaluations (``curve.png``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ev = [c["evaluations"] for c in curve]
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    ax.plot(ev, [c["best_objective"] for c in curve], "o-", label="best so far")
    ax.plot(ev[1:], [c["population_best"] for c in curve[1:]], "s--", label="generation's best", alpha=0.7)
    ax.axhline(base_j, color="grey", lw=1, ls=":", label="base (nmpc_offset_free_view)")
    ax.set_xlabel("schedules evaluated")
    ax.set_ylabel("J (mean over the search seeds)")
    ax.set_title(f"CMA-ES schedule search, {env_id.split('/')[-1]}", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def holdout(env_id: str, vector: np.ndarray, seeds: list[int], threads: int, max_steps: int | None) -> dict:
    """Base and the schedule of ``vector`` on ``seeds`` (flown at once), with their paired differences."""
    base = follower_view()
    evaluate = Evaluator(env_id, seeds, 2, threads, max_steps)
    try:
        base_eps, best_eps = evaluate([PhaseSchedule.from_vector(np.zeros(len(vector_names())), base),
                                       PhaseSchedule.from_vector(vector, base)])
    finally:
        evaluate.close()
    return {"env_id": env_id, "seeds": seeds, "best_vector": [float(v) for v in vector],
            "base": summary(base_eps), "best": summary(best_eps), "best_minus_base": paired(base_eps, best_eps)}


def speedup(env_id: str, seeds: list[int], popsize: int, sigma: float, cma_seed: int, threads: int,
            max_steps: int | None) -> dict:
    """One generation (CMA-ES's first ``popsize`` candidates) flown one candidate after the other and
    then at once: both wall times, and whether the episodes are the same."""
    import cma

    names = vector_names()
    es = cma.CMAEvolutionStrategy(np.zeros(len(names)), sigma, cma_options(popsize, cma_seed))
    schedules = [PhaseSchedule.from_vector(x, follower_view()) for x in es.ask()]
    evaluate = Evaluator(env_id, seeds, popsize, threads, max_steps)
    try:
        t0 = time.perf_counter()
        serial = evaluate.serially(schedules)
        t1 = time.perf_counter()
        batched = evaluate(schedules)
        t2 = time.perf_counter()
    finally:
        evaluate.close()
    equal = all(same_episodes(a, b) for a, b in zip(serial, batched, strict=True))
    return {"env_id": env_id, "seeds": seeds, "popsize": popsize, "threads": threads, "max_steps": max_steps,
            "episodes": popsize * len(seeds), "serial_s": t1 - t0, "batched_s": t2 - t1,
            "speedup": (t1 - t0) / (t2 - t1), "same_episodes": equal}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="UAVPerception/FollowRandom-v0")
    parser.add_argument("--seeds", default="100-115", help="scenario seeds in 100-199 (default: %(default)s)")
    parser.add_argument("--generations", type=int, default=6)
    parser.add_argument("--popsize", type=int, default=8)
    parser.add_argument("--sigma", type=float, default=0.5, help="initial CMA-ES step size (default: %(default)s)")
    parser.add_argument("--x0", type=Path, default=None,
                        help="start CMA-ES at the best_vector of this best.json (default: the base, vector 0)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1, help="CMA-ES seed (default: %(default)s)")
    parser.add_argument("--max-steps", type=int, default=None, help="cap episodes (quick checks only)")
    parser.add_argument("--time-budget", type=float, default=None,
                        help="stop where the next generation (as long as the last) would end past this many seconds")
    parser.add_argument("--holdout", default=None,
                        help="after the search, fly base and best on these seeds (100-199, none of --seeds)")
    parser.add_argument("--holdout-only", action="store_true",
                        help="no search: fly --holdout with the best_vector of --out/best.json")
    parser.add_argument("--speedup", action="store_true",
                        help="no search: time one generation serially and batched (--out/speedup.json)")
    parser.add_argument("--out", type=Path, default=Path("results/schedule_search"))
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    held = parse_seeds(args.holdout) if args.holdout else None
    if held is not None and set(held) & set(seeds):
        raise SystemExit(f"--holdout must not repeat a search seed (both hold {sorted(set(held) & set(seeds))})")
    args.out.mkdir(parents=True, exist_ok=True)
    command = "python bench/schedule_search.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    if args.speedup:
        result = {"command": command, **speedup(args.env, seeds, args.popsize, args.sigma, args.seed,
                                                args.threads, args.max_steps)}
        print(json.dumps(result), flush=True)
        (args.out / "speedup.json").write_text(json.dumps(result, indent=1) + "\n")
        return
    if args.holdout_only:
        if held is None:
            raise SystemExit("--holdout-only needs --holdout SEEDS")
        best = json.loads((args.out / "best.json").read_text())
        write_holdout(args, command, np.array(best["best_vector"]), held, set(best["seeds"]))
        return
    search(args, command, seeds)
    if held is not None:
        best = json.loads((args.out / "best.json").read_text())
        write_holdout(args, command, np.array(best["best_vector"]), held, set(best["seeds"]))


def write_holdout(args: argparse.Namespace, command: str, vector: np.ndarray, held: list[int],
                  searched: set[int]) -> None:
    if set(held) & searched:
        raise SystemExit(f"--holdout must not repeat a search seed (both hold {sorted(set(held) & searched)})")
    t0 = time.perf_counter()
    result = {"command": command, **holdout(args.env, vector, held, args.threads, args.max_steps),
              "seconds": time.perf_counter() - t0}
    print(json.dumps({k: result[k] for k in ("seeds", "best_minus_base")}), flush=True)
    (args.out / "holdout.json").write_text(json.dumps(result, indent=1) + "\n")


def search(args: argparse.Namespace, command: str, seeds: list[int]) -> None:
    """The CMA-ES search (module docstring), its files written after every generation."""
    import cma

    base = follower_view()
    names = vector_names()
    start = np.zeros(len(names)) if args.x0 is None else np.array(json.loads(args.x0.read_text())["best_vector"])
    evaluate = Evaluator(args.env, seeds, args.popsize, args.threads, args.max_steps)
    t0 = time.perf_counter()
    x_base = np.zeros(len(names))
    first = [PhaseSchedule.from_vector(x_base, base)]
    if args.x0 is not None:
        first.append(PhaseSchedule.from_vector(start, base))
    flown = evaluate(first)
    base_episodes = flown[0]
    base_j = objective(base_episodes)
    best = (base_j, x_base, base_episodes)
    evaluations = 1
    if args.x0 is not None:
        evaluations += 1
        if objective(flown[1]) < base_j:
            best = (objective(flown[1]), start, flown[1])
    print(f"base J = {base_j:.4f}, start J = {best[0]:.4f} ({time.perf_counter() - t0:.0f} s)", flush=True)
    es = cma.CMAEvolutionStrategy(start, args.sigma, cma_options(args.popsize, args.seed))
    curve = [{"generation": 0, "evaluations": evaluations, "best_objective": best[0], "population_mean": base_j,
              "population_best": best[0], "seconds": time.perf_counter() - t0}]
    for generation in range(1, args.generations + 1):
        xs = es.ask()
        flown = evaluate([PhaseSchedule.from_vector(x, base) for x in xs])
        values = [objective(episodes) for episodes in flown]
        evaluations += len(xs)
        k = int(np.argmin(values))
        if values[k] < best[0]:
            best = (values[k], np.asarray(xs[k]), flown[k])
        es.tell(xs, values)
        curve.append({"generation": generation, "evaluations": evaluations, "best_objective": best[0],
                      "population_mean": float(np.mean(values)), "population_best": float(np.min(values)),
                      "sigma": float(es.sigma), "seconds": time.perf_counter() - t0})
        print(json.dumps(curve[-1]), flush=True)
        result: dict[str, Any] = {
            "command": command, "env_id": args.env, "seeds": seeds, "base_policy": BASE_LABEL,
            "objective": "mean over seeds of distance_error + 5 (1 - in_view) + 50 violation_fraction "
                         "+ 10 ended_early",
            "cma": {"popsize": args.popsize, "sigma0": args.sigma, "seed": args.seed,
                    "x0": str(args.x0) if args.x0 is not None else "base", "x0_vector": [float(v) for v in start],
                    "generations_run": generation, "evaluations": evaluations},
            "vector_names": list(names), "best_vector": [float(v) for v in best[1]],
            "schedule": PhaseSchedule.from_vector(best[1], base).to_dict(),
            "base": summary(base_episodes), "best": summary(best[2]),
            "best_minus_base": paired(base_episodes, best[2])}
        (args.out / "curve.json").write_text(json.dumps(curve, indent=1) + "\n")
        (args.out / "best.json").write_text(json.dumps(result, indent=1) + "\n")
        plot_curve(curve, base_j, args.env, args.out / "curve.png")
        last = curve[-1]["seconds"] - curve[-2]["seconds"]
        if args.time_budget is not None and curve[-1]["seconds"] + last > args.time_budget:
            print(f"stopped after generation {generation}: another ({last:.0f} s) would end past the "
                  f"{args.time_budget:.0f} s budget", flush=True)
            break
    evaluate.close()


if __name__ == "__main__":
    main()
