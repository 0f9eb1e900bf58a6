"""NMPC parameters learned by SAC: the agent's action is the NMPC's parameter vector (issue 13 section 3).

As in leap-c's SAC-ZOP, the agent does not act on the rotors: every ``hold`` control steps it chooses
the runtime parameters of the NMPC (:data:`~controllers.weights.RUNTIME_WEIGHTS` scaled, and the
desired target distance of eq. 4.26 offset), the NMPC computes the rotor commands of those steps with
every constraint inside its OCP, and SAC's critic scores (observation, parameters). Nothing is
differentiated through the solver.

- Action (:func:`params_action_space`, names :func:`action_names`): the natural-log factors on the
  :data:`~controllers.schedule.SEARCH_WEIGHTS` and the distance offset [m] of the searched phase
  schedule's per-phase vector (:meth:`~controllers.schedule.PhaseSchedule.from_vector`), in a bounded
  Box, applied to both phases of that schedule (:func:`shifted_schedule`): the horizon's stages keep
  their phase, so action 0 is the searched schedule itself (``nmpc_schedule``) and training starts from
  the search's solution.
- Observation (:class:`ParamsController`): the env observation, the episode time [s], the phase
  (1 in the approach, t < ``switch_time``, else 0) and the held action.
- Reward: the sum over the hold of the env's rewards (``params.reward="env"``: its distance, view, centering,
  obstacle and termination terms), of :func:`goal_reward` (``"goal"``: the search's J per step, what the
  issue's goal measures), or of the goal reward minus a shadow world's that flies the base schedule on the
  same scenario (``"paired"``: a full episode sums to ``steps x (J_base - J_agent)``).
- Action entries (``params.action``, :data:`ACTION_ENTRIES`): all four, the offset alone, or the offset and
  the distance weight; the entries the agent does not move stay at the searched schedule.

:class:`ParamsVecEnv` is the training env (an SB3 ``VecEnv`` over B worlds, the NMPCs of all worlds in
one :class:`controllers.BatchNMPCPolicy` call per control step); :class:`ParamsAgentPolicy` is a saved
agent acting on raw observations, for ``uavpe evaluate/benchmark --policy params=RUN``.
"""

from __future__ import annotations

import time
from copy import deepcopy
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from controllers.schedule import SEARCH_PRICES, SEARCH_WEIGHTS, PhaseSchedule

from .config import PARAMS_BASES, ParamsConfig, TrainConfig
from .residual import PENALISED_VIOLATIONS, make_base_policy

TRAIN_SEED_OFFSET = 1000
"""Training world i's first episode is seeded ``TRAIN_SEED_OFFSET + seed + i``: no training episode is a
development (100-199) or test (200-299) scenario."""
PAIRED_SEED_LOW = 1 << 20
"""With ``params.reward="paired"`` every episode after a world's first is seeded explicitly (the world and its
shadow alike) from ``[PAIRED_SEED_LOW, 2**31)``, drawn by a generator seeded with the first episode's seed: far
from the development and test seeds."""
TIME_FEATURES = ("time", "approach")
"""The entries between the env observation and the held action in the agent's observation."""


def goal_reward(info: dict[str, Any], d_target: float, terminated: bool, episode_steps: int,
                violation_price: float = SEARCH_PRICES["violation"]) -> float:
    """One control step's ``"goal"`` reward, minus the step's share of J (:data:`SEARCH_PRICES`).

    ``-(|d - d*| + 5 [target out of view] + 50 [obstacle, speed or body-rate bound violated])``, and on a
    termination ``-10 episode_steps`` (J's early-end price times the full episode's steps, the sum's scale):
    summed over a full episode it is ``-episode_steps J``. An early end also drops the remaining steps'
    costs, each at most ``1 + 5 + 50``, so it pays only if they exceed 10 per step on average, which no
    flown episode comes near. ``violation_price`` replaces J's 50 (``params.violation_price``).
    """
    cv = info["constraint_violations"]
    violated = bool(cv["obstacle"] or cv["speed"] or cv["body_rate"])
    cost = (abs(info["target_distance"] - d_target) + SEARCH_PRICES["view"] * (1.0 - float(info["target_in_fov"]))
            + violation_price * float(violated))
    return -cost - (SEARCH_PRICES["early_end"] * episode_steps if terminated else 0.0)


def action_names() -> tuple[str, ...]:
    """The full action's entries: ``log_<weight>`` for each of ``SEARCH_WEIGHTS``, then ``offset`` [m]."""
    return (*(f"log_{w}" for w in SEARCH_WEIGHTS), "offset")


ACTION_ENTRIES: dict[str, tuple[str, ...]] = {"all": action_names(), "offset": ("offset",),
                                              "offset_distance": ("log_target_distance", "offset")}
"""``ParamsConfig.action`` -> the entries of :func:`action_names` the agent moves (in that order); the others
stay 0, at the searched schedule."""


def params_action_space(log_scale_bound: float, offset_bound: float, action: str = "all") -> gym.spaces.Box:
    """The agent's Box over ``ACTION_ENTRIES[action]``: log-factors in [-log_scale_bound, log_scale_bound], the
    offset in [-offset_bound, offset_bound] m."""
    ParamsConfig(log_scale_bound=log_scale_bound, offset_bound=offset_bound, action=action)  # checked once
    high = np.array([offset_bound if e == "offset" else log_scale_bound for e in ACTION_ENTRIES[action]],
                    dtype=np.float32)
    return gym.spaces.Box(-high, high, dtype=np.float32)


def full_action(action: np.ndarray, entries: tuple[str, ...]) -> np.ndarray:
    """The full :func:`action_names` vector of an action over ``entries``, the other entries 0."""
    full = np.zeros(len(action_names()), np.float32)
    full[[action_names().index(e) for e in entries]] = action
    return full


def shifted_schedule(start: PhaseSchedule, action: np.ndarray) -> PhaseSchedule:
    """``start`` with both phases' ``SEARCH_WEIGHTS`` times ``exp(action[:-1])`` and offsets plus ``action[-1]``.

    A zero action returns a schedule equal to ``start`` to the bit (``w * exp(0) == w``).
    """
    a = np.asarray(action, dtype=float)
    factors = np.exp(a[:-1])

    def scaled(weights):
        return weights.with_changes(**{n: getattr(weights, n) * float(f)
                                       for n, f in zip(SEARCH_WEIGHTS, factors, strict=True)})

    offset = float(a[-1])
    return PhaseSchedule(scaled(start.approach), scaled(start.follow), start.approach_offset + offset,
                         start.follow_offset + offset, start.switch_time)


class ParamsController:
    """One world's NMPC whose parameters the agent sets every ``hold`` control steps.

    Holds the :class:`~controllers.schedule.ScheduledNMPCPolicy` of the base's starting schedule
    (``PARAMS_BASES``, built by :func:`training.residual.make_base_policy`), the held action and the
    episode's step count; builds the agent's observation. The training env and the evaluation policy
    both act through it.

    Args:
        env: the env the NMPC acts in (its model, layout and control period).
        config: the :class:`~training.config.ParamsConfig` (base, hold, bounds).
    """

    def __init__(self, env: gym.Env, config: ParamsConfig) -> None:
        if config.base not in PARAMS_BASES:
            raise ValueError(f"params.base must be one of {tuple(PARAMS_BASES)} (got {config.base!r})")
        self.config = config
        self.policy = make_base_policy(PARAMS_BASES[config.base], env)
        self.start = self.policy.schedule
        self.entries = ACTION_ENTRIES[config.action]
        self.space = params_action_space(config.log_scale_bound, config.offset_bound, config.action)
        self.control_period = float(env.unwrapped.sim_config.control_period)
        self.action = np.zeros(self.space.shape, np.float32)
        self.steps = 0

    @property
    def extra(self) -> int:
        """Entries the agent's observation adds to the env's."""
        return len(TIME_FEATURES) + self.space.shape[0]

    def observation_space(self, obs_space: gym.spaces.Box) -> gym.spaces.Box:
        """The agent's observation space for the env's ``obs_space``."""
        lo = np.concatenate([obs_space.low, [0.0, 0.0], self.space.low]).astype(np.float32)
        hi = np.concatenate([obs_space.high, [np.inf, 1.0], self.space.high]).astype(np.float32)
        return gym.spaces.Box(lo, hi, dtype=np.float32)

    def reset(self, info: dict | None) -> None:
        """Start an episode (reset info ``info``) at the starting schedule (action 0)."""
        self.policy.reset(info)
        self.steps = 0
        self.set_action(np.zeros(self.space.shape, np.float32))

    def set_action(self, action: np.ndarray) -> None:
        """Hold ``action`` (inside the Box, else ``ValueError``) from the next control step on."""
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        if a.shape != self.space.shape or not np.all(np.isfinite(a)):
            raise ValueError(f"params action must be {self.space.shape[0]} finite values {self.entries} "
                             f"(got {action!r})")
        if np.any(a < self.space.low) or np.any(a > self.space.high):
            raise ValueError(f"params action must lie in [{self.space.low.tolist()}, {self.space.high.tolist()}] "
                             f"(got {a.tolist()})")
        self.action = a
        self.policy.set_schedule(shifted_schedule(self.start, full_action(a, self.entries)))

    def observation(self, obs: np.ndarray) -> np.ndarray:
        """``concat(obs, [t, approach], held action)`` (float32), t = steps x control period [s]."""
        t = self.steps * self.control_period
        phase = [t, float(t < self.start.switch_time)]
        return np.concatenate([np.asarray(obs, np.float32), np.asarray(phase, np.float32), self.action])


class ParamsVecEnv(VecEnv):
    """SB3 ``VecEnv`` whose action per world is the NMPC's parameter vector, held ``config.hold`` control steps.

    A step sets each world's parameters, then runs up to ``hold`` control steps in which the worlds'
    NMPCs decide in one :class:`~training.evaluate.WorldPolicies` batch call per step (over ``threads``
    threads) and every env steps. A world whose episode ends inside the hold stops there: its reward is
    the sum up to that step, ``info["terminal_observation"]`` the agent's observation of its last state,
    ``info["TimeLimit.truncated"]`` whether it was cut by the time limit, and the returned observation is
    its next episode's first (SB3's same-step autoreset); the other worlds finish the hold. ``info`` is
    the world's last env step's, plus ``hold_steps`` (control steps this hold) and ``hold_actions``
    ((hold, K) rotor commands, NaN past ``hold_steps``).

    With ``config.reward == "paired"`` each world i has a shadow world (``shadow_envs[i]``, an env like
    ``envs[i]``) reset with the same seed at every episode start (so the same scenario, plant and wind draws)
    and flown in lockstep by the base schedule (action 0) in the same NMPC batch. World i's reward per hold is
    its goal reward minus the shadow's over the same control steps (``info["base_reward"]``: the shadow's), so
    an agent flying action 0 gets 0. A shadow that ends first (a crash) stops there, costing nothing more;
    when the agent's episode ends first, the shadow is flown on to its episode's end inside that step and its
    remaining goal reward subtracted too, so that a full episode's rewards sum to
    ``steps x (J_shadow - J_agent)``. Both then reset together; every episode after the first is seeded
    explicitly (:data:`PAIRED_SEED_LOW`).

    Args:
        envs: one env per world (e.g. ``make_env`` wrapped in ``EpisodeMetricsWrapper``).
        config: the :class:`~training.config.ParamsConfig`.
        threads: the NMPC batch's threads (``None``: one per CPU, at most one per world).
        violation_penalty: subtract ``w n`` per control step from the reward of ``config.reward``, ``n`` the
            number of ``PENALISED_VIOLATIONS`` violated (``info["constraint_violations"]``); 0 (evaluation) none.
        shadow_envs: one env per world for the base's shadow worlds, exactly when ``config.reward == "paired"``.
    """

    def __init__(self, envs: list[gym.Env], config: ParamsConfig, threads: int | None = None,
                 violation_penalty: float = 0.0, shadow_envs: list[gym.Env] | None = None) -> None:
        from .evaluate import WorldPolicies

        if not envs:
            raise ValueError("ParamsVecEnv needs at least one env (got 0)")
        if not (np.isfinite(violation_penalty) and violation_penalty >= 0):
            raise ValueError(f"violation_penalty must be finite and >= 0 (got {violation_penalty!r})")
        paired = config.reward == "paired"
        if paired != (shadow_envs is not None) or (paired and len(shadow_envs) != len(envs)):
            raise ValueError(f"shadow_envs must be one env per world ({len(envs)}) with params.reward='paired' and "
                             f"None otherwise (got {None if shadow_envs is None else len(shadow_envs)} with "
                             f"params.reward={config.reward!r})")
        self.envs = list(envs)
        self.config = config
        self.controllers = [ParamsController(env, config) for env in self.envs]
        self.shadow_envs = list(shadow_envs or [])
        self.shadows = [ParamsController(env, config) for env in self.shadow_envs]
        """The base's shadow worlds (``"paired"`` only), always at action 0."""
        self.nmpc = WorldPolicies([c.policy for c in self.controllers + self.shadows], threads=threads)
        first = self.controllers[0]
        super().__init__(len(envs), first.observation_space(envs[0].observation_space), first.space)
        self.hold = config.hold
        self.violation_price = (SEARCH_PRICES["violation"] if config.violation_price is None
                                else float(config.violation_price))
        self.violation_penalty = float(violation_penalty)
        self.num_rotors = envs[0].action_space.shape[0]
        self._obs: list[np.ndarray | None] = [None] * self.num_envs
        self._actions = np.zeros((self.num_envs, *first.space.shape), np.float32)
        self._goal: list[tuple[float, int]] = [(0.0, 0)] * self.num_envs  # (d_target, episode steps) per world
        self._shadow_obs: list[np.ndarray | None] = [None] * len(self.shadows)
        self._shadow_live = np.zeros(len(self.shadows), dtype=bool)
        self._episode_rngs: list[np.random.Generator | None] = [None] * len(self.shadows)
        self.nmpc_seconds = 0.0
        """Wall time of the NMPC batch calls so far [s]."""
        self.env_seconds = 0.0
        """Wall time of the env steps and resets so far [s]."""
        self.env_steps = 0
        """Control steps taken so far, all worlds (the shadows' not counted)."""
        self.shadow_steps = 0
        """Control steps the shadow worlds took so far."""

    def _reset_world(self, i: int, seed: int | None = None) -> np.ndarray:
        t0 = time.perf_counter()
        if self.shadows:
            if seed is not None:
                self._episode_rngs[i] = np.random.default_rng(seed)
            else:
                if self._episode_rngs[i] is None:  # reset() without seeds: a fresh stream
                    self._episode_rngs[i] = np.random.default_rng()
                seed = int(self._episode_rngs[i].integers(PAIRED_SEED_LOW, 2**31))
            shadow_obs, shadow_info = self.shadow_envs[i].reset(seed=seed)
            self.shadows[i].reset(shadow_info)
            self._shadow_obs[i] = shadow_obs
            self._shadow_live[i] = True
        obs, info = self.envs[i].reset(seed=seed)
        self.env_seconds += time.perf_counter() - t0
        self.reset_infos[i] = info
        self.controllers[i].reset(info)
        self._obs[i] = obs
        scenario = info["scenario"]
        self._goal[i] = (float(scenario.d_target),
                         int(round(scenario.duration / self.controllers[i].control_period)))
        return obs

    def reset(self) -> VecEnvObs:
        for i in range(self.num_envs):
            self._reset_world(i, self._seeds[i])
        self._reset_seeds()
        return np.stack([c.observation(o) for c, o in zip(self.controllers, self._obs, strict=True)])

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)

    def _shadow_step(self, i: int, command: np.ndarray) -> float:
        """One control step of world i's shadow; its goal reward."""
        obs, _, terminated, truncated, info = self.shadow_envs[i].step(command)
        self.shadows[i].steps += 1
        self.shadow_steps += 1
        self._shadow_obs[i] = obs
        if terminated or truncated:
            self._shadow_live[i] = False
        d_target, episode_steps = self._goal[i]
        return goal_reward(info, d_target, terminated, episode_steps, self.violation_price)

    def step_wait(self) -> VecEnvStepReturn:
        n = self.num_envs
        for c, a in zip(self.controllers, self._actions, strict=True):
            c.set_action(a)
        rewards = np.zeros(n, np.float32)
        own = np.zeros(n)  # the worlds' rewards in float64 and the shadows' ("paired")
        base = np.zeros(n)
        dones = np.zeros(n, dtype=bool)
        steps = np.zeros(n, dtype=int)
        commands = np.full((n, self.hold, self.num_rotors), np.nan, np.float32)
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        for k in range(self.hold):
            live = [i for i in range(n) if not dones[i]]
            if not live:
                break
            t0 = time.perf_counter()
            shadow = [i for i in live if self.shadows and self._shadow_live[i]]
            decisions = self.nmpc.predict({**{i: self._obs[i] for i in live},
                                           **{n + i: self._shadow_obs[i] for i in shadow}})
            t1 = time.perf_counter()
            self.nmpc_seconds += t1 - t0
            for i in live:
                action = decisions[i][0]
                obs, reward, terminated, truncated, info = self.envs[i].step(action)
                self.controllers[i].steps += 1
                commands[i, k] = action
                if self.config.reward in ("goal", "paired"):
                    d_target, episode_steps = self._goal[i]
                    reward = goal_reward(info, d_target, terminated, episode_steps, self.violation_price)
                if self.violation_penalty > 0:
                    cv = info["constraint_violations"]
                    reward = float(reward) - self.violation_penalty * sum(bool(cv[v]) for v in PENALISED_VIOLATIONS)
                rewards[i] += np.float32(reward)
                own[i] += float(reward)
                steps[i] += 1
                infos[i] = info
                self._obs[i] = obs
                if terminated or truncated:
                    dones[i] = True
                    info["terminal_observation"] = self.controllers[i].observation(obs)
                    info["TimeLimit.truncated"] = bool(truncated and not terminated)
            for i in shadow:
                base[i] += self._shadow_step(i, decisions[n + i][0])
            self.env_seconds += time.perf_counter() - t1
        # The shadows whose agent's episode ended first fly on to their episode's end.
        pending = [int(i) for i in np.flatnonzero(dones) if self.shadows and self._shadow_live[i]]
        while pending:
            t0 = time.perf_counter()
            decisions = self.nmpc.predict({n + i: self._shadow_obs[i] for i in pending})
            t1 = time.perf_counter()
            self.nmpc_seconds += t1 - t0
            for i in pending:
                base[i] += self._shadow_step(i, decisions[n + i][0])
            self.env_seconds += time.perf_counter() - t1
            pending = [i for i in pending if self._shadow_live[i]]
        if self.shadows:
            rewards = (own - base).astype(np.float32)
        for i in np.flatnonzero(dones):
            self._reset_world(int(i))
        for i in range(n):
            infos[i]["hold_steps"] = int(steps[i])
            infos[i]["hold_actions"] = commands[i]
            if self.shadows:
                infos[i]["base_reward"] = float(base[i])
        self.env_steps += int(steps.sum())
        obs = np.stack([c.observation(o) for c, o in zip(self.controllers, self._obs, strict=True)])
        return obs, rewards, dones, deepcopy(infos)

    def close(self) -> None:
        self.nmpc.close()
        for env in self.envs + self.shadow_envs:
            env.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for i in self._get_indices(indices):
            setattr(self.envs[i], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self.envs[i], method_name)(*method_args, **method_kwargs) for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        from stable_baselines3.common.env_util import is_wrapped

        return [is_wrapped(self.envs[i], wrapper_class) for i in self._get_indices(indices)]


class ParamsAgentPolicy:
    """A saved NMPC-parameter agent acting on raw env observations (``reset(info)``, ``predict(obs)``).

    Every ``hold`` control steps of an episode (from its first) it normalises the agent's observation with
    the saved statistics, takes the deterministic SAC action and sets the NMPC's parameters; every step the
    NMPC returns the rotor command, as in :class:`ParamsVecEnv`.

    Args:
        model_path: the ``.zip`` (or run directory) of a run with ``params.enabled``.
        env: the env it will act in.
    """

    def __init__(self, model_path: str | Path, env: gym.Env) -> None:
        from .agents import load_agent

        self.config, self.model, self.obs_rms = load_agent(model_path)
        if not self.config.params.enabled:
            raise ValueError(f"{model_path} is not an NMPC-parameter run (its config has params.enabled false)")
        self.controller = ParamsController(env, self.config.params)
        expected = (env.observation_space.shape[0] + self.controller.extra,)
        if self.model.observation_space.shape != expected:
            raise ValueError(f"model {model_path} was trained with observations of shape "
                             f"{self.model.observation_space.shape}; this env needs {expected}")
        self.last_info: dict = {}

    def reset(self, info: dict | None = None) -> None:
        """Start an episode at the starting schedule."""
        self.controller.reset(info)

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        """The rotor command for one raw observation; returns ``(action, None)``."""
        c = self.controller
        if c.steps % c.config.hold == 0:
            x = c.observation(obs)
            x = self.obs_rms.normalize_obs(x) if self.obs_rms is not None else x
            action, _ = self.model.predict(x, deterministic=deterministic)
            c.set_action(action)
            self.last_info = {"params": c.action.copy()}
        command, _ = c.policy.predict(obs)
        c.steps += 1
        return command, None


def make_params_vec_env(cfg: TrainConfig, n_envs: int, seed: int, evaluation: bool) -> ParamsVecEnv:
    """The :class:`ParamsVecEnv` of ``cfg`` (``training.envs.make_vec_env`` wraps it in ``VecMonitor`` and
    ``VecNormalize``): ``n_envs`` worlds with the episode metrics of :mod:`training.monitor` (and their shadows
    with ``params.reward="paired"``); training world i
    seeded ``TRAIN_SEED_OFFSET + seed + i`` with ``params.violation_penalty``, evaluation worlds ``seed + i`` on
    the env's reward."""
    from .envs import make_env
    from .monitor import EpisodeMetricsWrapper

    def world() -> gym.Env:
        return make_env(cfg.env.env_id, cfg.env.env_kwargs, None, cfg.env.max_episode_steps)

    envs = [EpisodeMetricsWrapper(world()) for _ in range(n_envs)]
    shadows = [world() for _ in range(n_envs)] if cfg.params.reward == "paired" else None
    venv = ParamsVecEnv(envs, cfg.params, cfg.params.threads, 0.0 if evaluation else cfg.params.violation_penalty,
                        shadows)
    venv.seed(seed if evaluation else TRAIN_SEED_OFFSET + seed)
    return venv
