"""Quick development evaluation of lean PPO runs on scenario seeds of one batched env (deterministic actor).

World i of a batch reset with seed s plays the episode of ``uavpe evaluate --seeds s+i`` (the vector env seeds
world i with s + i; ``tests/unit/training/test_lean_ppo.py`` holds the agent's observations equal). Per run:
the fraction of episodes that ended early, the target-in-view fraction (IQM), the body-rate-or-speed violation
fraction (IQM and mean) and the benchmark's constraint violation fraction (obstacle, speed or body rate; IQM),
as ``training.evaluate.EpisodeStats`` defines them. For development seeds only (100-199); the held-out
evaluation goes through ``uavpe benchmark``.

    python results/pure_rl/dev_eval.py --seeds 100:200 hover RUN_DIR[/best_model.zip] ...
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from training.agents import resolve_model_path, saved_config
from training.config import default_config
from training.evaluate import iqm
from training.lean_ppo import action_map, env_action, load_agent, make_lean_vec_env

ENV_ID = "UAVPerception/FollowRandom-v0"


def evaluate_run(model: str, first: int, count: int) -> dict[str, float]:
    """The metrics of the module docstring for ``model`` (a lean PPO run or model, or ``hover``: the agent's
    zero action, i.e. the hover command, through the lean PPO defaults' hover band)."""
    if model == "hover":
        cfg, agent = default_config("lean_ppo", ENV_ID), None
    else:
        path = resolve_model_path(model)
        cfg, agent = saved_config(path), load_agent(path)
    env = make_lean_vec_env(cfg, count, evaluation=True)
    band = action_map(cfg, env)
    obs, _ = env.reset(seed=first)
    running = np.ones(count, dtype=np.bool_)
    early = np.zeros(count, dtype=np.bool_)
    steps, view, rate_speed, any_viol = (np.zeros(count) for _ in range(4))
    with torch.no_grad():
        while running.any():
            mean = (np.zeros((count, env.single_action_space.shape[0])) if agent is None
                    else agent.actor(agent.inputs(torch.from_numpy(obs), None)[0]).numpy())
            obs, _, terminated, truncated, info = env.step(env_action(mean, band))
            cv = info["constraint_violations"]
            r = running
            steps[r] += 1
            view[r] += info["target_in_fov"][r]
            rate_speed[r] += (cv["body_rate"] | cv["speed"])[r]
            any_viol[r] += (cv["body_rate"] | cv["speed"] | cv["obstacle"])[r]
            early |= r & terminated
            running = r & ~(terminated | truncated)
    return {"episodes": count, "early_end_fraction": float(early.mean()),
            "in_view_iqm": float(iqm(view / steps)), "rate_speed_violation_iqm": float(iqm(rate_speed / steps)),
            "rate_speed_violation_mean": float(np.mean(rate_speed / steps)),
            "constraint_violation_iqm": float(iqm(any_viol / steps)), "mean_steps": float(steps.mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", help="lean PPO run dirs or model .zip files, or 'hover'")
    parser.add_argument("--seeds", default="100:200", help="FIRST:END (development seeds: within 100:200)")
    parser.add_argument("--json", help="append one JSON line per model to this file")
    args = parser.parse_args()
    first, end = (int(x) for x in args.seeds.split(":"))
    if not (100 <= first < end <= 200):
        raise ValueError(f"--seeds must lie within the development seeds 100:200 (got {args.seeds!r})")
    for model in args.models:
        row = {"model": model, "seeds": args.seeds, **evaluate_run(model, first, end - first)}
        print(json.dumps(row))
        if args.json:
            with Path(args.json).open("a") as f:
                f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
