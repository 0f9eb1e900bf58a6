"""Issue 14's obstacle goal on every FollowObstaclesRandom-v0 held-out set at once: round 5 (``ppo_crowd_s*``,
the crowded training layout) against the NMPC (``nmpc``) of each set's committed report, set by set and over all
of them (the metrics of :mod:`heldout_goals`: per episode obstacle violation steps / steps, mean over the episodes;
early ends a fraction; in view an IQM). Seeds 450-499 are round 5's report (fresh); 300-449 had been flown by
earlier rounds' reports and serve as a secondary check (round 5 was neither developed nor selected on them). Also,
for comparison, the round each earlier report was made for on its own set (450-499: round 3, a row of round 5's
report).

    cd results/pure_rl && python seed_sets.py [--json seed_sets.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
from heldout_goals import metrics

HERE = Path(__file__).parent
SETS = {  # seeds -> (the set's committed report, the round that report was made for)
    "300-349": ("heldout_obstacles_300", "ppo_clear2_s"),
    "350-399": ("heldout_obstacles_350", "ppo_fov2_s"),
    "400-449": ("heldout_obstacles_400", "ppo_fov3_s"),
    "450-499": ("heldout_obstacles_450", "ppo_fov3_s"),  # round 5 reported here; round 3 a row of that report
}
ROUND5 = "ppo_crowd_s"


def load() -> dict[str, pd.DataFrame]:
    """Each set's episodes: its report's rows, with round 5's rows of the secondary run joined for 300-449."""
    extra = pd.read_csv(HERE / "crowd_300_449" / "episodes.csv")
    out = {}
    for name, (report, _) in SETS.items():
        data = pd.read_csv(HERE / report / "episodes.csv")
        first, last = (int(x) for x in name.split("-"))
        if not data["policy"].str.startswith(ROUND5).any():
            data = pd.concat([data, extra[extra["seed"].between(first, last)]], ignore_index=True)
        out[name] = data
    return out


def row(data: pd.DataFrame, prefix: str) -> dict[str, float]:
    picked = data[data["policy"] == prefix] if prefix == "nmpc" else data[data["policy"].str.startswith(prefix)]
    return metrics(picked)


def paired(data: pd.DataFrame, n_resamples: int = 10_000) -> tuple[float, float, float]:
    """Round 5 (the per-scenario mean over its training seeds) minus the NMPC, obstacle violation fraction per
    scenario: the mean over the scenarios and its 95 % percentile bootstrap interval (scenarios resampled)."""
    frac = data.assign(obstacle=data["obstacle_violation_steps"] / data["steps"])
    r5 = frac[frac["policy"].str.startswith(ROUND5)].groupby("seed")["obstacle"].mean()
    ref = frac[frac["policy"] == "nmpc"].set_index("seed")["obstacle"]
    diff = (r5 - ref.reindex(r5.index)).to_numpy()
    rng = np.random.default_rng(0)
    means = diff[rng.integers(0, len(diff), (n_resamples, len(diff)))].mean(axis=1)
    return float(diff.mean()), float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the table's rows to this file")
    args = parser.parse_args()
    sets = load()
    sets["all (300-499)"] = pd.concat(sets.values(), ignore_index=True)
    lines = ["| seeds | NMPC obstacle mean | round 5 obstacle mean | round 5 minus NMPC, paired [95 % CI] | "
             "round 5 early ends | round 5 in view | an earlier round on the set: obstacle mean |",
             "|---|---|---|---|---|---|---|"]
    rows = []
    for name, data in sets.items():
        ref, r5 = row(data, "nmpc"), row(data, ROUND5)
        own = ""
        if name in SETS:
            prefix = SETS[name][1]
            own = f"{prefix.rstrip('_s')}: {row(data, prefix)['obstacle_violation_mean']:.4f}"
        d, lo, hi = paired(data)
        lines.append(f"| {name} | {ref['obstacle_violation_mean']:.4f} | {r5['obstacle_violation_mean']:.4f} | "
                     f"{d:+.4f} [{lo:+.4f}, {hi:+.4f}] | {r5['early_end_fraction']:.3f} | {r5['in_view_iqm']:.3f} | "
                     f"{own} |")
        rows.append({"seeds": name, "nmpc": ref, "round5": r5, "paired_difference": [d, lo, hi]})
    print("\n".join(lines))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
