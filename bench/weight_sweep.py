"""How the NMPC's perception weights trade view against distance under model mismatch.

Evaluates the thesis's NMPC and the offset-free NMPC (``NMPCConfig(disturbance_observer=True)``)
with changed follower weights (:func:`controllers.weights.follower`, eq. 4.29) on held-out
scenarios: FollowRandom-v0 seeds 100-119 by default, none of which the benchmark (seeds 0-49)
uses. This sweep chose :func:`controllers.weights.follower_view` (w_tgt = 40, the ``c40r10`` row)
for the ``nmpc_offset_free_view`` policy: the best view at the lowest distance error, no episode
ended early, one weight changed.

Usage::

    python bench/weight_sweep.py                          # every configuration, seeds 100-119
    python bench/weight_sweep.py --configs thesis base c40r10 --first-seed 100 --seeds 5
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

from controllers import NMPCConfig, NMPCPolicy, follower
from training.evaluate import evaluate, iqm

# label -> (offset-free, changes to the follower weights)
CONFIGS: dict[str, tuple[bool, dict[str, float]]] = {
    "thesis": (False, {}),
    "thesis_c40": (False, {"centering": 40.0, "centering_rate": 20.0}),
    "base": (True, {}),
    "c20": (True, {"centering": 20.0, "centering_rate": 20.0}),
    "c40": (True, {"centering": 40.0, "centering_rate": 20.0}),
    "c40r10": (True, {"centering": 40.0}),
    "c40r40": (True, {"centering": 40.0, "centering_rate": 40.0}),
    "c80": (True, {"centering": 80.0, "centering_rate": 40.0}),
    "fov1e4": (True, {"fov_horizontal": 1e4, "fov_vertical": 1e4}),
    "c40fov1e4": (True, {"centering": 40.0, "centering_rate": 20.0, "fov_horizontal": 1e4, "fov_vertical": 1e4}),
    "dist1": (True, {"target_distance": 1.0}),
    "c40d1": (True, {"centering": 40.0, "centering_rate": 20.0, "target_distance": 1.0}),
}


def factory(offset_free: bool, changes: dict[str, float]):
    """``env -> NMPCPolicy`` with the follower weights changed by ``changes``."""

    def make(env: gym.Env) -> NMPCPolicy:
        return NMPCPolicy.from_env(env, NMPCConfig(disturbance_observer=offset_free),
                                   weights=follower().with_changes(**changes))

    return make


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="UAVPerception/FollowRandom-v0")
    parser.add_argument("--first-seed", type=int, default=100, help="first scenario seed (default: %(default)s)")
    parser.add_argument("--seeds", type=int, default=20, help="number of scenario seeds (default: %(default)s)")
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    args = parser.parse_args()

    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"{args.env}, seeds {seeds.start}-{seeds.stop - 1}")
    print(f"{'config':>10} {'offset-free':>11} {'in view IQM':>11} {'mean':>6} {'dist err IQM':>12} "
          f"{'violations':>10} {'ended early':>11}  weights changed")
    for label in args.configs:
        offset_free, changes = CONFIGS[label]
        episodes = evaluate(factory(offset_free, changes), [args.env], seeds, label=label, progress=True)
        view = np.array([e.in_view_fraction for e in episodes])
        dist = np.array([e.distance_error for e in episodes])
        violations = np.mean([e.constraint_violation_fraction for e in episodes])
        ended = sum(e.termination_reason != "" for e in episodes)
        print(f"{label:>10} {offset_free!s:>11} {iqm(view):11.3f} {view.mean():6.3f} {iqm(dist):12.3f} "
              f"{violations:10.4f} {ended:11d}  {changes or '-'}")


if __name__ == "__main__":
    main()
