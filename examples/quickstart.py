"""Quickstart: make an env, fly a hover command for a few seconds, save a 3D plot.

    python examples/quickstart.py --env UAVPerception/FollowObstacles-v0 --platform quad_x --out outputs/quickstart

Reads top to bottom: the env is a Gymnasium env; the observation is a flat vector whose
fields are named by ``env.unwrapped.observation_layout``; ``info`` carries the metrics.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import matplotlib
import numpy as np

import uav_perception_env  # noqa: F401  (registers the ids)

matplotlib.use("Agg")


def hover_action(platform) -> np.ndarray:
    """The rate-mode action that commands every rotor to its hover rate."""
    span = platform.omega_max - platform.omega_min
    return (2.0 * (platform.hover_omega - platform.omega_min) / span - 1.0).astype(np.float32)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="UAVPerception/FollowObstacles-v0")
    parser.add_argument("--platform", default="quad_x")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("outputs/quickstart"))
    args = parser.parse_args(argv)

    env = gym.make(args.env, platform=args.platform, render_mode="rgb_array")
    obs, info = env.reset(seed=args.seed)
    layout = env.unwrapped.observation_layout
    action = hover_action(env.unwrapped.platform)
    steps = int(args.seconds / env.unwrapped.sim_config.control_period)
    in_view = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(action)
        in_view.append(info["target_in_fov"])
        if terminated or truncated:
            break
    fields = layout.unpack(obs)
    frame = env.render()
    args.out.mkdir(parents=True, exist_ok=True)
    import matplotlib.pyplot as plt

    plt.imsave(args.out / "trajectory.png", frame)
    env.close()
    summary = {
        "steps": len(in_view),
        "final_position": fields["position"].round(4).tolist(),
        "target_in_view_fraction": float(np.mean(in_view)),
        "termination_reason": info["termination_reason"],
    }
    print(summary)
    return summary


if __name__ == "__main__":
    main()
