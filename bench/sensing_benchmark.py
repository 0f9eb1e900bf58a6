"""What camera-limited sensing changes for the NMPC, and how much its perception terms matter then.

On ``FollowRandom-v0`` and ``FollowObstaclesRandom-v0`` (scenario seeds 200-249 by default), the
thesis's NMPC with the linear FoV constraint (eq. 4.19-4.20), with the fraction FoV constraint
(eq. 4.16-4.18), and with the perception terms off (FoV and centering weights 0), each under
``sensing="ideal"`` and ``sensing="camera"`` (docs/sensing.md). Per cell: in view (fraction of
steps with the target in the FoV, IQM), estimate error (mean |p_tgt - p_hat| over the episode,
IQM; 0 under ideal sensing), distance error (mean |d - d_target|, IQM), early ends (fraction of
episodes terminated). Episodes run through :func:`training.evaluate.run_episode`.

The seeds are the outer loop, so an interrupted run has the same seeds in every cell; every
episode is appended to ``episodes.csv`` as it ends, and the table (``results.md``, ``results.csv``)
is written from whatever finished (``--table-only`` rewrites it from the csv).

Usage::

    python bench/sensing_benchmark.py                     # seeds 200-249, results/sensing/
    python bench/sensing_benchmark.py --seeds 200:202     # a quick check
    python bench/sensing_benchmark.py --table-only
    python bench/sensing_benchmark.py --controllers "linear FoV" "fraction FoV" --out /tmp/part   # some cells
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from controllers import NMPCConfig, NMPCPolicy
from controllers.weights import follower
from training.benchmark import parse_seeds
from training.evaluate import iqm, run_episode

ENV_IDS = ("UAVPerception/FollowRandom-v0", "UAVPerception/FollowObstaclesRandom-v0")
SENSING = ("ideal", "camera")
CONTROLLERS = {
    "linear FoV": {"fov_form": "linear"},
    "fraction FoV": {"fov_form": "fraction"},
    "perception off": {"fov_form": "linear", "weights": follower().with_changes(
        centering=0.0, centering_rate=0.0, fov_horizontal=0.0, fov_vertical=0.0)},
}
COLUMNS = ("env_id", "controller", "sensing", "seed", "steps", "terminated", "termination_reason",
           "in_view_fraction", "estimate_error", "distance_error", "visible_fraction", "compute_ms")
OUT = Path(__file__).resolve().parents[1] / "results" / "sensing"
COMMAND = "python bench/sensing_benchmark.py --seeds 200:250"


class EstimateRecorder(gym.Wrapper):
    """Sums the sensor's info (``target_estimate_error``, ``target_visible``) over an episode."""

    def reset(self, **kwargs):
        self.error_sum, self.visible_sum, self.steps = 0.0, 0.0, 0
        return super().reset(**kwargs)

    def step(self, action):
        out = super().step(action)
        info = out[-1]
        self.error_sum += info["target_estimate_error"]
        self.visible_sum += float(info["target_visible"])
        self.steps += 1
        return out


def run(seeds: list[int], out: Path, controllers: list[str]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    path = out / "episodes.csv"
    done = {(r["env_id"], r["controller"], r["sensing"], int(r["seed"])) for r in read_rows(path)}
    cells = {}
    for env_id in ENV_IDS:
        for sensing in SENSING:
            for name in controllers:
                overrides = CONTROLLERS[name]
                env = EstimateRecorder(gym.make(env_id, sensing=sensing))
                cells[env_id, name, sensing] = (env, NMPCPolicy.from_env(env, NMPCConfig(), **overrides))
    new_file = not path.exists()
    with path.open("a", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new_file:
            writer.writeheader()
        for seed in seeds:
            start = time.perf_counter()
            for (env_id, name, sensing), (env, policy) in cells.items():
                if (env_id, name, sensing, seed) in done:
                    continue
                m = run_episode(env, policy, seed, name)
                writer.writerow({"env_id": env_id, "controller": name, "sensing": sensing, "seed": seed,
                                 "steps": m.steps, "terminated": int(m.termination_reason != ""),
                                 "termination_reason": m.termination_reason, "in_view_fraction": m.in_view_fraction,
                                 "estimate_error": env.error_sum / env.steps, "distance_error": m.distance_error,
                                 "visible_fraction": env.visible_sum / env.steps, "compute_ms": m.compute_ms})
                fh.flush()
            print(f"seed {seed}: {time.perf_counter() - start:.0f} s", flush=True)
    write_table(out, seeds)


def read_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def write_table(out: Path, seeds: list[int]) -> None:
    """``results.md`` and ``results.csv`` from ``episodes.csv``: one row per (env, controller, sensing)."""
    rows = read_rows(out / "episodes.csv")
    summary = []
    for env_id in ENV_IDS:
        for name in CONTROLLERS:
            for sensing in SENSING:
                eps = [r for r in rows if (r["env_id"], r["controller"], r["sensing"]) == (env_id, name, sensing)]
                col = {k: np.array([float(r[k]) for r in eps]) for k in COLUMNS[7:]}
                n = len(eps)
                summary.append({
                    "env_id": env_id, "controller": name, "sensing": sensing, "episodes": n,
                    "in_view": float(iqm(col["in_view_fraction"])) if n else math.nan,
                    "estimate_error_m": float(iqm(col["estimate_error"])) if n else math.nan,
                    "distance_error_m": float(iqm(col["distance_error"])) if n else math.nan,
                    "early_ends": float(np.mean([int(r["terminated"]) for r in eps])) if n else math.nan,
                    "visible": float(np.mean(col["visible_fraction"])) if n else math.nan,
                })
    with (out / "results.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(summary[0]))
        writer.writeheader()
        writer.writerows(summary)
    expected = len(seeds)
    lines = [
        "# Camera-limited sensing: NMPC variants under ideal and camera sensing",
        "",
        f"Command: `{COMMAND}` (this file, `results.csv` and `episodes.csv` are its output).",
        "",
        "Scenario seeds 200-249 on each env; per cell: in view = IQM over episodes of the fraction of steps "
        "with the target in the FoV; estimate error = IQM of the episode mean |p_tgt - p_hat| [m] (0 under "
        "ideal sensing); distance error = IQM of the episode mean |d - d_target| [m]; early ends = fraction of "
        "episodes terminated (collision, crash, out of arena); visible = mean fraction of steps with a "
        "measurement. Camera sensing: the `Sensing()` defaults (15 m, 0.01 rad bearing, 5 % range, 5 % "
        "dropout, 1 period latency).",
        "",
        "| env | controller | sensing | episodes | in view | estimate error [m] | distance error [m] | early ends "
        "| visible |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    missing = []
    for s in summary:
        if s["episodes"] < expected:
            missing.append(f"{s['env_id'].split('/')[1]} / {s['controller']} / {s['sensing']}: "
                           f"{s['episodes']} of {expected} episodes")
        if s["episodes"] == 0:
            cells = "missing | missing | missing | missing | missing"
        else:
            cells = (f"{s['in_view']:.3f} | {s['estimate_error_m']:.3f} | {s['distance_error_m']:.3f} | "
                     f"{s['early_ends']:.2f} | {s['visible']:.3f}")
        env_name = s["env_id"].split("/")[1]
        lines.append(f"| {env_name} | {s['controller']} | {s['sensing']} | {s['episodes']} | {cells} |")
    if missing:
        lines += ["", "Incomplete cells (the run was stopped before every seed finished):", "",
                  *(f"- {m}" for m in missing)]
    (out / "results.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="200:250", help="scenario seeds, e.g. 200:250 (default)")
    parser.add_argument("--out", type=Path, default=OUT, help="output directory (default: results/sensing)")
    parser.add_argument("--table-only", action="store_true", help="rewrite the table from episodes.csv")
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=list(CONTROLLERS),
                        metavar="NAME", help=f"controllers to run (default: all of {list(CONTROLLERS)})")
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    if args.table_only:
        write_table(args.out, seeds)
    else:
        run(seeds, args.out, args.controllers)
    print((args.out / "results.md").read_text())


if __name__ == "__main__":
    sys.exit(main())
