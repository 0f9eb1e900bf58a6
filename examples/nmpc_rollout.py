"""NMPC rollout of UAVPerception/FollowObstacles-v0 (thesis fig. 5.4-5.6): plots and metrics.

    python examples/nmpc_rollout.py --out results/nmpc_rollout

writes trajectory_3d.png, trajectory_2d.png, distances.png, rotor_rates.png, slacks.png,
metrics.json and metrics.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym

import uav_perception_env  # noqa: F401  (registers the ids)
from controllers import NMPCPolicy
from controllers import plotting as plots
from controllers.rollout import run_episode


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="UAVPerception/FollowObstacles-v0")
    parser.add_argument("--platform", default="quad_x", help="quad_x, quad_plus, hexa or tilted_hexa")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=None, help="stop early (small budget)")
    parser.add_argument("--horizon", type=int, default=50, help="N shooting intervals")
    parser.add_argument("--out", type=Path, default=Path("results/nmpc_rollout"))
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    env = gym.make(args.env_id, platform=args.platform)
    policy = NMPCPolicy.from_env(env, horizon=args.horizon)
    rec = run_episode(env, policy, seed=args.seed, max_steps=args.max_steps)
    env.close()
    camera = env.unwrapped.camera
    d_min = rec.scenario.d_min
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    title = f"{args.env_id} ({args.platform})"
    plots.trajectory_3d(rec, camera, out / "trajectory_3d.png", title)
    plots.trajectory_2d(rec, camera, out / "trajectory_2d.png", title)
    plots.distances(rec, out / "distances.png", d_min)
    plots.rotor_rates(rec, out / "rotor_rates.png")
    plots.slacks(rec, out / "slacks.png", "slack variables (first stage)")
    metrics = {"env_id": args.env_id, "platform": args.platform, "seed": args.seed, "horizon": args.horizon,
               "d_min": d_min, **rec.metrics()}
    plots.write_metrics(out, metrics, f"NMPC rollout: {title}")
    print((out / "metrics.md").read_text())
    return metrics


if __name__ == "__main__":
    main()
