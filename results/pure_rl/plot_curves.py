"""Learning curves of lean PPO runs: the evaluation episodes' mean env return and the fraction of them that
ended early (shorter than the longest evaluation episode of the run), against env steps.

    python results/pure_rl/plot_curves.py --out results/pure_rl/learning_curves.png LABEL=RUN_DIR [LABEL=RUN_DIR ...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", metavar="LABEL=RUN_DIR")
    parser.add_argument("--out", required=True)
    parser.add_argument("--episode-steps", type=int, default=533, help="a full episode's steps (FollowRandom-v0: 533)")
    args = parser.parse_args()
    fig, (ax_r, ax_e) = plt.subplots(1, 2, figsize=(11, 4))
    for item in args.runs:
        label, run = item.split("=", 1)
        d = np.load(Path(run) / "eval" / "evaluations.npz")
        steps = d["timesteps"] / 1e6
        ax_r.plot(steps, d["results"].mean(axis=1), marker="o", label=label)
        ax_e.plot(steps, (d["ep_lengths"] < args.episode_steps).mean(axis=1), marker="o", label=label)
    ax_r.set(xlabel="env steps [M]", ylabel="evaluation return (env reward, mean)")
    ax_e.set(xlabel="env steps [M]", ylabel="fraction of evaluation episodes ended early", ylim=(-0.05, 1.05))
    for ax in (ax_r, ax_e):
        ax.grid(alpha=0.3)
    ax_r.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
