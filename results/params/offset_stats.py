"""The desired-distance offsets a saved NMPC-parameter agent chooses over development episodes, with or without the
camera (docs/training.md, "Seventh pass with `sensing="camera"`").

    python results/params/offset_stats.py results/params/cam_small_s0 --sensing camera --seeds 100:116

Flies ``training.params.ParamsAgentPolicy`` on FollowRandom-v0 (development seeds 100-199 only) and prints one JSON
line: the held offset's mean, mean magnitude, spread, share of decisions at the run's offset bound (within
``AT_BOUND`` of it) and mean change between decisions; under the camera also the share of decisions with the target
measured that step, the mean offset with and without it, and the median target estimate error at the decisions.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import uav_perception_env  # noqa: F401  (registers the ids)
from training.params import ParamsAgentPolicy

AT_BOUND = 0.01  # [m]: an offset this close to the run's bound counts as at it


def _seeds(text: str) -> range:
    low, high = (int(v) for v in text.split(":"))
    if not 100 <= low < high <= 200:
        raise argparse.ArgumentTypeError(f"--seeds must be LOW:HIGH within the development seeds 100:200 (got {text})")
    return range(low, high)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="run directory or model .zip of a params.enabled SAC run")
    parser.add_argument("--sensing", choices=("ideal", "camera"), default="ideal")
    parser.add_argument("--seeds", type=_seeds, default=range(100, 116), help="LOW:HIGH, within 100:200")
    args = parser.parse_args()
    env = gym.make("UAVPerception/FollowRandom-v0", sensing=args.sensing)
    policy = ParamsAgentPolicy(args.run, env)
    offsets, visible, errors, changes = [], [], [], []
    for seed in args.seeds:
        obs, info = env.reset(seed=seed)
        policy.reset(info)
        done, steps, first = False, 0, len(offsets)
        while not done:
            action, _ = policy.predict(obs)
            if steps % policy.controller.config.hold == 0:  # a decision: the offset held for the next M steps
                offsets.append(float(policy.last_info["params"][0]))
                visible.append(bool(info.get("target_visible", True)))
                errors.append(float(info.get("target_estimate_error", 0.0)))
            obs, _, terminated, truncated, info = env.step(action)
            done, steps = terminated or truncated, steps + 1
        changes.extend(np.abs(np.diff(offsets[first:])))  # within the episode
    bound = policy.config.params.offset_bound
    x, seen, err = np.array(offsets), np.array(visible), np.array(errors)
    row = {"run": args.run, "sensing": args.sensing, "seeds": f"{args.seeds.start}:{args.seeds.stop}",
           "decisions": len(x), "mean": round(float(x.mean()), 4), "mean_abs": round(float(np.abs(x).mean()), 4),
           "std": round(float(x.std()), 4), "at_bound": round(float((np.abs(x) > bound - AT_BOUND).mean()), 3),
           "mean_change": round(float(np.mean(changes)), 4)}
    if args.sensing == "camera":
        row |= {"visible_share": round(float(seen.mean()), 3),
                "mean_visible": round(float(x[seen].mean()), 4) if seen.any() else None,
                "mean_unseen": round(float(x[~seen].mean()), 4) if (~seen).any() else None,
                "estimate_error_median": round(float(np.median(err)), 4)}
    print(json.dumps(row))


if __name__ == "__main__":
    main()
