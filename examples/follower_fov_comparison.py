"""Follower scenario, linear vs fraction FoV constraint (thesis fig. 5.1-5.3, section 5.2.1).

    python examples/follower_fov_comparison.py --out results/follower_fov

For each form writes trajectory_3d_<form>.png, trajectory_2d_<form>.png, slacks_<form>.png,
and a comparison in metrics.json / metrics.md (in-view fraction, slacks, QP failures).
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

FORMS = ("linear", "fraction")


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platform", default="quad_x")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=None, help="stop early (small budget)")
    parser.add_argument("--horizon", type=int, default=50)
    parser.add_argument("--forms", nargs="+", default=list(FORMS), choices=FORMS)
    parser.add_argument("--out", type=Path, default=Path("results/follower_fov"))
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    summary = {}
    for form in args.forms:
        env = gym.make("UAVPerception/Follow-v0", platform=args.platform)
        policy = NMPCPolicy.from_env(env, horizon=args.horizon, fov_form=form)
        rec = run_episode(env, policy, seed=args.seed, max_steps=args.max_steps)
        env.close()
        cam = env.unwrapped.camera
        title = f"Follow-v0, {form} FoV constraint"
        plots.trajectory_3d(rec, cam, out / f"trajectory_3d_{form}.png", f"fig. 5.1: {title}")
        plots.trajectory_2d(rec, cam, out / f"trajectory_2d_{form}.png", f"fig. 5.2: {title}, top view")
        plots.slacks(rec, out / f"slacks_{form}.png", f"fig. 5.3: {title}, slacks")
        m = rec.metrics()
        s = rec.arrays()["slacks"]
        m["max_fov_slack"] = float(np.max(s[:, :2])) if s.size else float("nan")
        in_fov = np.asarray(rec.in_fov)
        lost = np.flatnonzero(in_fov < 0.5)
        m["target_lost_steps"] = int(lost.size)
        m["target_back_in_view_at_s"] = float((lost[-1] + 2) * rec.dt) if lost.size else 0.0
        summary[form] = m
    plots.write_metrics(out, summary, "Follower: linear vs fraction FoV constraint")
    print((out / "metrics.md").read_text())
    return summary


if __name__ == "__main__":
    main()
