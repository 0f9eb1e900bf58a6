"""Issue 14's goal on a benchmark's ``episodes.csv``: the reference (``nmpc``) and the pure-RL rows (labels with a
prefix, e.g. ``ppo_``), each and pooled: the fraction of episodes that ended early, the target-in-view fraction
(IQM), the body-rate-or-speed violation fraction (IQM and mean; per episode (speed + body-rate violation steps) /
steps: a step over both bounds counts twice, so this is an upper bound of ``dev_eval.py``'s), the obstacle violation
fraction (IQM and mean; per episode obstacle violation steps / steps) and the benchmark's constraint violation
fraction (IQM), then the goals of the pooled rows against the reference: early ends <= 0.05, in view >= 0.9,
violation fraction <= the reference's + 0.01 (IQM against IQM and mean against mean) and, with ``--obstacles``
(``FollowObstaclesRandom-v0``), the obstacle violation fraction no more than the reference's (IQM and mean).

    python results/pure_rl/heldout_goals.py results/pure_rl/heldout/episodes.csv [--prefix ppo_] [--obstacles]
        [--json OUT]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from training.evaluate import iqm

EARLY_END_GOAL, IN_VIEW_GOAL, VIOLATION_MARGIN = 0.05, 0.9, 0.01
"""Issue 14, section 3."""


def metrics(rows: pd.DataFrame) -> dict[str, float]:
    """The module docstring's metrics of the episodes ``rows``."""
    early = rows["termination_reason"].astype(object).fillna("").astype(str) != ""
    rate_speed = ((rows["speed_violation_steps"] + rows["body_rate_violation_steps"]) / rows["steps"]).to_numpy()
    obstacle = (rows["obstacle_violation_steps"] / rows["steps"]).to_numpy()
    return {"episodes": len(rows), "early_end_fraction": float(early.mean()),
            "in_view_iqm": float(iqm(rows["in_view_fraction"].to_numpy())),
            "rate_speed_violation_iqm": float(iqm(rate_speed)), "rate_speed_violation_mean": float(rate_speed.mean()),
            "obstacle_violation_iqm": float(iqm(obstacle)), "obstacle_violation_mean": float(obstacle.mean()),
            "constraint_violation_iqm": float(iqm(rows["constraint_violation_fraction"].to_numpy()))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", help="a benchmark's episodes.csv")
    parser.add_argument("--reference", default="nmpc")
    parser.add_argument("--prefix", default="ppo_", help="the pure-RL labels' prefix")
    parser.add_argument("--obstacles", action="store_true",
                        help="also the goal: obstacle violations no more than the reference's")
    parser.add_argument("--json", help="write the rows and the goals to this file")
    args = parser.parse_args()
    data = pd.read_csv(args.episodes)
    labels = sorted(p for p in data["policy"].unique() if p.startswith(args.prefix))
    if args.reference not in set(data["policy"]) or not labels:
        raise ValueError(f"{args.episodes} needs a {args.reference!r} row and rows starting with {args.prefix!r}")
    rows = {p: metrics(data[data["policy"] == p]) for p in [args.reference, *labels]}
    rows["pooled"] = pooled = metrics(data[data["policy"].isin(labels)])
    ref = rows[args.reference]
    goals = {
        "early_ends": [pooled["early_end_fraction"], EARLY_END_GOAL, pooled["early_end_fraction"] <= EARLY_END_GOAL],
        "in_view": [pooled["in_view_iqm"], IN_VIEW_GOAL, pooled["in_view_iqm"] >= IN_VIEW_GOAL],
        "violation_iqm": [pooled["rate_speed_violation_iqm"], ref["rate_speed_violation_iqm"] + VIOLATION_MARGIN,
                          pooled["rate_speed_violation_iqm"] <= ref["rate_speed_violation_iqm"] + VIOLATION_MARGIN],
        "violation_mean": [pooled["rate_speed_violation_mean"], ref["rate_speed_violation_mean"] + VIOLATION_MARGIN,
                           pooled["rate_speed_violation_mean"] <= ref["rate_speed_violation_mean"] + VIOLATION_MARGIN],
    }
    if args.obstacles:
        for stat in ("iqm", "mean"):
            value, bound = pooled[f"obstacle_violation_{stat}"], ref[f"obstacle_violation_{stat}"]
            goals[f"obstacle_violation_{stat}"] = [value, bound, value <= bound]
    for label, row in rows.items():
        print(label, {k: round(v, 4) for k, v in row.items()})
    for name, (value, bound, met) in goals.items():
        print(f"goal {name}: {value:.4f} against {bound:.4f}: {'met' if met else 'missed'}")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "goals": goals}, indent=2, default=bool))


if __name__ == "__main__":
    main()
