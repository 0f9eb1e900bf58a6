"""Residual RL: a learned correction on top of a base policy (the NMPC by default).

The base-policy protocol (what the NMPC, :class:`controllers.baselines.GeometricBaseline`
and :class:`HoverPolicy` implement)::

    policy.reset(info)            # at the start of every episode, with the reset info
    action, _ = policy.predict(obs)   # env action in [-1, 1]^K for one observation

:class:`ResidualWrapper` turns an env into the residual agent's env:

- action: ``a_env = clip(a_base + scale * c, -1, 1)`` for the agent's correction
  ``c in [-1, 1]^K`` (``space="rotor"``: one entry per rotor) or ``c in [-1, 1]`` added to every
  rotor (``space="collective"``: a thrust correction, no torque on a symmetric platform);
  ``scale`` is documented in :class:`training.config.ResidualConfig`. ``c = 0`` gives exactly
  ``a_base`` (as float32, the env's action dtype).
- observation: ``concat(obs, a_base)``, so the agent sees what the base policy is about to do,
  and optionally ``d``, the :class:`~training.disturbance.DisturbanceObserver`'s estimate of what
  the nominal model does not explain (model mismatch, wind), so that it can see what to correct.
  :class:`ResidualObservation` builds it, for training (the wrapper) and for evaluation
  (:class:`training.agents.AgentPolicy`) alike.
"""

from __future__ import annotations

import time
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from .config import CORRECTION_SPACES
from .disturbance import DISTURBANCE_SIZE, DisturbanceObserver


@runtime_checkable
class BasePolicy(Protocol):
    """What a base policy of the residual agent (and any policy of the benchmark) provides."""

    def reset(self, info: dict | None = None) -> None: ...

    def predict(self, obs: np.ndarray) -> tuple[np.ndarray, Any]: ...


class HoverPolicy:
    """Constant hover rotor command of the nominal platform (rate mode), a trivial base policy."""

    def __init__(self, platform, action_mode: str = "rate") -> None:
        if action_mode != "rate":
            raise ValueError(f"HoverPolicy needs action_mode='rate' (got {action_mode!r})")
        omega = platform.hover_omega
        self.action = (2.0 * (omega - platform.omega_min) / (platform.omega_max - platform.omega_min) - 1.0)
        self.action = self.action.astype(np.float32)
        self.last_info: dict = {}

    @classmethod
    def from_env(cls, env: gym.Env) -> HoverPolicy:
        return cls(env.unwrapped.platform, env.unwrapped.sim_config.action_mode)

    def reset(self, info: dict | None = None) -> None:
        """Nothing to reset."""

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        return self.action.copy(), None


def make_base_policy(name: str, env: gym.Env) -> BasePolicy:
    """A base policy by name (``"nmpc"``, ``"geometric"``, ``"hover"``) built from ``env``'s model."""
    if name == "nmpc":
        from controllers import NMPCPolicy

        return NMPCPolicy.from_env(env)
    if name == "geometric":
        from controllers.baselines import GeometricBaseline

        return GeometricBaseline.from_env(env)
    if name == "hover":
        return HoverPolicy.from_env(env)
    raise ValueError(f"base policy must be one of ('nmpc', 'geometric', 'hover') (got {name!r})")


def correction_size(space: str, num_rotors: int) -> int:
    """Entries of the agent's correction: one per rotor, or one collective entry."""
    if space not in CORRECTION_SPACES:
        raise ValueError(f"residual space must be one of {CORRECTION_SPACES} (got {space!r})")
    return num_rotors if space == "rotor" else 1


def residual_action(base_action: np.ndarray, correction: np.ndarray, scale: float) -> np.ndarray:
    """``clip(base + scale * correction, -1, 1)`` as float32; exactly ``base`` for a zero correction.

    A one-entry (collective) correction is added to every rotor.
    """
    base = np.asarray(base_action, dtype=np.float32)
    c = np.asarray(correction, dtype=np.float32)
    return np.clip(base + np.float32(scale) * np.clip(c, -1.0, 1.0), -1.0, 1.0).astype(np.float32)


def residual_observation(obs: np.ndarray, base_action: np.ndarray) -> np.ndarray:
    """The residual agent's observation: ``concat(obs, base_action)`` (float32)."""
    return np.concatenate([np.asarray(obs, dtype=np.float32), np.asarray(base_action, dtype=np.float32)])


class ResidualObservation:
    """The residual agent's observation for one env: ``concat(obs, a_base[, d])`` (float32).

    Args:
        env: the env the agent acts in (its nominal platform, layout and control period).
        disturbance: append the 6 disturbance-estimate entries (:mod:`training.disturbance`).
        time_constant: the estimate's low-pass time constant [s].
    """

    def __init__(self, env: gym.Env, disturbance: bool = False, time_constant: float = 0.25) -> None:
        base_env = env.unwrapped
        self.num_rotors = env.action_space.shape[0]
        self.observer = (DisturbanceObserver(base_env.platform, base_env.observation_layout,
                                             base_env.sim_config.control_period, time_constant)
                         if disturbance else None)
        self.extra = self.num_rotors + (DISTURBANCE_SIZE if disturbance else 0)

    def space(self, obs_space: gym.spaces.Box) -> gym.spaces.Box:
        """The agent's observation space for the env's ``obs_space``."""
        lo = [obs_space.low, -np.ones(self.num_rotors, np.float32)]
        hi = [obs_space.high, np.ones(self.num_rotors, np.float32)]
        if self.observer is not None:
            lo.append(np.full(DISTURBANCE_SIZE, -np.inf, np.float32))
            hi.append(np.full(DISTURBANCE_SIZE, np.inf, np.float32))
        return gym.spaces.Box(np.concatenate(lo).astype(np.float32), np.concatenate(hi).astype(np.float32),
                              dtype=np.float32)

    def __call__(self, obs: np.ndarray, base_action: np.ndarray, first: bool) -> np.ndarray:
        """The agent's observation; ``first`` marks an episode's first observation (resets the estimate)."""
        out = residual_observation(obs, base_action)
        if self.observer is None:
            return out
        d = self.observer.reset(obs) if first else self.observer.update(obs)
        return np.concatenate([out, d.astype(np.float32)])


class ResidualWrapper(gym.Wrapper):
    """Env whose action is a correction to ``base``'s action; see the module docstring.

    ``info["base_action"]``, ``info["residual_action"]`` (the applied env action) and
    ``info["base_compute_time"]`` [s] are added at every step.

    Args:
        env: the env (rate or acceleration mode, as the base policy expects).
        base: a :class:`BasePolicy` built for ``env``.
        scale: the correction's authority in normalised units, > 0.
        disturbance: add the disturbance estimate to the observation (:class:`ResidualObservation`).
        time_constant: its low-pass time constant [s].
        correction_penalty: training-only shaping, ``reward -= correction_penalty * mean(c^2)``, so the
            agent corrects only where it pays (reported as ``info["correction_penalty"]``); 0 keeps the
            env's reward.
        space: ``"rotor"`` (K entries) or ``"collective"`` (one entry on every rotor).
    """

    def __init__(self, env: gym.Env, base: BasePolicy, scale: float = 0.03, disturbance: bool = False,
                 time_constant: float = 0.25, correction_penalty: float = 0.0, space: str = "rotor") -> None:
        super().__init__(env)
        if not (np.isfinite(scale) and 0 < scale <= 2):
            raise ValueError(f"scale must be in (0, 2] (got {scale!r})")
        if not (np.isfinite(correction_penalty) and correction_penalty >= 0):
            raise ValueError(f"correction_penalty must be finite and >= 0 (got {correction_penalty!r})")
        self.base, self.scale, self.correction_penalty = base, float(scale), float(correction_penalty)
        k = env.action_space.shape[0]
        n = correction_size(space, k)
        self.compose = ResidualObservation(env, disturbance, time_constant)
        self.observation_space = self.compose.space(env.observation_space)
        self.action_space = gym.spaces.Box(-np.ones(n, np.float32), np.ones(n, np.float32), dtype=np.float32)
        self._base_action = np.zeros(k, np.float32)

    def _base(self, obs: np.ndarray) -> float:
        t0 = time.perf_counter()
        action, _ = self.base.predict(obs)
        self._base_action = np.asarray(action, dtype=np.float32)
        return time.perf_counter() - t0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.base.reset(info)
        info["base_compute_time"] = self._base(obs)
        info["base_action"] = self._base_action.copy()
        return self.compose(obs, self._base_action, first=True), info

    def step(self, correction: np.ndarray):
        action = residual_action(self._base_action, correction, self.scale)
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["residual_action"] = action
        if self.correction_penalty > 0:
            c = np.clip(np.asarray(correction, dtype=np.float64), -1.0, 1.0)
            info["correction_penalty"] = penalty = self.correction_penalty * float(np.mean(c * c))
            reward = float(reward) - penalty
        info["base_action"] = self._base_action.copy()
        if not (terminated or truncated):
            info["base_compute_time"] = self._base(obs)
        return self.compose(obs, self._base_action, first=False), reward, terminated, truncated, info
