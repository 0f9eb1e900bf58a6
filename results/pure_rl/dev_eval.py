"""Quick development evaluation of lean PPO runs on scenario seeds of one batched env (deterministic actor).

World i of a batch reset with seed s plays the episode of ``uavpe evaluate --seeds s+i`` (the vector env seeds
world i with s + i; ``tests/unit/training/test_lean_ppo.py`` holds the agent's observations equal). Per run:
the fraction of episodes that ended early, the target-in-view fraction (IQM), the body-rate-or-speed violation
fraction (IQM and mean) and the benchmark's constraint violation fraction (obstacle, speed or body rate; IQM),
as ``training.evaluate.EpisodeStats`` defines them. For development seeds only (100-199); the held-out
evaluation goes through ``uavpe benchmark``.

    python results/pure_rl/dev_eval.py --seeds 100:200 RUN_DIR[/best_model.zip] ...
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from training.agents import resolve_model_path, saved_config
from training.evaluate import iqm
from training.lean_ppo import action_map, env_action, load_agent, make_lean_vec_env


def evaluate_run(model: str, first: int, count: int) -> dict[str, float]:
    path = resolve_model_path(model)
    cfg = saved_config(path)
    agent = load_agent(path)
    env = make_lean_vec_env(cfg, count, evaluation=True)
    band = action_map(cfg, env)
    obs, _ = env.reset(seed=first)
    running = np.ones(count, dtype=np.bool_)
    early = np.zeros(count, dtype=np.bool_)
    steps, view, rate_speed, any_viol = (np.zeros(count) for _ in range(4))
    with torch.no_grad():
        while running.any():
            mean = agent.actor(agent.inputs(torch.from_numpy(obs), None)[0]).numpy()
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
    parser.add_argument("models", nargs="+")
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
