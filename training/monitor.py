"""The env's own metrics in TensorBoard, next to stable-baselines3's: per finished episode, the
fraction of steps with the target in view, the mean distance error (follow tasks), the fraction
of steps violating an obstacle, speed or body-rate constraint, and whether it ended early
(``terminated``) or in a collision.

The definitions are :func:`training.evaluate.run_episode`'s (a test holds them equal). Each
finished episode carries them in ``info["episode_metrics"]`` (like ``VecMonitor``'s
``info["episode"]``): :class:`EpisodeMetricsWrapper` adds it to a single env, :class:`BatchEpisodeMetrics`
to the worlds of :class:`training.envs.BatchVecEnv`. :class:`EnvMetricsCallback` logs the training
episodes' means as ``env/<metric>``, :class:`MetricsEvalCallback` the periodic evaluation's as
``eval/<metric>``, both averaged over the episodes since the last dump.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from uav_perception_env import kernels as K
from uav_perception_env.info import VIOLATION_TOLERANCE

EPISODE_METRICS = ("in_view_fraction", "distance_error", "violation_fraction", "terminated", "collision")
"""The keys of ``info["episode_metrics"]``; ``distance_error`` is NaN in a tracking task."""


def _episode_metrics(steps: int, in_view: float, distance_error: float, violations: float, follow: bool,
                     terminated: bool, collision: bool) -> dict[str, float]:
    return {"in_view_fraction": in_view / steps, "distance_error": distance_error / steps if follow else math.nan,
            "violation_fraction": violations / steps, "terminated": float(terminated), "collision": float(collision)}


class EpisodeMetricsWrapper(gym.Wrapper):
    """Adds ``info["episode_metrics"]`` (see :data:`EPISODE_METRICS`) at the last step of an episode."""

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._scenario = info["scenario"]
        self._steps, self._in_view, self._distance_error, self._violations = 0, 0.0, 0.0, 0.0
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        cv = info["constraint_violations"]
        self._steps += 1
        self._in_view += float(info["target_in_fov"])
        self._distance_error += abs(info["target_distance"] - self._scenario.d_target)
        self._violations += float(cv["obstacle"] or cv["speed"] or cv["body_rate"])
        if terminated or truncated:
            info["episode_metrics"] = _episode_metrics(
                self._steps, self._in_view, self._distance_error, self._violations, self._scenario.task == "follow",
                bool(terminated), terminated and info["termination_reason"] == "collision")
        return obs, reward, terminated, truncated, info


class BatchEpisodeMetrics:
    """Running sums over the worlds of a ``WorldBatch``: :meth:`update` after every step, :meth:`pop`
    for a world whose episode ended (before it is reset).

    :meth:`update` reads the kernel's metric rows itself instead of building the vector env's whole
    ``info`` (:func:`uav_perception_env.info.batch_info`), which made a step of 8 worlds 1.3x slower (this: 1.03x);
    the violation rule (bounds passed by more than ``VIOLATION_TOLERANCE``) is that of the env's
    ``info``, held equal by ``tests/unit/training/test_training_monitor.py``.
    """

    def __init__(self, num_worlds: int) -> None:
        self.sums = np.zeros((4, num_worlds))  # steps, in view, distance error, violations

    def update(self, world) -> None:
        m, w = world.metrics, world.world
        closest = m[K.M_TARGET_DIST]
        if world.obstacle_distances.shape[1]:  # an empty obstacle slot is inf
            closest = np.minimum(closest, world.obstacle_distances.min(axis=1))
        violated = closest < w[:, K.W_D_MIN] * (1.0 - VIOLATION_TOLERANCE)
        violated |= m[K.M_SPEED] > world.platform.max_speed * (1.0 + VIOLATION_TOLERANCE)
        violated |= m[K.M_BODY_RATE] > world.platform.max_body_rate * (1.0 + VIOLATION_TOLERANCE)
        self.sums[0] += 1.0
        self.sums[1] += m[K.M_IN_FOV] > 0.5
        self.sums[2] += np.abs(m[K.M_TARGET_DIST] - w[:, K.W_D_TARGET])
        self.sums[3] += violated

    def pop(self, world, b: int) -> dict[str, float]:
        """World ``b``'s episode metrics; its sums restart from zero."""
        steps, in_view, distance_error, violations = self.sums[:, b]
        code = int(world.termination[b])
        self.sums[:, b] = 0.0
        return _episode_metrics(int(steps), in_view, distance_error, violations,
                                world.episode_scenarios[b].task == "follow", code != K.TERM_NONE,
                                code == K.TERM_COLLISION)

    def clear(self) -> None:
        self.sums[:] = 0.0


def _record(logger, prefix: str, info: dict[str, Any]) -> None:
    for key, value in info.get("episode_metrics", {}).items():
        if math.isfinite(value):
            logger.record_mean(f"{prefix}/{key}", value)


class EnvMetricsCallback(BaseCallback):
    """Logs the training episodes' ``info["episode_metrics"]`` as ``env/<metric>``."""

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            _record(self.logger, "env", info)
        return True


class MetricsEvalCallback(EvalCallback):
    """``EvalCallback`` that also logs the evaluation episodes' ``info["episode_metrics"]`` as ``eval/<metric>``."""

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        if locals_["done"]:
            _record(self.logger, "eval", locals_["info"])
