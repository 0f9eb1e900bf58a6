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
  and optionally ``d``, the :class:`~controllers.disturbance.DisturbanceObserver`'s estimate of what
  the nominal model does not explain (model mismatch, wind), so that it can see what to correct.
  :class:`ResidualObservation` builds it, for training (the wrapper) and for evaluation
  (:class:`training.agents.AgentPolicy`) alike.
"""

from __future__ import annotations

import time
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from controllers.disturbance import DISTURBANCE_SIZE, DisturbanceObserver
from uav_perception_env.spaces import rate_action

from .config import BASE_POLICIES, CORRECTION_SPACES, NMPC_BASES

PENALISED_VIOLATIONS = ("obstacle", "speed", "body_rate")
"""The constraints ``violation_penalty`` counts: those the benchmark's violation fraction counts
(the field of view is rewarded by the env already)."""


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
        self.action = rate_action(platform, omega).astype(np.float32)
        self.last_info: dict = {}

    @classmethod
    def from_env(cls, env: gym.Env) -> HoverPolicy:
        return cls(env.unwrapped.platform, env.unwrapped.sim_config.action_mode)

    def reset(self, info: dict | None = None) -> None:
        """Nothing to reset."""

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        return self.action.copy(), None


class PrecomputedBase:
    """A base policy whose action for the current step was computed elsewhere (in a batch over worlds).

    Whoever holds it sets :attr:`action` before the policy that uses it as a base decides;
    :meth:`predict` returns it. The episode state lives where the action was computed, so
    :meth:`reset` has nothing to do.
    """

    def __init__(self) -> None:
        self.action: np.ndarray | None = None

    def reset(self, info: dict | None = None) -> None:
        """Nothing to reset (the batch resets the policy behind it)."""

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        if self.action is None:
            raise RuntimeError("PrecomputedBase.predict before its action was set")
        return self.action, None


def make_base_policy(name: str, env: gym.Env) -> BasePolicy:
    """A base policy by name (one of ``training.config.BASE_POLICIES``) built from ``env``'s model."""
    if name in NMPC_BASES:
        from controllers import NMPCConfig, NMPCPolicy
        from controllers.schedule import NAMED_SCHEDULES, ScheduledNMPCPolicy

        offset_free, weights = NMPC_BASES[name]
        overrides = {}
        if weights is not None:
            task = env.unwrapped.scenario.task
            if task != "follow":
                raise ValueError(f"base policy {name!r} uses the {weights!r} weights, tuned for the follow tasks "
                                 f"(this env's task is {task!r}); use 'nmpc' or 'nmpc_offset_free'")
            overrides["weights"] = weights
        if name in NAMED_SCHEDULES:
            policy = ScheduledNMPCPolicy.from_env(env, NMPCConfig(disturbance_observer=offset_free), **overrides)
            policy.set_schedule(NAMED_SCHEDULES[name](env.spec.id if env.spec is not None else None))
            return policy
        return NMPCPolicy.from_env(env, NMPCConfig(disturbance_observer=offset_free), **overrides)
    if name == "geometric":
        from controllers.baselines import GeometricBaseline

        return GeometricBaseline.from_env(env)
    if name == "hover":
        return HoverPolicy.from_env(env)
    raise ValueError(f"base policy must be one of {BASE_POLICIES} (got {name!r})")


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


SHIELD_RATE_FRACTION = 0.2
"""The shield fades the correction out over the last 20 % of the body-rate bound."""


class CorrectionShield:
    """Fades the correction out near the constraints, so the base policy alone acts there.

    ``gain(obs) = clip((d - d_min) / margin, 0, 1) * clip((omega_max - |omega|_inf) / (0.2 omega_max), 0, 1)``
    with ``d`` the distance to the closest body (the target or a present obstacle) in the raw
    observation: at ``d_min`` and at the body-rate bound the env action is the base action. The
    NMPC keeps these constraints itself (soft, with large weights); a learned correction near
    them has no such guarantee.

    Args:
        env: the env (its layout, scenario d_min and platform bound).
        margin: the distance band above d_min over which the correction fades in [m], > 0.
    """

    def __init__(self, env: gym.Env, margin: float) -> None:
        if not (np.isfinite(margin) and margin > 0):
            raise ValueError(f"shield margin must be > 0 m (got {margin!r})")
        base_env = env.unwrapped
        self.margin = float(margin)
        self.d_min = float(base_env.scenario.d_min)
        self.max_rate = float(base_env.platform.max_body_rate)
        sl = base_env.observation_layout.slices
        self._target, self._obstacles = sl["target_rel_position"], sl["obstacle_rel_positions"]
        self._mask, self._rates = sl["obstacle_mask"], sl["body_rates"]

    def gain(self, obs: np.ndarray) -> float:
        """The correction's factor in [0, 1] for one raw env observation."""
        d = float(np.linalg.norm(obs[self._target]))
        present = obs[self._mask] > 0.5
        if present.any():
            d = min(d, float(np.linalg.norm(obs[self._obstacles].reshape(-1, 3)[present], axis=1).min()))
        g_distance = np.clip((d - self.d_min) / self.margin, 0.0, 1.0)
        rate = float(np.abs(obs[self._rates]).max())
        g_rate = np.clip((self.max_rate - rate) / (SHIELD_RATE_FRACTION * self.max_rate), 0.0, 1.0)
        return float(g_distance * g_rate)


def residual_observation(obs: np.ndarray, base_action: np.ndarray) -> np.ndarray:
    """The residual agent's observation: ``concat(obs, base_action)`` (float32)."""
    return np.concatenate([np.asarray(obs, dtype=np.float32), np.asarray(base_action, dtype=np.float32)])


class ResidualObservation:
    """The residual agent's observation for one env: ``concat(obs, a_base[, d])`` (float32).

    Args:
        env: the env the agent acts in (its nominal platform, layout and control period).
        disturbance: append the 6 disturbance-estimate entries (:mod:`controllers.disturbance`).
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
        shield_margin: fade the correction out near d_min and the body-rate bound
            (:class:`CorrectionShield`, in training and evaluation alike; the applied factor is
            ``info["shield_gain"]``); 0 turns the shield off.
        violation_penalty: training-only shaping, ``reward -= violation_penalty * n``, with ``n`` the
            number of the obstacle, speed and body-rate constraints violated at this step
            (``info["constraint_violations"]``, the benchmark's definition; reported as
            ``info["violation_penalty"]``); 0 keeps the env's reward.
    """

    def __init__(self, env: gym.Env, base: BasePolicy, scale: float = 0.03, disturbance: bool = False,
                 time_constant: float = 0.25, correction_penalty: float = 0.0, space: str = "rotor",
                 violation_penalty: float = 0.0, shield_margin: float = 0.0) -> None:
        super().__init__(env)
        if not (np.isfinite(scale) and 0 < scale <= 2):
            raise ValueError(f"scale must be in (0, 2] (got {scale!r})")
        for name, value in (("correction_penalty", correction_penalty), ("violation_penalty", violation_penalty)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0 (got {value!r})")
        self.base, self.scale, self.correction_penalty = base, float(scale), float(correction_penalty)
        self.violation_penalty = float(violation_penalty)
        self.shield = CorrectionShield(env, shield_margin) if shield_margin > 0 else None
        self._obs = None
        k = env.action_space.shape[0]
        n = correction_size(space, k)
        self.compose = ResidualObservation(env, disturbance, time_constant)
        self.observation_space = self.compose.space(env.observation_space)
        self.action_space = gym.spaces.Box(-np.ones(n, np.float32), np.ones(n, np.float32), dtype=np.float32)
        self._base_action = np.zeros(k, np.float32)

    def _base(self, obs: np.ndarray) -> tuple[np.ndarray, float]:
        t0 = time.perf_counter()
        action, _ = self.base.predict(obs)
        return action, time.perf_counter() - t0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env_reset(seed=seed, options=options)
        return self.agent_observation(obs, info, *self._base(obs), first=True), info

    def step(self, correction: np.ndarray):
        obs, reward, terminated, truncated, info = self.env_step(correction)
        base = (None, 0.0) if (terminated or truncated) else self._base(obs)
        return self.agent_observation(obs, info, *base, first=False), reward, terminated, truncated, info

    # The three phases of reset and step, for a vector env that computes the base actions of all its
    # worlds in one batch (:class:`training.envs.BatchedBaseVecEnv`): env_reset / env_step, then the
    # base's action on the new observation, then agent_observation.
    def env_reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Reset the env and the base policy; returns the env's observation and info."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.base.reset(info)
        self._obs = obs
        return obs, info

    def env_step(self, correction: np.ndarray):
        """Apply ``correction`` on the current base action; the env's step, shaped, with this step's infos."""
        gain = 1.0 if self.shield is None else self.shield.gain(self._obs)
        action = residual_action(self._base_action, gain * np.asarray(correction, dtype=np.float32), self.scale)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._obs = obs
        info["residual_action"] = action
        if self.shield is not None:
            info["shield_gain"] = gain
        if self.correction_penalty > 0:
            c = np.clip(np.asarray(correction, dtype=np.float64), -1.0, 1.0)
            info["correction_penalty"] = penalty = self.correction_penalty * float(np.mean(c * c))
            reward = float(reward) - penalty
        if self.violation_penalty > 0:
            violated = sum(bool(info["constraint_violations"][name]) for name in PENALISED_VIOLATIONS)
            info["violation_penalty"] = penalty = self.violation_penalty * violated
            reward = float(reward) - penalty
        info["base_action"] = self._base_action.copy()
        return obs, reward, terminated, truncated, info

    def agent_observation(self, obs: np.ndarray, info: dict, base_action: np.ndarray | None, seconds: float,
                          first: bool) -> np.ndarray:
        """Take the base's ``base_action`` on ``obs`` (computed in ``seconds``; ``None`` after an episode's last
        step: the last one stays) and return the agent's observation; ``first``: ``obs`` is a reset's."""
        if base_action is not None:
            self._base_action = np.asarray(base_action, dtype=np.float32)
            info["base_compute_time"] = seconds
        if first:
            info["base_action"] = self._base_action.copy()
        return self.compose(obs, self._base_action, first=first)
