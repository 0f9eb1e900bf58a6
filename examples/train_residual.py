"""Train a residual SAC agent on top of a base controller, then compare the two on seeded scenarios.

Reads top to bottom: the config dataclass, ``make_env``, the seeding block, training, evaluation.

    python examples/train_residual.py --base nmpc --timesteps 30000 --out runs/residual_example
    python examples/train_residual.py --base geometric --timesteps 500 --eval-seeds 1   # a smoke run
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from training.config import default_config
from training.envs import make_env
from training.evaluate import evaluate, summarize
from training.report import summary_markdown
from training.train import train


@dataclass
class Args:
    """What this example varies; everything else is training.config's tuned default."""

    env_id: str = "UAVPerception/FollowObstaclesRandom-v0"
    base: str = "nmpc"
    timesteps: int = 30_000
    seed: int = 0
    eval_seeds: int = 5
    eval_max_steps: int | None = None  # None: whole episodes
    out: str = "runs/residual_example"


def parse_args(argv: list[str] | None = None) -> Args:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    defaults = Args()
    p.add_argument("--env", dest="env_id", default=defaults.env_id)
    p.add_argument("--base", default=defaults.base, choices=("nmpc", "geometric", "hover"))
    p.add_argument("--timesteps", type=int, default=defaults.timesteps)
    p.add_argument("--seed", type=int, default=defaults.seed)
    p.add_argument("--eval-seeds", type=int, default=defaults.eval_seeds)
    p.add_argument("--eval-max-steps", type=int, default=defaults.eval_max_steps, help="cap evaluation episodes")
    p.add_argument("--out", default=defaults.out)
    return Args(**vars(p.parse_args(argv)))


def main(argv: list[str] | None = None) -> str:
    """Train, evaluate the agent and its base on the same seeds, print and return the table."""
    args = parse_args(argv)
    make_env(args.env_id)  # fails early on a bad id
    # Seeding: train() seeds torch/numpy with args.seed and world i of the training env with seed + i.
    small = args.timesteps < 5_000  # a smoke run: one worker, no periodic evaluation
    cfg = default_config("sac", args.env_id, residual=True, base=args.base, total_timesteps=args.timesteps,
                         seed=args.seed, out=args.out, progress_bar=not small,
                         eval_freq=0 if small else max(args.timesteps // 3, 1), checkpoint_freq=0,
                         **({"sac__learning_starts": 100, "env__n_envs": 1} if small else {}))
    result = train(cfg)
    seeds = list(range(100, 100 + args.eval_seeds))  # held-out scenario seeds, the same for both policies
    episodes = evaluate(args.base, [args.env_id], seeds, label=args.base, max_steps=args.eval_max_steps)
    episodes += evaluate(str(result.final_model), [args.env_id], seeds, label=f"residual_{args.base}",
                         max_steps=args.eval_max_steps)
    table = summary_markdown(summarize(episodes, reference=args.base, n_resamples=500),
                             title=f"Residual SAC on {args.base}, {args.timesteps} steps")
    Path(args.out, "comparison.md").write_text(table)
    print(table)
    return table


if __name__ == "__main__":
    main()
