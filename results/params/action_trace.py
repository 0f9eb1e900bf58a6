"""The offsets a saved NMPC-parameter agent chooses over one episode (docs/training.md, "Fourth pass").

    python results/params/action_trace.py results/params/paired_s0 150

Flies ``training.params.ParamsAgentPolicy`` on FollowRandom-v0 with the given scenario seed (development seeds
100-199 only) and prints the held action's first entry (the desired-distance offset for ``params.action=offset``) at
each decision: its mean, range, first ten and last five values.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import uav_perception_env  # noqa: F401  (registers the ids)
from training.params import ParamsAgentPolicy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="run directory or model .zip of a params.enabled SAC run")
    parser.add_argument("seed", type=int, help="scenario seed, within the development seeds 100-199")
    args = parser.parse_args()
    if not 100 <= args.seed < 200:
        raise ValueError(f"seed must be a development seed in 100-199 (got {args.seed})")
    env = gym.make("UAVPerception/FollowRandom-v0")
    policy = ParamsAgentPolicy(args.run, env)
    obs, info = env.reset(seed=args.seed)
    policy.reset(info)
    offsets, steps, done = [], 0, False
    while not done:
        action, _ = policy.predict(obs)
        if steps % policy.controller.config.hold == 0:
            offsets.append(float(policy.last_info["params"][0]))
        obs, _, terminated, truncated, _ = env.step(action)
        done, steps = terminated or truncated, steps + 1
    x = np.array(offsets)
    print(f"{args.run} seed {args.seed}: {steps} steps, {len(x)} decisions; offset mean {x.mean():+.3f} m, "
          f"min {x.min():+.3f}, max {x.max():+.3f}; first ten {np.round(x[:10], 2).tolist()}, "
          f"last five {np.round(x[-5:], 2).tolist()}")


if __name__ == "__main__":
    main()
