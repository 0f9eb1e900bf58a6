"""Per-step reward terms of the hover command and of uniform random actions (which crash) on FollowRandom-v0,
development seeds 100-163 (docs/training.md, "Pure RL under mismatch: what made it learn").

    python results/pure_rl/reward_terms.py
"""

import gymnasium as gym
import numpy as np

import uav_perception_env  # noqa: F401  (registers the ids)
from training.envs import HoverActionMap
from uav_perception_env.rewards import REWARD_TERMS

n = 64
for name in ("hover", "random"):
    env = gym.make_vec("UAVPerception/FollowRandom-v0", num_envs=n, vectorization_mode="vector_entry_point")
    band = HoverActionMap(env.unwrapped.platform, 0.3)
    obs, _ = env.reset(seed=100)
    rng = np.random.default_rng(0)
    running = np.ones(n, bool)
    sums = {k: np.zeros(n) for k in REWARD_TERMS}
    steps = np.zeros(n)
    while running.any():
        a = np.zeros((n, 4)) if name == "hover" else rng.uniform(-1, 1, (n, 4))
        obs, r, te, tr, info = env.step(band(a).astype(np.float32))
        for k in REWARD_TERMS:
            sums[k][running] += info["reward_terms"][k][running]
        steps[running] += 1
        running &= ~(te | tr)
    tot = sum(sums.values())
    print(name, "len", np.percentile(steps, [0, 50, 100]), "return median", np.median(tot))
    for k in REWARD_TERMS:
        print(f"  {k:20s} per-step mean {np.sum(sums[k]) / steps.sum():8.3f}")
