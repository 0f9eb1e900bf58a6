"""Trajectory tracking with the target kept in view (thesis fig. 5.7-5.8, section 5.3).

    python examples/track_trajectory.py --out results/track_trajectory

writes trajectory_3d.png, trajectory_2d.png, state_vs_reference.png (with the N/2 and N
step predictions), distances.png, metrics.json and metrics.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import uav_perception_env  # noqa: F401
from controllers import NMPCPolicy
from controllers import plotting as plots
from controllers.rollout import run_episode


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platform", default="quad_x")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=None, help="stop early (small budget)")
    parser.add_argument("--horizon", type=int, default=50)
    parser.add_argument("--out", type=Path, default=Path("results/track_trajectory"))
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    env = gym.make("UAVPerception/TrackTrajectory-v0", platform=args.platform)
    policy = NMPCPolicy.from_env(env, horizon=args.horizon)
    rec = run_episode(env, policy, seed=args.seed, max_steps=args.max_steps)
    env.close()
    cam = env.unwrapped.camera
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    title = f"TrackTrajectory-v0 ({args.platform})"
    plots.trajectory_3d(rec, cam, out / "trajectory_3d.png", f"fig. 5.7: tracking with the target in view, {title}")
    plots.trajectory_2d(rec, cam, out / "trajectory_2d.png", f"fig. 5.7: {title}, top view")
    plots.state_vs_reference(rec, out / "state_vs_reference.png",
                             f"fig. 5.8: state vs reference and predictions, {title}")
    plots.distances(rec, out / "distances.png", rec.scenario.d_min, f"distance to the other UAV, {title}")
    m = rec.metrics()
    m["distance_to_goal"] = float(np.linalg.norm(np.asarray(rec.positions[-1]) - np.array([4.0, 2.0, 0.0])))
    plots.write_metrics(out, m, f"NMPC trajectory tracking: {title}")
    print((out / "metrics.md").read_text())
    return m


if __name__ == "__main__":
    main()
