"""Turn the kernel's metric rows into the ``info`` dictionaries the envs return."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernels as K
from .rewards import REWARD_TERMS
from .simulator import WorldBatch


def world_info(world: WorldBatch, b: int) -> dict[str, Any]:
    """Metrics of world ``b`` (the benchmark's quantities), as Python scalars and arrays."""
    m = world.metrics[b]
    scenario = world.episode_scenarios[b]
    n_obs = len(scenario.obstacles)
    distances = world.obstacle_distances[b, :n_obs].copy()
    d_min = scenario.d_min
    target_distance = float(m[K.M_TARGET_DIST])
    code = int(world.termination[b])
    info = {
        "time": float(world.step_index[b] * world.config.control_period),
        "target_in_fov": bool(m[K.M_IN_FOV] > 0.5),
        "cos_beta_tgt": float(m[K.M_COS_BETA]),
        "target_distance": target_distance,
        "obstacle_distances": distances,
        "min_obstacle_distance": float(m[K.M_MIN_OBS_DIST]),
        "control_effort": float(m[K.M_EFFORT]),
        "constraint_violations": {
            "fov": bool(m[K.M_IN_FOV] < 0.5),
            "obstacle": bool(target_distance < d_min or (n_obs > 0 and float(distances.min()) < d_min)),
            "speed": bool(m[K.M_SPEED] > world.platform.max_speed),
            "body_rate": bool(m[K.M_BODY_RATE] > world.platform.max_body_rate),
        },
        "saturations": {
            "action_clipped": int(m[K.M_CLIPPED]),
            "rotor_rate": int(m[K.M_RATE_SAT]),
            "rotor_acceleration": int(m[K.M_ACCEL_SAT]),
        },
        "reward_terms": dict(zip(REWARD_TERMS, world.terms[b].tolist(), strict=True)),
        "termination_reason": K.TERMINATION_REASONS[code],
    }
    if scenario.reference is not None:
        info["tracking_error"] = float(m[K.M_TRACK_ERR])
    return info


def batch_info(world: WorldBatch) -> dict[str, Any]:
    """Metrics of every world as arrays with a leading batch axis (vector env)."""
    m = world.metrics
    d_min = world.world[:, K.W_D_MIN]
    obstacle_violation = (m[:, K.M_TARGET_DIST] < d_min) | np.any(world.obstacle_distances < d_min[:, None], axis=1)
    return {
        "time": world.step_index * world.config.control_period,
        "target_in_fov": m[:, K.M_IN_FOV] > 0.5,
        "cos_beta_tgt": m[:, K.M_COS_BETA].copy(),
        "target_distance": m[:, K.M_TARGET_DIST].copy(),
        "obstacle_distances": world.obstacle_distances.copy(),
        "min_obstacle_distance": m[:, K.M_MIN_OBS_DIST].copy(),
        "tracking_error": m[:, K.M_TRACK_ERR].copy(),
        "control_effort": m[:, K.M_EFFORT].copy(),
        "fov_violation": m[:, K.M_IN_FOV] < 0.5,
        "obstacle_violation": obstacle_violation,
        "speed_violation": m[:, K.M_SPEED] > world.platform.max_speed,
        "body_rate_violation": m[:, K.M_BODY_RATE] > world.platform.max_body_rate,
        "action_clipped": m[:, K.M_CLIPPED].astype(np.int64),
        "rotor_rate_saturations": m[:, K.M_RATE_SAT].astype(np.int64),
        "rotor_acceleration_saturations": m[:, K.M_ACCEL_SAT].astype(np.int64),
        "reward_terms": {name: world.terms[:, i].copy() for i, name in enumerate(REWARD_TERMS)},
        "termination_code": world.termination.copy(),
    }
