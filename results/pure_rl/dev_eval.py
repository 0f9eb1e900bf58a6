"""Quick development evaluation of lean PPO runs on scenario seeds of one batched env (deterministic actor).

World i of a batch reset with seed s plays the episode of ``uavpe evaluate --seeds s+i`` (the vector env seeds
world i with s + i; ``tests/unit/training/test_lean_ppo.py`` holds the agent's observations equal). Per run:
the fraction of episodes that ended early, the target-in-view fraction (IQM), the body-rate-or-speed violation
fraction (IQM and mean), the obstacle violation fraction (IQM and mean) and the benchmark's constraint violation
fraction (obstacle, speed or body rate; IQM), as ``training.evaluate.EpisodeStats`` defines them. The env is the
run's own (its saved config: ``FollowRandom-v0``, ``FollowObstaclesRandom-v0``, ...; ``hover`` flies
``FollowRandom-v0``). For development seeds only (100-199); the held-out evaluation goes through ``uavpe benchmark``.
With ``--pool LABEL`` a last row pools the episodes of all the models (e.g. the training seeds of one recipe:
4 x 100 episodes).

    python results/pure_rl/dev_eval.py --seeds 100:200 hover RUN_DIR[/best_model.zip] ... [--pool LABEL]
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


def load_for_eval(model: str, count: int):
    """``(env, agent, band)`` for flying ``model`` (a lean PPO run or model, or ``hover``: the agent's zero action,
    i.e. the hover command, through the lean PPO defaults' hover band; ``agent`` None) on ``count`` batched worlds."""
    if model == "hover":
        cfg, agent = default_config("lean_ppo", ENV_ID), None
    else:
        path = resolve_model_path(model)
        cfg, agent = saved_config(path), load_agent(path)
    env = make_lean_vec_env(cfg, count, evaluation=True)
    return env, agent, action_map(cfg, env)


def policy_steps(env, agent, band, first: int):
    """Fly the deterministic actor (``agent`` None: the zero action) from ``env.reset(seed=first)`` until every
    world's first episode has ended; per vector step yields ``(running, reward, terminated, truncated, info)``,
    ``running`` the worlds still in their first episode before the step (read only)."""
    obs, _ = env.reset(seed=first)
    running = np.ones(env.num_envs, dtype=np.bool_)
    with torch.no_grad():
        while running.any():
            mean = (np.zeros((env.num_envs, env.single_action_space.shape[0])) if agent is None
                    else agent.actor(agent.inputs(torch.from_numpy(obs), None)[0]).numpy())
            obs, reward, terminated, truncated, info = env.step(env_action(mean, band))
            yield running, reward, terminated, truncated, info
            running = running & ~(terminated | truncated)


def episode_metrics(model: str, first: int, count: int) -> dict[str, np.ndarray]:
    """Per episode, for ``model`` (see :func:`load_for_eval`): ``early`` (ended early), ``view``, ``rate_speed`` and
    ``obstacle`` and ``any`` (the fractions of the module docstring) and ``steps``."""
    env, agent, band = load_for_eval(model, count)
    early = np.zeros(count, dtype=np.bool_)
    steps, view, rate_speed, obstacle, any_viol = (np.zeros(count) for _ in range(5))
    for r, _, terminated, _, info in policy_steps(env, agent, band, first):
        cv = info["constraint_violations"]
        steps[r] += 1
        view[r] += info["target_in_fov"][r]
        rate_speed[r] += (cv["body_rate"] | cv["speed"])[r]
        obstacle[r] += cv["obstacle"][r]
        any_viol[r] += (cv["body_rate"] | cv["speed"] | cv["obstacle"])[r]
        early |= r & terminated
    return {"early": early, "view": view / steps, "rate_speed": rate_speed / steps, "obstacle": obstacle / steps,
            "any": any_viol / steps, "steps": steps}


def summarize(e: dict[str, np.ndarray]) -> dict[str, float]:
    """The module docstring's metrics of the episodes ``e`` (:func:`episode_metrics`, possibly pooled)."""
    return {"episodes": len(e["steps"]), "early_end_fraction": float(e["early"].mean()),
            "in_view_iqm": float(iqm(e["view"])), "rate_speed_violation_iqm": float(iqm(e["rate_speed"])),
            "rate_speed_violation_mean": float(np.mean(e["rate_speed"])),
            "obstacle_violation_iqm": float(iqm(e["obstacle"])),
            "obstacle_violation_mean": float(np.mean(e["obstacle"])),
            "constraint_violation_iqm": float(iqm(e["any"])), "mean_steps": float(e["steps"].mean())}


def evaluate_run(model: str, first: int, count: int) -> dict[str, float]:
    """The metrics of the module docstring for ``model`` (see :func:`episode_metrics`)."""
    return summarize(episode_metrics(model, first, count))


def dev_seeds(text: str) -> tuple[int, int]:
    """``FIRST:END`` parsed, refused unless within the development seeds 100:200."""
    first, end = (int(x) for x in text.split(":"))
    if not (100 <= first < end <= 200):
        raise ValueError(f"--seeds must lie within the development seeds 100:200 (got {text!r})")
    return first, end


def print_rows(rows: list[dict], json_path: str | None) -> None:
    """Print each row as a JSON line, and append it to ``json_path`` if given."""
    for row in rows:
        print(json.dumps(row))
        if json_path:
            with Path(json_path).open("a") as f:
                f.write(json.dumps(row) + "\n")



def run_traces(models: list[str], seeds: str, record, events, summary, json_path: str | None = None,
               print_events: bool = False) -> None:
    """The trace scripts' loop: per model, ``record`` its development episodes of ``seeds``, split them into
    ``events`` (printed one JSON line each with ``print_events``), print the model's ``summary`` as one JSON line
    and append it to ``json_path`` if given."""
    first, end = dev_seeds(seeds)
    for model in models:
        rec = record(model, first, end - first)
        rows = events(rec)
        if print_events:
            for r in rows:
                print(json.dumps(r))
        print_rows([{"seeds": seeds, **summary(model, rec, rows)}], json_path)

def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", help="lean PPO run dirs or model .zip files, or 'hover'")
    parser.add_argument("--seeds", default="100:200", help="FIRST:END (development seeds: within 100:200)")
    parser.add_argument("--json", help="append one JSON line per model to this file")
    parser.add_argument("--pool", metavar="LABEL", help="add a row LABEL of all the models' episodes pooled")
    args = parser.parse_args()
    first, end = dev_seeds(args.seeds)
    rows, episodes = [], []
    for model in args.models:
        episodes.append(episode_metrics(model, first, end - first))
        rows.append({"model": model, "seeds": args.seeds, **summarize(episodes[-1])})
    if args.pool:
        pooled = {k: np.concatenate([e[k] for e in episodes]) for k in episodes[0]}
        rows.append({"model": args.pool, "pooled": args.models, "seeds": args.seeds, **summarize(pooled)})
    print_rows(rows, args.json)


if __name__ == "__main__":
    main()
