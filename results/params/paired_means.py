"""The violations' paired *mean* next to the tables' paired IQM: per scenario, the pooled training seeds' mean of a
violation fraction minus the reference's, averaged over the scenarios, with a 95 % percentile bootstrap (10,000
resamples of the scenarios, ``training.evaluate.stratified_bootstrap``), and how many scenarios have more / fewer
violations than the reference. The IQM of the benchmark tables is 0 wherever most scenarios have no violation on
either side; this shows the tail it leaves out.

    python results/params/paired_means.py results/params/final_fobr_small_300_349/episodes.csv fobr_params_small_s
    python results/params/paired_means.py results/params/final_small_300_399/episodes.csv params_small_s
"""

from __future__ import annotations

import argparse

import pandas as pd

from training.evaluate import stratified_bootstrap


def paired_mean(data: pd.DataFrame, prefix: str, reference: str, column: str,
                n_resamples: int = 10_000) -> tuple[float, float, float, int, int]:
    """Mean over scenarios of (the ``prefix`` policies' per-scenario mean of ``column``) - ``reference``'s, its
    95 % bootstrap interval, and the counts of scenarios above and below the reference."""
    pooled = data[data["policy"].str.startswith(prefix)].groupby("seed")[column].mean()
    ref = data[data["policy"] == reference].set_index("seed")[column]
    diff = (pooled - ref.reindex(pooled.index)).to_numpy()
    iv = stratified_bootstrap([diff], aggregate="mean", n_resamples=n_resamples)
    return iv.point, iv.low, iv.high, int((diff > 0).sum()), int((diff < 0).sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", help="a benchmark's episodes.csv")
    parser.add_argument("prefix", help="the learned policies' label prefix, e.g. params_small_s")
    parser.add_argument("--reference", default="nmpc_schedule")
    args = parser.parse_args()
    data = pd.read_csv(args.episodes)
    data["obstacle_violation_fraction"] = data["obstacle_violation_steps"] / data["steps"]
    for column in ("constraint_violation_fraction", "obstacle_violation_fraction"):
        d, lo, hi, more, fewer = paired_mean(data, args.prefix, args.reference, column)
        print(f"{column}: {args.prefix}* - {args.reference} = {d:+.4f} [{lo:+.4f}, {hi:+.4f}] "
              f"(scenarios with more: {more}, fewer: {fewer})")


if __name__ == "__main__":
    main()
