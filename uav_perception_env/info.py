"""Turn the kernel's metric rows into the ``info`` dictionaries the envs return.

Info schema
-----------
One schema for the single env and every vector mode. The single env's ``info`` holds Python
scalars and fixed-shape arrays (L = ``observation_layout.max_obstacles``, the same for every
episode of an env, whatever number of obstacles a randomized scenario draws):

==========================  ===========================  ======  ==========================================
key                         type (single env)            unit    meaning
==========================  ===========================  ======  ==========================================
time                        float                        s       time since the episode's start
target_in_fov               bool                         -       target inside the camera's FoV
cos_beta_tgt                float                        -       cos of the target's angle to the optical axis
target_distance             float                        m       true distance to the target
target_visible              bool                         -       the target was measured this step (ideal: True)
target_estimate_error       float                        m       |p_tgt - p_hat| of the estimate (ideal: 0)
obstacle_distances          float64 (L,)                 m       distance to each obstacle slot, inf if empty
obstacle_mask               bool (L,)                    -       the slot holds an obstacle this episode
min_obstacle_distance       float                        m       min over the obstacles, inf without any
control_effort              float                        -       mean_k (Omega_dot_k / Omega_dot_max)^2
tracking_error              float                        m       ||p - p_ref|| (track scenarios only)
constraint_violations       dict of bool                 -       fov, obstacle, speed, body_rate
saturations                 dict of int                  -       action_clipped, rotor_rate, rotor_acceleration
                                                                 (rotors limited this step)
reward_terms                dict of float                -       the terms of :mod:`~uav_perception_env.rewards`
termination_reason          str                          -       "" or one of ``kernels.TERMINATION_REASONS``
scenario, plant             Scenario, Platform           -       reset only: the episode's draw
==========================  ===========================  ======  ==========================================

A vector env's ``info`` stacks these the way Gymnasium's ``SyncVectorEnv`` does: every key
holds an array with a leading ``num_envs`` axis (``float64``, ``bool``, ``int64``; ``object`` for
``termination_reason``, ``scenario`` and ``plant``), and ``"_" + key`` a bool mask of the worlds
that report it; the nested dicts are stacked key by key, with their own masks inside. Every key
is reported by every world at every step, except ``scenario`` and ``plant``: at ``reset()`` by
all worlds, at ``step()`` only by the worlds that autoreset in that step (``None`` elsewhere,
and absent when none did); the masks of the keys every world reports are one read-only array.
So ``gym.make_vec(id, n, vectorization_mode=m)`` returns the same ``info`` for ``m`` in
``"sync"``, ``"async"`` and ``"vector_entry_point"`` (``tests/unit/env/test_vector_modes.py``).
"""

from __future__ import annotations

import functools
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

_REASONS = np.array(K.TERMINATION_REASONS, dtype=object)  # indexed by an int: the str; by an array: objects
RESET_KEYS = ("scenario", "plant")
"""The keys only a reset reports (see the module docstring)."""


def _metrics(world: WorldBatch, index: int | None) -> dict[str, Any]:
    """The schema's entries of world ``index`` (Python scalars), or of every world (``None``: arrays).

    Written once for both: the kernel's rows come in as Python floats of one world (``tolist``, so
    that the single env's entries cost no numpy scalar arithmetic) or as whole rows, and the same
    expressions give scalars or arrays. Every array is a copy, not a view of the kernel's buffers.
    """
    max_obs = world.max_obstacles
    if index is None:
        m, terms = world.metrics.copy(), world.terms.copy()  # (METRICS_SIZE, B), (REWARD_SIZE, B)
        steps, d_min, code = world.step_index, world.world[:, K.W_D_MIN], world.termination
        distances, mask = world.obstacle_distances.copy(), np.empty((world.num_worlds, max_obs), dtype=np.bool_)
        for l in range(max_obs):  # slot by slot: a compare over the strided (B, L) block costs 2.5x more
            np.greater(world.path_n[:, 1 + l], 0, out=mask[:, l])
        slots, count = distances.T, _int64
    else:
        m, terms = world.metrics[:, index].tolist(), world.terms[:, index].tolist()
        steps, d_min, code = int(world.step_index[index]), float(world.world[index, K.W_D_MIN]), \
            int(world.termination[index])
        distances, mask = world.obstacle_distances[index].copy(), world.path_n[index, 1:1 + max_obs] > 0
        slots, count = distances.tolist(), int
    d_min = d_min * (1.0 - VIOLATION_TOLERANCE)
    target_distance = m[K.M_TARGET_DIST]
    obstacle = target_distance < d_min
    for d in slots:  # an empty slot is inf: never too close
        obstacle |= d < d_min
    info = {
        "time": steps * world.config.control_period,
        "target_in_fov": m[K.M_IN_FOV] > 0.5,
        "cos_beta_tgt": m[K.M_COS_BETA],
        "target_distance": target_distance,
        "target_visible": m[K.M_TARGET_VISIBLE] > 0.5,
        "target_estimate_error": m[K.M_EST_ERR],
        "obstacle_distances": distances,
        "obstacle_mask": mask,
        "min_obstacle_distance": m[K.M_MIN_OBS_DIST],
        "control_effort": m[K.M_EFFORT],
        "constraint_violations": {
            "fov": m[K.M_IN_FOV] < 0.5,
            "obstacle": obstacle,
            "speed": m[K.M_SPEED] > world.platform.max_speed * (1.0 + VIOLATION_TOLERANCE),
            "body_rate": m[K.M_BODY_RATE] > world.platform.max_body_rate * (1.0 + VIOLATION_TOLERANCE),
        },
        "saturations": {
            "action_clipped": count(m[K.M_CLIPPED]),
            "rotor_rate": count(m[K.M_RATE_SAT]),
            "rotor_acceleration": count(m[K.M_ACCEL_SAT]),
        },
        "reward_terms": dict(zip(REWARD_TERMS, terms, strict=True)),
        "termination_reason": _REASONS[code],
    }
    if world.scenario.reference is not None:  # the base scenario's: the same keys in every episode
        info["tracking_error"] = m[K.M_TRACK_ERR]
    return info


def _int64(row: np.ndarray) -> np.ndarray:
    return row.astype(np.int64)


@functools.lru_cache(maxsize=16)
def _all_worlds(num_worlds: int) -> np.ndarray:
    """The mask of the keys every world reports: one read-only array (30 copies per step cost 15 % of the info)."""
    mask = np.ones(num_worlds, dtype=np.bool_)
    mask.setflags(write=False)
    return mask


def _with_masks(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """Add Gymnasium's ``"_" + key`` masks, recursively."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        out[key] = _with_masks(value, mask) if isinstance(value, dict) else value
        out["_" + key] = mask
    return out


def world_info(world: WorldBatch, b: int, *, reset: bool = False) -> dict[str, Any]:
    """The single env's ``info`` for world ``b`` (schema above); ``reset`` adds the episode's draw."""
    info = _metrics(world, b)
    if reset:
        info["scenario"] = world.episode_scenarios[b]
        info["plant"] = world.episode_platforms[b]
    return info


def batch_info(world: WorldBatch, reset: np.ndarray | None = None) -> dict[str, Any]:
    """The vector env's ``info``: every world's :func:`world_info`, stacked as ``SyncVectorEnv`` stacks them.

    ``reset`` marks the worlds that were reset in this call: they also report ``scenario`` and ``plant``.
    """
    info = _with_masks(_metrics(world, None), _all_worlds(world.num_worlds))
    if reset is not None and reset.any():
        for key, objects in zip(RESET_KEYS, (world.episode_scenarios, world.episode_platforms), strict=True):
            column = np.empty(world.num_worlds, dtype=object)  # None everywhere (NumPy fills object arrays so)
            for b in np.flatnonzero(reset).tolist():
                column[b] = objects[b]
            info[key], info["_" + key] = column, reset.copy()
    return info
