"""Which bounds a lean PPO policy breaks, when in the episode, by how much, and what ends its early episodes.

On development seeds of one batched ``FollowRandom-v0`` env (deterministic actor; world i plays the episode of
``uavpe evaluate --seeds FIRST+i``, as ``dev_eval.py``). Per model, one JSON line: the fraction of steps over the
body-rate bound only, the speed bound only, and both; the violation fraction per tenth of the episode (steps
0-53, 53-106, ...) and the median survival factor exp(r_task) per tenth (r_task: the env's reward without its
``alive`` and ``termination`` terms; inside the survival reward a violation costs a share of this factor);
quantiles of the relative excess (|omega|_inf / omega_max - 1 and |v| / v_max - 1 on the violating steps); the
termination reasons of the early ends (a collision with the target or an obstacle), with their step.

    python results/pure_rl/violation_profile.py --seeds 100:200 RUN_DIR[/final_model.zip] ...
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np
from dev_eval import dev_seeds, load_for_eval, policy_steps, print_rows

from uav_perception_env import kernels as K

PHASES = 10
"""The episode is cut into this many equal parts of its full length (``max_episode_steps``)."""


def profile(model: str, first: int, count: int) -> dict:
    """The profile of the module docstring for the lean PPO model ``model`` on seeds ``first .. first+count-1``."""
    env, agent, band = load_for_eval(model, count)
    world, platform = env.unwrapped._world, env.unwrapped.platform
    horizon = int(world._max_steps if env.unwrapped.max_episode_steps is None else env.unwrapped.max_episode_steps)
    step = np.zeros(count, dtype=np.int64)
    kinds = Counter()
    phase_steps, phase_viol = np.zeros(PHASES), np.zeros(PHASES)
    factors: list[list[float]] = [[] for _ in range(PHASES)]
    rate_excess, speed_excess, ends = [], [], []
    for r, reward, terminated, _, info in policy_steps(env, agent, band, first):
        cv = info["constraint_violations"]
        rate, speed = cv["body_rate"] & r, cv["speed"] & r
        kinds["steps"] += int(r.sum())
        kinds["rate_only"] += int((rate & ~speed).sum())
        kinds["speed_only"] += int((speed & ~rate).sum())
        kinds["both"] += int((rate & speed).sum())
        phase = np.minimum(step * PHASES // horizon, PHASES - 1)
        np.add.at(phase_steps, phase[r], 1)
        np.add.at(phase_viol, phase[r], (rate | speed)[r])
        terms = info["reward_terms"]
        factor = np.exp(reward - terms["alive"] - terms["termination"])
        for b in np.flatnonzero(r):
            factors[phase[b]].append(float(factor[b]))
        rate_excess += list(world.metrics[K.M_BODY_RATE, rate] / platform.max_body_rate - 1.0)
        speed_excess += list(world.metrics[K.M_SPEED, speed] / platform.max_speed - 1.0)
        for b in np.flatnonzero(r & terminated):
            reason = str(info["termination_reason"][b])
            if reason == "collision":  # with the target or an obstacle
                target = info["target_distance"][b] <= info["min_obstacle_distance"][b]
                reason += "_target" if target else "_obstacle"
            ends.append((reason, int(step[b]) + 1))
        step[r] += 1
    q = (0.5, 0.9, 0.99)

    def quantiles(x: list[float]) -> list[float]:
        return [round(float(v), 3) for v in np.quantile(x, q)] if x else []

    total = kinds["steps"]
    return {"model": model, "seeds": f"{first}:{first + count}", "steps": total,
            "rate_only": kinds["rate_only"] / total, "speed_only": kinds["speed_only"] / total,
            "both": kinds["both"] / total,
            "violation_by_phase": [round(float(v), 4) for v in phase_viol / np.maximum(phase_steps, 1)],
            "survival_factor_median_by_phase": [round(float(np.median(f)), 3) if f else None for f in factors],
            "rate_excess_q50_q90_q99": quantiles(rate_excess), "speed_excess_q50_q90_q99": quantiles(speed_excess),
            "early_ends": dict(Counter(reason for reason, _ in ends)),
            "early_end_steps": sorted(s for _, s in ends)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", help="lean PPO run dirs or model .zip files")
    parser.add_argument("--seeds", default="100:200", help="FIRST:END (development seeds: within 100:200)")
    parser.add_argument("--json", help="append one JSON line per model to this file")
    args = parser.parse_args()
    first, end = dev_seeds(args.seeds)
    for model in args.models:
        print_rows([profile(model, first, end - first)], args.json)


if __name__ == "__main__":
    main()
