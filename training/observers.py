"""The model-error estimate for many worlds at once, and the pure-RL agent's observation.

:class:`BatchDisturbanceObserver` is :class:`controllers.disturbance.DisturbanceObserver` over a
batch of observations (B, n_obs): the same estimate, d_k = LPF[(v_k - v_{k-1}) / T - (a(x_k) +
a(x_{k-1})) / 2], with the nominal model's accelerations a(x) from the one model
(``dynamics.multirotor_rhs``) compiled over the batch; a test holds it equal to the single-world
observer on a rollout. :class:`VectorDisturbanceObservation` appends it to a vector env's
observation, with next-step autoreset handled. :class:`PureRLObservation` builds the same agent
observation (env observation, action history, estimate) for one env step by step, for a saved
agent acting in an evaluation (:class:`training.lean_ppo.LeanAgentPolicy`).
"""

from __future__ import annotations

import gymnasium as gym
import numba
import numpy as np
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from controllers.disturbance import DISTURBANCE_SIZE
from uav_perception_env.dynamics import multirotor_rhs
from uav_perception_env.observation import ObservationLayout
from uav_perception_env.platform import Platform
from uav_perception_env.state import GAMMA_START
from uav_perception_env.wrappers import ActionHistory, NextStepAutoreset, concat_space, hover_command


@numba.njit(cache=True)
def _measure_batch(obs, p_off, q_off, v_off, w_off, rotor_off, mass, gravity, inertia, inertia_inv, force_matrix,
                   torque_matrix, rates, accel):
    """(v, omega) and the nominal model's (v_dot, omega_dot) of every row of ``obs`` into ``rates``, ``accel``.

    The state is read as :meth:`ObservationLayout.own_state` reads it (quaternion renormalised,
    gamma = Omega^2); the rotor input does not enter these rows of eq. 4.6.
    """
    k = force_matrix.shape[1]
    x = np.empty(GAMMA_START + k)
    u = np.zeros(k)
    f_ext = np.zeros(3)
    out = np.empty(GAMMA_START + k)
    for b in range(obs.shape[0]):
        for i in range(3):
            x[i] = obs[b, p_off + i]
            x[7 + i] = obs[b, v_off + i]
            x[10 + i] = obs[b, w_off + i]
        norm = 0.0
        for i in range(4):
            norm += float(obs[b, q_off + i]) ** 2
        norm = max(np.sqrt(norm), 1e-12)
        for i in range(4):
            x[3 + i] = obs[b, q_off + i] / norm
        for j in range(k):
            x[GAMMA_START + j] = float(obs[b, rotor_off + j]) ** 2
        multirotor_rhs(out, x, u, mass, gravity, inertia, inertia_inv, force_matrix, torque_matrix, f_ext)
        for i in range(6):
            rates[b, i] = x[7 + i]
            accel[b, i] = out[7 + i]


class BatchDisturbanceObserver:
    """The :class:`~controllers.disturbance.DisturbanceObserver` estimate of B worlds (B, 6).

    Args:
        platform: the nominal platform (the model, not the perturbed plant).
        layout: the env's observation layout.
        period: control period T [s].
        num_worlds: B.
        time_constant: low-pass time constant tau [s], > 0.
    """

    size = DISTURBANCE_SIZE

    def __init__(self, platform: Platform, layout: ObservationLayout, period: float, num_worlds: int,
                 time_constant: float = 0.25) -> None:
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be > 0 s (got {period!r})")
        if not (np.isfinite(time_constant) and time_constant > 0):
            raise ValueError(f"disturbance time_constant must be > 0 s (got {time_constant!r})")
        self.platform, self.period = platform, float(period)
        self.alpha = self.period / (time_constant + self.period)
        sl = layout.slices
        self._offsets = tuple(sl[name].start for name in ("position", "quaternion", "velocity", "body_rates",
                                                          "rotor_rates"))
        self.estimate = np.zeros((num_worlds, self.size))
        self._rates, self._accel = np.zeros((num_worlds, 6)), np.zeros((num_worlds, 6))
        self._new_rates, self._new_accel = np.zeros((num_worlds, 6)), np.zeros((num_worlds, 6))

    def _measure(self, obs: np.ndarray) -> None:
        p = self.platform
        _measure_batch(np.asarray(obs), *self._offsets, p.mass, p.gravity, p.inertia, p.inertia_inv, p.force_matrix,
                       p.torque_matrix, self._new_rates, self._new_accel)

    def reset(self, obs: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Start the episodes of the worlds in ``mask`` (all if ``None``) at ``obs`` (B, n_obs): estimate 0."""
        self._measure(obs)
        m = slice(None) if mask is None else mask
        self._rates[m], self._accel[m] = self._new_rates[m], self._new_accel[m]
        self.estimate[m] = 0.0
        return self.estimate.copy()

    def update(self, obs: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Fold in the next observation of the worlds in ``mask`` (all if ``None``); returns the estimate (B, 6)."""
        self._measure(obs)
        m = slice(None) if mask is None else mask
        residual = (self._new_rates[m] - self._rates[m]) / self.period - 0.5 * (self._new_accel[m] + self._accel[m])
        self.estimate[m] += self.alpha * (residual - self.estimate[m])
        self._rates[m], self._accel[m] = self._new_rates[m], self._new_accel[m]
        return self.estimate.copy()


def _estimate_space() -> gym.spaces.Box:
    return gym.spaces.Box(np.full(DISTURBANCE_SIZE, -np.inf, np.float32), np.full(DISTURBANCE_SIZE, np.inf, np.float32),
                          dtype=np.float32)


class VectorDisturbanceObservation(NextStepAutoreset):
    """Vector env: each world's observation = concat(obs, its disturbance estimate (6,)).

    The estimate reads the env's own observation (the first ``n_obs`` entries of what this wrapper
    receives, so it can sit outside :class:`~uav_perception_env.wrappers.VectorActionHistoryObservation`),
    restarts at 0 at ``reset()`` and in a world's autoreset step.

    Args:
        env: the batched ``UAVPerceptionVectorEnv``, possibly wrapped.
        time_constant: the estimate's low-pass time constant [s].
    """

    def __init__(self, env: VectorEnv, time_constant: float = 0.25) -> None:
        super().__init__(env)
        base = env.unwrapped
        self._n_obs = base.observation_layout.size
        self.observer = BatchDisturbanceObserver(base.platform, base.observation_layout,
                                                 base.sim_config.control_period, self.num_envs, time_constant)
        self.single_observation_space = concat_space(env.single_observation_space, _estimate_space())
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._reset_all()
        d = self.observer.reset(obs[:, :self._n_obs])
        return np.concatenate([obs, d.astype(np.float32)], axis=1), info

    def step(self, actions: np.ndarray):
        obs, reward, terminated, truncated, info, resetting = self._step(actions)
        raw = obs[:, :self._n_obs]
        if resetting.any():
            self.observer.update(raw, ~resetting)
            d = self.observer.reset(raw, resetting)
        else:
            d = self.observer.update(raw)
        return np.concatenate([obs, d.astype(np.float32)], axis=1), reward, terminated, truncated, info


class PureRLObservation:
    """One env's agent observation, step by step: concat(obs, last H env actions, disturbance estimate).

    What :class:`~uav_perception_env.wrappers.VectorActionHistoryObservation` and
    :class:`VectorDisturbanceObservation` (in that order) give one world of a vector env.

    Args:
        env: the env the agent acts in (its nominal platform, layout, control period, action mode).
        action_history: H (0: none).
        disturbance: append the estimate.
        time_constant: its low-pass time constant [s].
    """

    def __init__(self, env: gym.Env, action_history: int = 0, disturbance: bool = False,
                 time_constant: float = 0.25) -> None:
        base = env.unwrapped
        self.history = ActionHistory(1, hover_command(env), action_history) if action_history else None
        self.observer = (BatchDisturbanceObserver(base.platform, base.observation_layout,
                                                  base.sim_config.control_period, 1, time_constant)
                         if disturbance else None)
        self.extra = (self.history.values.shape[1] if self.history else 0) + (DISTURBANCE_SIZE if disturbance else 0)

    def __call__(self, obs: np.ndarray, first: bool) -> np.ndarray:
        """The agent's observation of the env's ``obs``; ``first`` marks a reset's (restarts history and estimate)."""
        parts = [np.asarray(obs, dtype=np.float32)]
        if self.history is not None:
            if first:
                self.history.reset()
            parts.append(self.history.values[0].copy())
        if self.observer is not None:
            row = parts[0][None]
            d = self.observer.reset(row) if first else self.observer.update(row)
            parts.append(d[0].astype(np.float32))
        return np.concatenate(parts)

    def record(self, env_action: np.ndarray) -> None:
        """The env action about to be applied (enters the history of the next observation)."""
        if self.history is not None:
            self.history.push(np.asarray(env_action)[None])
