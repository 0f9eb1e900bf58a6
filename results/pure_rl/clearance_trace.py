"""Where lean PPO runs enter the clearance d_min on ``FollowObstaclesRandom-v0``: one row per violation.

On development seeds (world i of a batch reset with seed ``FIRST`` plays scenario ``FIRST + i``, as in
``dev_eval.py``), deterministic actor. A violation is a maximal run of steps in which one body (the target, or
obstacle slot l) is closer than the benchmark's 0.99 d_min (``uav_perception_env.info``: the obstacle violation
counts the target too). Per violation: the body, its start step and duration, the depth ``1 - d_closest / d_min``,
at the step before entry the closing speed ``-d|r|/dt`` split into the UAV's part ``r_hat . v_uav`` and the body's
``-r_hat . v_body`` (r the body's position relative to the UAV), the target distance, the cosine between the
directions to the body and to the target (near 1: the body lies on the way to the target), and whether the body
was in the actor's observation (its ``obstacle_mask`` slot; the target is always there).

    python results/pure_rl/clearance_trace.py RUN_DIR [RUN_DIR ...] [--seeds 100:132] [--json OUT.jsonl]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from dev_eval import load_for_eval, run_traces

from training.lean_ppo import env_action
from uav_perception_env import kernels as K
from uav_perception_env.info import VIOLATION_TOLERANCE
from uav_perception_env.state import VEL


def record(model: str, first: int, count: int) -> dict[str, np.ndarray]:
    """Per step (T) and world (B) of the first episodes: distances (T, B, 1 + L; body 0 the target), relative
    positions and body velocities (T, B, 1 + L, 3), UAV velocity (T, B, 3), obstacle mask (T, B, L), running
    (T, B); and d_min (B,), the termination reasons (B,), the control period [s]."""
    env, agent, band = load_for_eval(model, count)
    world = env.unwrapped._world
    obs, _ = env.reset(seed=first)
    running = np.ones(count, dtype=np.bool_)
    reasons = [""] * count
    rows: dict[str, list] = {k: [] for k in ("dist", "rel", "vel", "uav", "mask", "running")}
    d_min = world.world[:, K.W_D_MIN].copy()
    with torch.no_grad():
        while running.any():
            mean = agent.actor(agent.inputs(torch.from_numpy(obs), None)[0]).numpy()
            obs, _, terminated, truncated, info = env.step(env_action(mean, band))
            raw = world.layout.unpack(world.obs)
            rows["running"].append(running.copy())
            rows["dist"].append(np.column_stack([info["target_distance"], info["obstacle_distances"]]))
            rows["rel"].append(np.concatenate([raw["target_rel_position"][:, None], raw["obstacle_rel_positions"]], 1))
            rows["vel"].append(np.concatenate([raw["target_velocity"][:, None], raw["obstacle_velocities"]], 1))
            rows["uav"].append(world.state[:, VEL].copy())
            rows["mask"].append(info["obstacle_mask"].copy())
            for i in np.flatnonzero(running & terminated):
                reasons[i] = str(info["termination_reason"][i])
            running = running & ~(terminated | truncated)
    out = {k: np.array(v) for k, v in rows.items()}
    out["d_min"], out["reasons"], out["period"] = d_min, np.array(reasons), world.config.control_period
    return out


def violations(rec: dict[str, np.ndarray]) -> list[dict]:
    """The module docstring's rows of the recording ``rec`` (:func:`record`)."""
    dist, run, period = rec["dist"], rec["running"], float(rec["period"])
    inside = (dist < (1.0 - VIOLATION_TOLERANCE) * rec["d_min"][None, :, None]) & run[..., None]
    rows = []
    for b in range(dist.shape[1]):
        for j in range(dist.shape[2]):
            flags = np.concatenate([[False], inside[:, b, j], [False]])
            edges = np.flatnonzero(np.diff(flags.astype(np.int8)))
            for start, stop in zip(edges[::2], edges[1::2], strict=True):
                before = max(start - 1, 0)
                r = rec["rel"][before, b, j]
                r_hat = r / max(np.linalg.norm(r), 1e-9)
                t_hat = rec["rel"][before, b, 0] / max(np.linalg.norm(rec["rel"][before, b, 0]), 1e-9)
                uav_part = float(r_hat @ rec["uav"][before, b])
                body_part = float(-r_hat @ rec["vel"][before, b, j])
                rows.append({
                    "world": b, "body": "target" if j == 0 else f"obstacle {j - 1}", "start": int(start),
                    "steps": int(stop - start), "seconds": float((stop - start) * period),
                    "depth": float(1.0 - dist[start:stop, b, j].min() / rec["d_min"][b]),
                    "closing": uav_part + body_part, "closing_uav": uav_part, "closing_body": body_part,
                    "target_distance": float(dist[before, b, 0]),
                    "cos_body_target": float(r_hat @ t_hat) if j else 1.0,
                    "in_observation": bool(j == 0 or rec["mask"][before, b, j - 1]),
                    "episode_end": str(rec["reasons"][b]),
                })
    return rows


def summary(model: str, rec: dict[str, np.ndarray], rows: list[dict]) -> dict:
    """Counts and quantiles of the violations ``rows`` of ``model`` (the recording ``rec``)."""
    steps = rec["running"].sum(0)
    obstacle = [r for r in rows if r["body"] != "target"]

    def q(key: str, rs: list[dict]) -> list[float]:
        return [round(float(x), 3) for x in np.quantile([r[key] for r in rs], [0.1, 0.5, 0.9])] if rs else []

    return {
        "model": model, "episodes": int(len(steps)), "violation_runs": len(rows),
        "target_runs": len(rows) - len(obstacle), "obstacle_runs": len(obstacle),
        "violation_steps_target": int(sum(r["steps"] for r in rows if r["body"] == "target")),
        "violation_steps_obstacle": int(sum(r["steps"] for r in obstacle)), "steps": int(steps.sum()),
        "episodes_with_violation": len({r["world"] for r in rows}),
        "depth_q10_50_90": q("depth", rows), "seconds_q10_50_90": q("seconds", rows),
        "obstacle_closing_uav_q10_50_90": q("closing_uav", obstacle),
        "obstacle_closing_body_q10_50_90": q("closing_body", obstacle),
        "obstacle_cos_to_target_q10_50_90": q("cos_body_target", obstacle),
        "obstacle_uav_closes_more": sum(r["closing_uav"] > r["closing_body"] for r in obstacle),
        "obstacle_not_in_observation": sum(not r["in_observation"] for r in obstacle),
        "target_distance_at_entry_q10_50_90": q("target_distance", rows),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", help="lean PPO run dirs or model .zip files")
    parser.add_argument("--seeds", default="100:132", help="FIRST:END (development seeds: within 100:200)")
    parser.add_argument("--json", help="append one summary JSON line per model to this file")
    parser.add_argument("--rows", action="store_true", help="also print every violation")
    a = parser.parse_args()
    run_traces(a.models, a.seeds, record, violations, summary, a.json, a.rows)

if __name__ == "__main__":
    main()
