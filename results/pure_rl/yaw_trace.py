"""Why lean PPO runs leave the arena late on ``FollowObstaclesRandom-v0``: the yaw spin-up, in three measurements.

On development seeds (world i of a batch reset with seed ``FIRST`` plays scenario ``FIRST + i``, as in
``dev_eval.py``), deterministic actors:

- ``rates MODEL``: per 50-step window, the mean |omega_x|, |omega_y|, the mean yaw rate omega_z and the speed |v|
  over the worlds (true states), and the early ends.
- ``handover A B T``: ``A`` flies steps 0..T-1, then ``B`` flies from ``A``'s state (both runs of one recipe, so
  one observation layout); the early ends.
- ``damper MODEL F``: after every control step the true yaw rate is multiplied by ``F`` (an ideal yaw damper for
  F < 1, the plain episode for F = 1); the early ends.

    python results/pure_rl/yaw_trace.py rates RUN_DIR [--seeds 100:132]
    python results/pure_rl/yaw_trace.py handover RUN_A RUN_B 450
    python results/pure_rl/yaw_trace.py damper RUN_DIR 0.9
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np
import torch
from dev_eval import dev_seeds, load_for_eval

from training.agents import resolve_model_path
from training.lean_ppo import env_action, load_agent
from uav_perception_env.state import RATE, VEL


def fly(env, band, agent_at, first: int, after_step=None, steps: int = 10**6):
    """Fly ``agent_at(t)``'s deterministic actor from ``env.reset(seed=first)`` until every world's first episode
    ended (or ``steps``); ``after_step(state)`` may edit the true states after each step. Returns the
    termination reason per world ("" for a full episode) and the true states per step (T, B, n_x)."""
    obs, _ = env.reset(seed=first)
    world = env.unwrapped._world
    n = env.num_envs
    running, reasons, states = np.ones(n, dtype=np.bool_), [""] * n, []
    with torch.no_grad():
        for t in range(steps):
            if not running.any():
                break
            agent = agent_at(t)
            mean = agent.actor(agent.inputs(torch.from_numpy(obs), None)[0]).numpy()
            obs, _, terminated, truncated, info = env.step(env_action(mean, band))
            for i in np.flatnonzero(running & terminated):
                reasons[i] = str(info["termination_reason"][i])
            running &= ~(terminated | truncated)
            states.append(np.where(running[:, None], world.state, np.nan))
            if after_step is not None:
                after_step(world.state)
    return reasons, np.array(states)


def early_ends(reasons: list[str]) -> str:
    """``"n of N (reason: count, ...)"``."""
    counts = Counter(r for r in reasons if r)
    return f"{sum(counts.values())} of {len(reasons)} {dict(counts)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("rates", "handover", "damper"))
    parser.add_argument("args", nargs="+", help="rates: RUN; handover: RUN_A RUN_B T; damper: RUN F")
    parser.add_argument("--seeds", default="100:132", help="FIRST:END (development seeds: within 100:200)")
    a = parser.parse_args()
    first, end = dev_seeds(a.seeds)
    env, agent, band = load_for_eval(a.args[0], end - first)
    if a.mode == "rates":
        reasons, x = fly(env, band, lambda t: agent, first)
        print("steps      |wx|   |wy|   wz mean  |v|")
        for t in range(0, x.shape[0], 50):
            w, v = x[t:t + 50, :, RATE], np.linalg.norm(x[t:t + 50, :, VEL], axis=-1)
            print(f"{t:4d}-{t + 49:<4d} {np.nanmean(np.abs(w[..., 0])):.3f}  {np.nanmean(np.abs(w[..., 1])):.3f}  "
                  f"{np.nanmean(w[..., 2]):+.3f}  {np.nanmean(v):.2f}")
        print("early ends", early_ends(reasons))
    elif a.mode == "handover":
        other, switch = load_agent(resolve_model_path(a.args[1])), int(a.args[2])
        reasons, _ = fly(env, band, lambda t: agent if t < switch else other, first)
        print(f"{a.args[0]} until step {switch}, then {a.args[1]}: early ends {early_ends(reasons)}")
    else:
        factor = float(a.args[1])

        def damp(state: np.ndarray) -> None:
            state[:, RATE.stop - 1] *= factor

        reasons, _ = fly(env, band, lambda t: agent, first, after_step=damp)
        print(f"{a.args[0]} with the yaw rate x {factor} after every step: early ends {early_ends(reasons)}")


if __name__ == "__main__":
    main()
