"""Turn the kernel's metric rows into the ``info`` dictionaries the envs return."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernels as K
from .rewards import REWARD_TERMS
from .simulator import WorldBatch

VIOLATION_TOLERANCE = 0.01
"""A bound counts as violated when passed by more than 1 % of it (d < 0.99 d_min, |v| > 1.01 v_max,
|omega| > 1.01 omega_max): soft constraints and sampled-data control overshoot by round-off-sized
amounts (the NMPC's body rate peaks at 1.0007 rad/s for a 1 rad/s bound), which is not a violation
a benchmark should count."""


def world_info(world: WorldBatch, b: int) -> dict[str, Any]:
    """Metrics of world ``b`` (the benchmark's quantities), as Python scalars and arrays."""
    m = world.metrics[:, b]
    scenario = world.episode_scenarios[b]
    n_obs = len(scenario.obstacles)
    distances = world.obstacle_distances[b, :n_obs].copy()
    d_min = scenario.d_min * (1.0 - VIOLATION_TOLERANCE)
    target_distance = float(m[K.M_TARGET_DIST])
    code = int(world.termination[b])
    info = {
        "time": float(world.step_index[b] * world.config.control_period),
        "target_in_fov": bool(m[K.M_IN_FOV] > 0.5),
        "cos_beta_tgt": float(m[K.M_COS_BETA]),
        "target_distance": target_distance,
        "target_visible": bool(m[K.M_TARGET_VISIBLE] > 0.5),
        "target_estimate_error": float(m[K.M_EST_ERR]),
        "obstacle_distances": distances,
        "min_obstacle_distance": float(m[K.M_MIN_OBS_DIST]),
        "control_effort": float(m[K.M_EFFORT]),
        "constraint_violations": {
            "fov": bool(m[K.M_IN_FOV] < 0.5),
            "obstacle": bool(target_distance < d_min or (n_obs > 0 and float(distances.min()) < d_min)),
            "speed": bool(m[K.M_SPEED] > world.platform.max_speed * (1.0 + VIOLATION_TOLERANCE)),
            "body_rate": bool(m[K.M_BODY_RATE] > world.platform.max_body_rate * (1.0 + VIOLATION_TOLERANCE)),
        },
        "saturations": {
            "action_clipped": int(m[K.M_CLIPPED]),
            "rotor_rate": int(m[K.M_RATE_SAT]),
            "rotor_acceleration": int(m[K.M_ACCEL_SAT]),
        },
        "reward_terms": dict(zip(REWARD_TERMS, world.terms[:, b].tolist(), strict=True)),
        "termination_reason": K.TERMINATION_REASONS[code],
    }
    if scenario.reference is not None:
        info["tracking_error"] = float(m[K.M_TRACK_ERR])
    return info


def batch_info(world: WorldBatch) -> dict[str, Any]:
    """Metrics of every world as arrays with a leading batch axis (vector env).

    The kernel keeps one row per metric and reward term; they are copied once per call, so every
    entry is a contiguous row of a new array (not a view of the kernel's buffers).
    """
    m = world.metrics.copy()  # (METRICS_SIZE, B)
    terms = world.terms.copy()  # (REWARD_SIZE, B)
    d_min = world.world[:, K.W_D_MIN] * (1.0 - VIOLATION_TOLERANCE)
    target_distance = m[K.M_TARGET_DIST]
    obstacle_violation = target_distance < d_min
    distances = world.obstacle_distances
    for l in range(distances.shape[1]):
        obstacle_violation |= distances[:, l] < d_min
    counts = m[K.M_RATE_SAT:K.M_CLIPPED + 1].astype(np.int64)  # rotor rate, rotor acceleration, action clipped
    in_fov = m[K.M_IN_FOV]
    return {
        "time": world.step_index * world.config.control_period,
        "target_in_fov": in_fov > 0.5,
        "cos_beta_tgt": m[K.M_COS_BETA],
        "target_distance": target_distance,
        "target_visible": m[K.M_TARGET_VISIBLE] > 0.5,
        "target_estimate_error": m[K.M_EST_ERR],
        "obstacle_distances": distances.copy(),
        "min_obstacle_distance": m[K.M_MIN_OBS_DIST],
        "tracking_error": m[K.M_TRACK_ERR],
        "control_effort": m[K.M_EFFORT],
        "fov_violation": in_fov < 0.5,
        "obstacle_violation": obstacle_violation,
        "speed_violation": m[K.M_SPEED] > world.platform.max_speed * (1.0 + VIOLATION_TOLERANCE),
        "body_rate_violation": m[K.M_BODY_RATE] > world.platform.max_body_rate * (1.0 + VIOLATION_TOLERANCE),
        "action_clipped": counts[K.M_CLIPPED - K.M_RATE_SAT],
        "rotor_rate_saturations": counts[0],
        "rotor_acceleration_saturations": counts[K.M_ACCEL_SAT - K.M_RATE_SAT],
        "reward_terms": {name: terms[i] for i, name in enumerate(REWARD_TERMS)},
        "termination_code": world.termination.copy(),
    }
