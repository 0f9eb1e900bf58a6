"""CMA-ES over a phase schedule of the NMPC's runtime parameters: the best fixed schedule (issue 13, section 2).

Every candidate (:meth:`controllers.schedule.PhaseSchedule.from_vector`: per phase, approach t < 1.5 s
and follow, log-factors on the ``follower_view`` distance, centering and velocity weights and an
offset on the desired distance) flies the same scenarios, ``--seeds`` of the development range
100-199, with the base policy ``nmpc_offset_free_view`` (the offset-free NMPC). The policies are
built once: a candidate only changes their runtime parameters (no code generation), and the
worlds run in one :class:`controllers.BatchNMPCPolicy` call per step. Minimised objective, the
mean over the seeds of

    J = distance error [m] + 5 (1 - in-view fraction) + 50 violation fraction + 10 [ended early]

(violations: obstacle, speed or body rate; 1 % of view lost costs as much as 5 cm of distance
error). Vector 0 is the base itself, evaluated first. Writes ``curve.json`` after every generation
and ``best.json`` (the best schedule, the base and best metrics on the search seeds, the command).

    python bench/schedule_search.py --seeds 100-115 --generations 6 --popsize 8 --out results/schedule_search
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from controllers import NMPCConfig
from controllers.schedule import PhaseSchedule, ScheduledNMPCPolicy, vector_names
from controllers.weights import follower_view
from training.envs import make_env
from training.evaluate import EpisodeMetrics, WorldPolicies, iqm, run_episodes_batched

VIEW_PENALTY = 5.0  # per unit of in-view fraction lost
VIOLATION_PENALTY = 50.0  # per unit of violation fraction
EARLY_END_PENALTY = 10.0  # per episode ended early
LOG_BOUND = 3.0  # log-factor bounds: weights within e^-3 .. e^3 of the base's
OFFSET_BOUNDS = (-0.4, 1.5)  # m, desired distance d_target + offset (d_min is 0.5 m below d_target)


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


def objective(episodes: list[EpisodeMetrics]) -> float:
    """Mean over the episodes of the penalised distance error (module docstring)."""
    return float(np.mean([e.distance_error + VIEW_PENALTY * (1.0 - e.in_view_fraction)
                          + VIOLATION_PENALTY * e.constraint_violation_fraction
                          + EARLY_END_PENALTY * float(e.termination_reason != "") for e in episodes]))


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


class Evaluator:
    """The worlds and their scheduled NMPCs, built once; :meth:`__call__` flies a schedule on every seed."""

    def __init__(self, env_id: str, seeds: list[int], worlds: int, threads: int, max_steps: int | None) -> None:
        self.env_id, self.seeds, self.max_steps = env_id, seeds, max_steps
        self.envs = [make_env(env_id) for _ in range(min(worlds, len(seeds)))]
        first = ScheduledNMPCPolicy.from_env(self.envs[0], NMPCConfig(disturbance_observer=True),
                                             weights=follower_view())
        self.policies = [first] + [ScheduledNMPCPolicy(first.platform, first.camera, first.layout,
                                                       first.default_scenario, first.config, first.preview_times)
                                   for _ in self.envs[1:]]
        self.batch = WorldPolicies(self.policies, threads=threads)

    def __call__(self, schedule: PhaseSchedule) -> list[EpisodeMetrics]:
        for p in self.policies:
            p.set_schedule(schedule)
        return run_episodes_batched(self.envs, self.batch, self.seeds, "nmpc_schedule", self.max_steps)

    def close(self) -> None:
        self.batch.close()
        for env in self.envs:
            env.close()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="UAVPerception/FollowRandom-v0")
    parser.add_argument("--seeds", default="100-115", help="scenario seeds in 100-199 (default: %(default)s)")
    parser.add_argument("--generations", type=int, default=6)
    parser.add_argument("--popsize", type=int, default=8)
    parser.add_argument("--sigma", type=float, default=0.5, help="initial CMA-ES step size (default: %(default)s)")
    parser.add_argument("--worlds", type=int, default=8)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1, help="CMA-ES seed (default: %(default)s)")
    parser.add_argument("--max-steps", type=int, default=None, help="cap episodes (quick checks only)")
    parser.add_argument("--out", type=Path, default=Path("results/schedule_search"))
    args = parser.parse_args(argv)
    import cma

    seeds = parse_seeds(args.seeds)
    base = follower_view()
    names = vector_names()
    lower = np.array([OFFSET_BOUNDS[0] if n.endswith("offset") else -LOG_BOUND for n in names])
    upper = np.array([OFFSET_BOUNDS[1] if n.endswith("offset") else LOG_BOUND for n in names])
    args.out.mkdir(parents=True, exist_ok=True)
    command = "python bench/schedule_search.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    evaluate = Evaluator(args.env, seeds, args.worlds, args.threads, args.max_steps)
    t0 = time.perf_counter()
    x0 = np.zeros(len(names))
    base_episodes = evaluate(PhaseSchedule.from_vector(x0, base))
    base_j = objective(base_episodes)
    print(f"base J = {base_j:.4f} ({time.perf_counter() - t0:.0f} s)", flush=True)
    es = cma.CMAEvolutionStrategy(x0, args.sigma, {"popsize": args.popsize, "seed": args.seed,
                                                   "bounds": [lower.tolist(), upper.tolist()], "verbose": -9})
    best = (base_j, x0, base_episodes)
    curve = [{"generation": 0, "evaluations": 1, "best_objective": base_j, "population_mean": base_j,
              "population_best": base_j, "seconds": time.perf_counter() - t0}]
    evaluations = 1
    for generation in range(1, args.generations + 1):
        xs = es.ask()
        values = []
        for x in xs:
            episodes = evaluate(PhaseSchedule.from_vector(x, base))
            values.append(objective(episodes))
            evaluations += 1
            if values[-1] < best[0]:
                best = (values[-1], np.asarray(x), episodes)
        es.tell(xs, values)
        curve.append({"generation": generation, "evaluations": evaluations, "best_objective": best[0],
                      "population_mean": float(np.mean(values)), "population_best": float(np.min(values)),
                      "sigma": float(es.sigma), "seconds": time.perf_counter() - t0})
        print(json.dumps(curve[-1]), flush=True)
        result = {"command": command, "env_id": args.env, "seeds": seeds, "base_policy": "nmpc_offset_free_view",
                  "objective": "mean over seeds of distance_error + 5 (1 - in_view) + 50 violation_fraction "
                               "+ 10 ended_early",
                  "cma": {"popsize": args.popsize, "sigma0": args.sigma, "seed": args.seed,
                          "generations_run": generation, "evaluations": evaluations},
                  "vector_names": list(names), "best_vector": [float(v) for v in best[1]],
                  "schedule": PhaseSchedule.from_vector(best[1], base).to_dict(),
                  "base": summary(base_episodes), "best": summary(best[2])}
        (args.out / "curve.json").write_text(json.dumps(curve, indent=1) + "\n")
        (args.out / "best.json").write_text(json.dumps(result, indent=1) + "\n")
    evaluate.close()


if __name__ == "__main__":
    main()
