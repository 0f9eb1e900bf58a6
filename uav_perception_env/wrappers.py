"""Wrappers for learning from rotor commands under model mismatch (issue 14 section 1).

A policy that flies a randomized plant (``realism="robustness"``: mass, inertia, thrust
coefficient and wind drawn per episode) from one observation cannot tell which vehicle it
flies. These wrappers give the learner what it needs, each for the single env
(:class:`~uav_perception_env.env.UAVPerceptionEnv`) and for the batched vector env
(``gym.make_vec(id, n, vectorization_mode="vector_entry_point")``), with the vector env's
next-step autoreset handled:

- :class:`ActionHistoryObservation` / :class:`VectorActionHistoryObservation`: the last ``H``
  actions the env received, appended to the observation (newest first), so that the actor can
  infer the plant from how the state answered its own commands (Eschmann et al. 2023).
- :class:`PrivilegedInfo` / :class:`VectorPrivilegedInfo`: ``info["privileged"]``, what an
  asymmetric critic may see and the actor must not: the plant's perturbation factors, the wind
  force, the true target state and the true own position and velocity (:data:`PRIVILEGED_FIELDS`).
- :class:`ViolationPenalty` / :class:`VectorViolationPenalty`: a training-only reward term that
  prices the body-rate and speed bounds (section 4.1.3), which the env's reward does not.

Example::

    import gymnasium as gym
    from uav_perception_env.wrappers import (VectorActionHistoryObservation, VectorPrivilegedInfo,
                                             VectorViolationPenalty)

    env = gym.make_vec("UAVPerception/FollowRandom-v0", 1024, vectorization_mode="vector_entry_point")
    env = VectorViolationPenalty(VectorPrivilegedInfo(VectorActionHistoryObservation(env, 16)), 1.0)
    obs, info = env.reset(seed=1000)      # obs: (1024, 86 + 16 * 4), info["privileged"]: (1024, 18)
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from gymnasium.vector import VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from . import kernels as K
from .errors import require, require_number
from .motion import path_state
from .platform import Platform
from .spaces import rate_action

PRIVILEGED_FIELDS: tuple[tuple[str, int, str], ...] = (
    ("mass_scale", 1, "m / m_nominal"),
    ("inertia_scale", 1, "J / J_nominal (a common factor, Realism.inertia_scale)"),
    ("thrust_scale", 1, "c_f / c_f,nominal"),
    ("wind_force", 3, "world-frame wind force now [N] (mean plus gusts)"),
    ("target_rel_position", 3, "true p_target - p [m]"),
    ("target_velocity", 3, "true target velocity [m/s]"),
    ("position", 3, "true own position p [m]"),
    ("velocity", 3, "true own velocity v [m/s]"),
)
"""The entries of ``info["privileged"]``: (name, size, meaning), in this order."""
PRIVILEGED_SIZE = sum(size for _, size, _ in PRIVILEGED_FIELDS)
PLANT_FIELDS = 3
"""The first entries of the privileged vector describe the episode's plant; they change only at a reset."""
PENALISED_BOUNDS = ("body_rate", "speed")
"""The bounds :class:`ViolationPenalty` prices (``info["constraint_violations"]`` keys)."""


def hover_command(env: gym.Env | VectorEnv) -> np.ndarray:
    """The env action that holds the start (K,): the nominal hover rate in rate mode, 0 in acceleration mode.

    The action history starts filled with it: every episode starts at hover.
    """
    base = env.unwrapped
    k = base.platform.num_rotors
    if base.sim_config.action_mode == "rate":
        return np.full(k, rate_action(base.platform, base.platform.hover_omega), dtype=np.float32)
    return np.zeros(k, dtype=np.float32)


class ActionHistory:
    """The last ``length`` actions of ``num_worlds`` worlds, newest first: a (B, length * K) float32 array.

    Args:
        num_worlds: B.
        fill: the action (K,) a fresh history holds in every slot.
        length: H >= 1.
    """

    def __init__(self, num_worlds: int, fill: np.ndarray, length: int) -> None:
        require_number(length, "action_history", integer=True)
        require(length >= 1, "action_history", "an integer >= 1 (actions kept)", length)
        self.fill = np.asarray(fill, dtype=np.float32).reshape(-1)
        self.length, self.num_actions = int(length), self.fill.shape[0]
        self.values = np.empty((num_worlds, self.length * self.num_actions), dtype=np.float32)
        self.reset()

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Refill the histories of the worlds in ``mask`` (all if ``None``)."""
        rows = np.tile(self.fill, self.length)
        if mask is None:
            self.values[:] = rows
        else:
            self.values[mask] = rows

    def push(self, actions: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Prepend ``actions`` (B, K) to the worlds in ``mask`` (all if ``None``); the oldest falls out."""
        k = self.num_actions
        actions = np.asarray(actions, dtype=np.float32).reshape(self.values.shape[0], k)
        if mask is None:
            self.values[:, k:] = self.values[:, :-k].copy()
            self.values[:, :k] = actions
        else:
            rows = self.values[mask]
            rows[:, k:] = rows[:, :-k]
            rows[:, :k] = actions[mask]
            self.values[mask] = rows

    def space(self) -> gym.spaces.Box:
        """Bounds of one world's history: the action bounds."""
        n = self.values.shape[1]
        return gym.spaces.Box(-np.ones(n, np.float32), np.ones(n, np.float32), dtype=np.float32)


def concat_space(obs_space: gym.spaces.Box, extra: gym.spaces.Box) -> gym.spaces.Box:
    return gym.spaces.Box(np.concatenate([obs_space.low, extra.low]), np.concatenate([obs_space.high, extra.high]),
                          dtype=np.float32)


class ActionHistoryObservation(gym.Wrapper):
    """Single env: observation = concat(obs, the last ``length`` actions the env received, newest first).

    A fresh episode's history holds :func:`hover_command` (or ``fill``) in every slot. The action is
    stored as given (before the env clips it), cast to float32.

    Args:
        env: a ``UAVPerceptionEnv`` (possibly wrapped; the actions recorded are the ones this wrapper passes on).
        length: H, the actions kept (>= 1; 16-32 in Eschmann et al. 2023).
        fill: the history of a fresh episode (K,); ``None``: :func:`hover_command`.
    """

    def __init__(self, env: gym.Env, length: int, fill: np.ndarray | None = None) -> None:
        super().__init__(env)
        self.history = ActionHistory(1, hover_command(env) if fill is None else fill, length)
        self.observation_space = concat_space(env.observation_space, self.history.space())

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([obs, self.history.values[0]])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.history.reset()
        return self._obs(obs), info

    def step(self, action: np.ndarray):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.history.push(np.asarray(action)[None])
        return self._obs(obs), reward, terminated, truncated, info


class NextStepAutoreset(VectorWrapper):
    """Tracks which worlds the wrapped vector env resets in the coming step (next-step autoreset)."""

    def __init__(self, env: VectorEnv) -> None:
        super().__init__(env)
        self._resetting = np.zeros(self.num_envs, dtype=np.bool_)

    def _reset_all(self) -> None:
        self._resetting = np.zeros(self.num_envs, dtype=np.bool_)

    def _step(self, actions: np.ndarray):
        """The wrapped step; returns its results and the mask of worlds whose returned obs is a reset's."""
        resetting = self._resetting
        obs, reward, terminated, truncated, info = self.env.step(actions)
        self._resetting = np.logical_or(terminated, truncated)
        return obs, reward, terminated, truncated, info, resetting


class VectorActionHistoryObservation(NextStepAutoreset):
    """Vector env: each world's observation = concat(obs, its last ``length`` actions, newest first).

    A world's history is refilled at ``reset()`` and in the step that autoresets it (that step's
    action is ignored by the env and not recorded), so world ``i`` sees what
    :class:`ActionHistoryObservation` around a single env sees.

    Args:
        env: the batched ``UAVPerceptionVectorEnv`` (``vectorization_mode="vector_entry_point"``), possibly wrapped.
        length: H >= 1.
        fill: the history of a fresh episode (K,); ``None``: :func:`hover_command`.
    """

    def __init__(self, env: VectorEnv, length: int, fill: np.ndarray | None = None) -> None:
        super().__init__(env)
        self.history = ActionHistory(self.num_envs, hover_command(env) if fill is None else fill, length)
        self.single_observation_space = concat_space(env.single_observation_space, self.history.space())
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._reset_all()
        self.history.reset()
        return np.concatenate([obs, self.history.values], axis=1), info

    def step(self, actions: np.ndarray):
        obs, reward, terminated, truncated, info, resetting = self._step(actions)
        if resetting.any():
            self.history.push(actions, ~resetting)
            self.history.reset(resetting)
        else:
            self.history.push(actions)
        return np.concatenate([obs, self.history.values], axis=1), reward, terminated, truncated, info


def plant_row(plant: Platform, nominal: Platform) -> np.ndarray:
    """The plant part of the privileged vector (:data:`PLANT_FIELDS` entries): mass, inertia and thrust
    factors of ``plant`` relative to ``nominal`` (:meth:`~uav_perception_env.platform.Platform.scaled`)."""
    return np.array([plant.mass / nominal.mass, plant.inertia[0, 0] / nominal.inertia[0, 0],
                     plant.thrust_coefficient / nominal.thrust_coefficient])


@numba.njit(cache=True)
def _world_rows(state, step_index, period, path_t, path_p, path_v, path_n, wind, out):
    """The per-step privileged entries (after the plant's) of every world into ``out[:, PLANT_FIELDS:]``."""
    body = np.empty(9)
    for b in range(state.shape[0]):
        t = step_index[b] * period
        for axis in range(3):  # the closed form, read only (the kernels advance the gusts' phasors in place)
            force = wind[b, 0, axis]
            for j in range(K.NUM_GUSTS):
                force += wind[b, K.WIND_AMP + j, axis] * math.sin(
                    2.0 * math.pi * wind[b, K.WIND_FREQ + j, axis] * t + wind[b, K.WIND_PHASE + j, axis])
            out[b, 3 + axis] = force
        path_state(path_t, path_p, path_v, b, 0, path_n[b, 0], t, body)
        for i in range(3):
            out[b, 6 + i] = body[i] - state[b, i]
            out[b, 9 + i] = body[3 + i]
            out[b, 12 + i] = state[b, i]
            out[b, 15 + i] = state[b, 7 + i]


class _Privileged:
    """The privileged rows of a batch of worlds (the plant's kept from the last reset of each)."""

    def __init__(self, base_env) -> None:
        self.world = base_env._world  # the compiled worlds' true state; read only
        self.nominal = base_env.platform
        self.period = float(base_env.sim_config.control_period)
        self.rows = np.zeros((self.world.num_worlds, PRIVILEGED_SIZE))

    def update(self, plants: Any = None, mask: np.ndarray | None = None) -> np.ndarray:
        """Refresh the rows; ``plants``: the episodes' Platforms of the worlds in ``mask`` (reset worlds)."""
        if plants is not None:
            for b in np.flatnonzero(mask):
                self.rows[b, :PLANT_FIELDS] = plant_row(plants[b], self.nominal)
        w = self.world
        _world_rows(w.state, w.step_index, self.period, w.path_t, w.path_p, w.path_v, w.path_n, w.wind, self.rows)
        return self.rows.astype(np.float32)


class PrivilegedInfo(gym.Wrapper):
    """Single env: ``info["privileged"]``, a float32 (:data:`PRIVILEGED_SIZE`,) vector of
    :data:`PRIVILEGED_FIELDS` (the plant factors from the reset's ``info["plant"]``), at every reset and step."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._privileged = _Privileged(env.unwrapped)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        info["privileged"] = self._privileged.update([info["plant"]], np.ones(1, dtype=np.bool_))[0]
        return obs, info

    def step(self, action: np.ndarray):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["privileged"] = self._privileged.update()[0]
        return obs, reward, terminated, truncated, info


class VectorPrivilegedInfo(VectorWrapper):
    """Vector env: ``info["privileged"]``, a float32 (B, :data:`PRIVILEGED_SIZE`) array (see
    :class:`PrivilegedInfo`), the plant factors taken from ``info["plant"]`` of the worlds that report it."""

    def __init__(self, env: VectorEnv) -> None:
        super().__init__(env)
        self._privileged = _Privileged(env.unwrapped)

    def _add(self, info: dict) -> dict:
        if "plant" in info:
            info["privileged"] = self._privileged.update(info["plant"], info["_plant"])
        else:
            info["privileged"] = self._privileged.update()
        info["_privileged"] = np.ones(self.num_envs, dtype=np.bool_)
        return info

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._add(info)

    def step(self, actions: np.ndarray):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        return obs, reward, terminated, truncated, self._add(info)


def _check_weight(weight: float) -> float:
    require_number(weight, "violation_penalty")
    require(np.isfinite(weight) and weight >= 0, "violation_penalty", "finite and >= 0", weight)
    return float(weight)


def violation_count(violations: dict[str, Any]) -> Any:
    """How many of :data:`PENALISED_BOUNDS` ``info["constraint_violations"]`` marks violated (a number or an array)."""
    return sum(np.asarray(violations[name], dtype=np.float64) for name in PENALISED_BOUNDS)


class ViolationPenalty(gym.Wrapper):
    """Single env, training only: ``reward -= weight * n``, n the number of the body-rate and speed
    bounds violated at this step (``info["constraint_violations"]``, the benchmark's definition).

    An episode's mean penalty is ``weight`` times the sum of the two bounds' violation fractions, so an
    agent that wins reward by breaking a bound on a fraction f of its steps pays ``weight * f`` per
    step for it. The term is reported as ``info["violation_penalty"]``.
    """

    def __init__(self, env: gym.Env, weight: float) -> None:
        super().__init__(env)
        self.weight = _check_weight(weight)

    def step(self, action: np.ndarray):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["violation_penalty"] = penalty = self.weight * float(violation_count(info["constraint_violations"]))
        return obs, float(reward) - penalty, terminated, truncated, info


class VectorViolationPenalty(NextStepAutoreset):
    """Vector env, training only: :class:`ViolationPenalty` per world; 0 in a world's autoreset step
    (whose reward the env sets to 0: no transition happened)."""

    def __init__(self, env: VectorEnv, weight: float) -> None:
        super().__init__(env)
        self.weight = _check_weight(weight)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        self._reset_all()
        return self.env.reset(seed=seed, options=options)

    def step(self, actions: np.ndarray):
        obs, reward, terminated, truncated, info, resetting = self._step(actions)
        penalty = self.weight * violation_count(info["constraint_violations"])
        penalty[resetting] = 0.0
        info["violation_penalty"], info["_violation_penalty"] = penalty, np.ones(self.num_envs, dtype=np.bool_)
        return obs, reward - penalty, terminated, truncated, info
