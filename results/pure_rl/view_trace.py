"""Where lean PPO runs lose the target from view on ``FollowObstaclesRandom-v0``: one row per loss of view.

On development seeds (world i of a batch reset with seed ``FIRST`` plays scenario ``FIRST + i``, as in
``dev_eval.py``), deterministic actor. A loss is a maximal run of steps with the target outside the camera's FoV
(``info["target_in_fov"]`` False, the benchmark's in-view metric). Per loss: its start step and duration, at the
step before it the target distance, the closest obstacle's distance over d_min and whether the vehicle was then
inside the clearance margin ``(1 + m) d_min`` of an obstacle (m = ``--margin``, 0.5 as in the fine-tunes) or had
been in the second before, the side through which the target left the FoV (from the true camera-frame position
the observation's ``target_camera`` holds at the last in-view step: ``horizontal`` |x| over the half-FoV,
``vertical`` |y|), the vehicle's yaw rate and its height above the target. The summary: the out-of-view
fraction, the share of its steps in losses that started near an obstacle, at a target distance above ``2 d*``,
through each side, the quantiles, and the mean height above the target per 200 steps of the episode.

    python results/pure_rl/view_trace.py RUN_DIR [RUN_DIR ...] [--seeds 100:132] [--margin 0.5] [--json OUT.jsonl]
"""

from __future__ import annotations

import argparse

import numpy as np
from dev_eval import load_for_eval, policy_steps, run_traces

from uav_perception_env import kernels as K
from uav_perception_env.state import RATE


def record(model: str, first: int, count: int) -> dict[str, np.ndarray]:
    """Per step (T) and world (B): in view, target distance, closest obstacle distance (inf without one), the target
    in the camera frame (T, B, 3), the vehicle's height above the target, the yaw rate, running; and d_min (B,), the
    control period [s]."""
    env, agent, band = load_for_eval(model, count)
    world = env.unwrapped._world
    rows: dict[str, list] = {k: [] for k in ("fov", "dist", "obst", "cam", "height", "yaw", "running")}
    for running, _, _, _, info in policy_steps(env, agent, band, first):
        raw = world.layout.unpack(world.obs)
        rows["running"].append(running.copy())
        rows["fov"].append(np.asarray(info["target_in_fov"], dtype=np.bool_).copy())
        rows["dist"].append(np.asarray(info["target_distance"]).copy())
        rows["obst"].append(np.min(info["obstacle_distances"], axis=1, initial=np.inf))
        rows["cam"].append(raw["target_camera"].copy())
        rows["height"].append(-raw["target_rel_position"][:, 2].copy())
        rows["yaw"].append(world.state[:, RATE.stop - 1].copy())
    out = {k: np.array(v) for k, v in rows.items()}
    out["d_min"] = world.world[:, K.W_D_MIN].copy()
    out["period"] = float(world.config.control_period)
    return out


def losses(rec: dict[str, np.ndarray], margin: float, d_star: float) -> list[dict]:
    """The module docstring's rows of the recording ``rec`` (:func:`record`)."""
    out_of_view = ~rec["fov"] & rec["running"]
    period = rec["period"]
    look_back = max(int(round(1.0 / period)), 1)
    rows = []
    for b in range(out_of_view.shape[1]):
        flags = np.concatenate([[False], out_of_view[:, b], [False]])
        edges = np.flatnonzero(np.diff(flags.astype(np.int8)))
        near = rec["obst"][:, b] < (1.0 + margin) * rec["d_min"][b]
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            before = max(start - 1, 0)
            cx, cy, cz = rec["cam"][before, b]
            depth = max(cz, 1e-9)
            rows.append({
                "world": b, "start": int(start), "steps": int(stop - start),
                "target_distance": float(rec["dist"][before, b]),
                "obstacle_over_d_min": float(rec["obst"][before, b] / rec["d_min"][b]),
                "near_obstacle": bool(near[before]),
                "near_obstacle_last_second": bool(near[max(start - look_back, 0):start + 1].any()),
                "far": bool(rec["dist"][before, b] > 2.0 * d_star),
                "side": "behind" if cz <= 0 else ("horizontal" if abs(cx) / depth >= abs(cy) / depth else "vertical"),
                "yaw_rate": float(rec["yaw"][before, b]),
                "height_above_target": float(rec["height"][before, b]),
                "at_start": bool(start == 0),
            })
    return rows


def summary(model: str, rec: dict[str, np.ndarray], rows: list[dict]) -> dict:
    """Counts, step shares and quantiles of the losses ``rows`` of ``model`` (the recording ``rec``)."""
    steps = int(rec["running"].sum())
    lost = sum(r["steps"] for r in rows)

    def share(key: str, value: object = True) -> float:
        return round(sum(r["steps"] for r in rows if r[key] == value) / max(lost, 1), 3)

    def q(key: str) -> list[float]:
        return [round(float(x), 3) for x in np.quantile([r[key] for r in rows], [0.1, 0.5, 0.9])] if rows else []

    per_episode = (~rec["fov"] & rec["running"]).sum(0) / np.maximum(rec["running"].sum(0), 1)
    return {
        "model": model, "episodes": int(rec["running"].shape[1]), "steps": steps,
        "out_of_view_fraction": round(lost / max(steps, 1), 4),
        "out_of_view_per_episode_q50_75_90": [round(float(x), 3) for x in np.quantile(per_episode, [0.5, 0.75, 0.9])],
        "losses": len(rows), "lost_steps": lost,
        "share_at_episode_start": share("at_start"), "share_near_obstacle": share("near_obstacle"),
        "share_near_obstacle_last_second": share("near_obstacle_last_second"), "share_far": share("far"),
        "share_horizontal": share("side", "horizontal"), "share_vertical": share("side", "vertical"),
        "share_behind": share("side", "behind"),
        "loss_steps_q10_50_90": q("steps"), "target_distance_at_loss_q10_50_90": q("target_distance"),
        "obstacle_over_d_min_at_loss_q10_50_90": q("obstacle_over_d_min"), "yaw_rate_at_loss_q10_50_90": q("yaw_rate"),
        "height_above_target_at_loss_q10_50_90": q("height_above_target"),
        "height_above_target_per_200_steps": [round(float(h[r].mean()), 3) for h, r in (
            (rec["height"][a:a + 200], rec["running"][a:a + 200]) for a in range(0, len(rec["height"]), 200))],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", help="lean PPO run dirs or model .zip files")
    parser.add_argument("--seeds", default="100:132", help="FIRST:END (development seeds: within 100:200)")
    parser.add_argument("--margin", type=float, default=0.5, help="the clearance margin m (fraction of d_min)")
    parser.add_argument("--d-star", type=float, default=1.5, help="the desired target distance d* [m]")
    parser.add_argument("--json", help="append one summary JSON line per model to this file")
    parser.add_argument("--rows", action="store_true", help="also print every loss")
    a = parser.parse_args()
    run_traces(a.models, a.seeds, record, lambda rec: losses(rec, a.margin, a.d_star), summary, a.json, a.rows)

if __name__ == "__main__":
    main()
