"""Run one episode of a policy on an env and record what the figures and metrics need."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uav_perception_env.simulator import CONTROL_PERIOD


@dataclass
class EpisodeRecord:
    """Per-step arrays of one episode (step k is the state after the k-th action)."""

    positions: list = field(default_factory=list)
    quaternions: list = field(default_factory=list)
    velocities: list = field(default_factory=list)
    rotor_rates: list = field(default_factory=list)
    target: list = field(default_factory=list)
    obstacles: list = field(default_factory=list)
    reference: list = field(default_factory=list)
    in_fov: list = field(default_factory=list)
    target_distance: list = field(default_factory=list)
    obstacle_distances: list = field(default_factory=list)
    min_obstacle_distance: list = field(default_factory=list)
    tracking_error: list = field(default_factory=list)
    slacks: list = field(default_factory=list)
    pred_half: list = field(default_factory=list)
    pred_full: list = field(default_factory=list)
    times: list = field(default_factory=list)
    statuses: list = field(default_factory=list)
    fallbacks: list = field(default_factory=list)
    terminated: bool = False
    truncated: bool = False
    termination_reason: str = ""
    scenario: Any = None
    dt: float = CONTROL_PERIOD
    slack_names: tuple[str, ...] = ()

    def arrays(self) -> dict[str, np.ndarray]:
        keys = ("positions", "quaternions", "velocities", "rotor_rates", "target", "obstacles", "reference", "in_fov",
                "target_distance", "obstacle_distances", "min_obstacle_distance", "tracking_error", "slacks",
                "pred_half", "pred_full")
        return {k: np.asarray(getattr(self, k), dtype=float) for k in keys}

    def metrics(self, d_min: float | None = None) -> dict[str, Any]:
        """Summary numbers: FoV fraction, distances, tracking, timing, fallbacks."""
        d_min = self.scenario.d_min if d_min is None and self.scenario is not None else d_min
        a = self.arrays()
        all_times = np.array([t.get("total", np.nan) for t in self.times]) * 1e3
        # the first step runs the initial SQP iterations (and compiles on a cold cache): reported apart
        total = all_times[1:]
        bodies = np.minimum(a["min_obstacle_distance"], a["target_distance"])
        out = {
            "steps": len(self.positions),
            "terminated": self.terminated,
            "termination_reason": self.termination_reason,
            "target_in_view_fraction": float(np.mean(a["in_fov"])) if len(a["in_fov"]) else float("nan"),
            "min_obstacle_distance": float(np.min(a["min_obstacle_distance"])) if len(a["in_fov"]) else float("nan"),
            "min_target_distance": float(np.min(a["target_distance"])) if len(a["in_fov"]) else float("nan"),
            "min_distance_over_d_min": float(np.min(bodies) / d_min) if (d_min and len(bodies)) else float("nan"),
            "final_position": a["positions"][-1].tolist() if len(a["positions"]) else None,
            "step_time_ms_median": float(np.median(total)) if total.size else float("nan"),
            "step_time_ms_p95": float(np.percentile(total, 95)) if total.size else float("nan"),
            "step_time_ms_max": float(np.max(total)) if total.size else float("nan"),
            "first_step_ms": float(all_times[0]) if all_times.size else float("nan"),
            "fallback_steps": int(sum(f != "none" for f in self.fallbacks)),
            "qp_statuses": {s: self.statuses.count(s) for s in sorted(set(self.statuses))},
        }
        if np.any(np.isfinite(a["tracking_error"])):
            out["final_tracking_error"] = float(a["tracking_error"][-1])
        return out


def run_episode(env: Any, policy: Any, seed: int | None = 0, max_steps: int | None = None) -> EpisodeRecord:
    """Roll ``policy`` (``predict``/``reset``/``last_info``) on ``env`` until the episode ends."""
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    base = env.unwrapped
    scenario = info["scenario"]
    ocp = getattr(policy, "ocp", None)
    rec = EpisodeRecord(scenario=scenario, dt=base.sim_config.control_period,
                        slack_names=tuple(getattr(ocp, "slack_names", ())))
    layout = base.observation_layout
    n_half = None
    step = 0
    while True:
        action, _ = policy.predict(obs)
        li = getattr(policy, "last_info", {}) or {}
        obs, _, terminated, truncated, info = env.step(action)
        f = layout.unpack(obs.astype(float))
        rec.positions.append(f["position"])
        rec.quaternions.append(f["quaternion"])
        rec.velocities.append(f["velocity"])
        rec.rotor_rates.append(f["rotor_rates"])
        rec.target.append(f["position"] + f["target_rel_position"])
        rel = f["obstacle_rel_positions"].reshape(-1, 3)
        mask = f["obstacle_mask"] > 0.5
        rec.obstacles.append(np.where(mask[:, None], f["position"] + rel, np.nan))
        rec.reference.append(f["position"] + f["reference_rel_positions"].reshape(-1, 3)[0]
                             if f["has_reference"][0] > 0.5 else np.full(3, np.nan))
        rec.in_fov.append(float(info["target_in_fov"]))
        rec.target_distance.append(float(info["target_distance"]))
        rec.obstacle_distances.append(np.asarray(info["obstacle_distances"], dtype=float).reshape(-1))
        rec.min_obstacle_distance.append(float(info["min_obstacle_distance"]))
        rec.tracking_error.append(float(info.get("tracking_error", np.nan)))
        if "predicted_states" in li:
            pred = li["predicted_states"]
            n_half = pred.shape[0] // 2 if n_half is None else n_half
            rec.pred_half.append(pred[n_half])
            rec.pred_full.append(pred[-1])
            slacks = li["slacks"]
            rec.slacks.append(slacks[1] if slacks.shape[0] > 1 else slacks[0])
        rec.times.append(dict(li.get("times", {})))
        rec.statuses.append(str(li.get("status", "")))
        rec.fallbacks.append(str(li.get("fallback", "none")))
        step += 1
        if terminated or truncated or (max_steps is not None and step >= max_steps):
            rec.terminated, rec.truncated = bool(terminated), bool(truncated)
            rec.termination_reason = str(info.get("termination_reason", ""))
            break
    return rec
