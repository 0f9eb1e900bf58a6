"""Env construction for training and evaluation: ``make_env``, the hover action map, SB3 vector envs.

- :class:`HoverActionMap` / :class:`HoverActionWrapper`: the agent's a in [-1, 1]^K acts on a
  band around the hover command (see :mod:`training.config` for why).
- :class:`BatchVecEnv`: an SB3 ``VecEnv`` over the numba-batched worlds of
  :class:`~uav_perception_env.vector_env.UAVPerceptionVectorEnv`. SB3 expects *same-step*
  autoreset (the step that ends an episode returns the next episode's first observation and
  keeps the last one in ``info["terminal_observation"]``), while the Gymnasium vector env
  resets on the *next* step; translating one into the other through the public API would
  feed SAC a fake transition per episode, so the adapter drives the same compiled
  :class:`~uav_perception_env.simulator.WorldBatch` itself. World ``i`` seeded with ``s`` equals
  ``gym.make(env_id)`` reset with seed ``s + i`` (``tests/unit/training/test_envs.py``).
- :class:`BatchedBaseVecEnv`: residual worlds in one process whose NMPC bases decide in one
  :class:`controllers.BatchNMPCPolicy` call per step (the transitions of ``DummyVecEnv``).
- :func:`make_vec_env`: the training/evaluation ``VecEnv`` for a :class:`~training.config.TrainConfig`
  (batch env for pure RL; for residual RL ``BatchedBaseVecEnv`` on an NMPC base with several
  worlds, else a ``SubprocVecEnv``/``DummyVecEnv`` of residual-wrapped envs), wrapped in
  ``VecMonitor`` and ``VecNormalize``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor, VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

import uav_perception_env  # noqa: F401  (registers the ids)
from uav_perception_env import kernels as K
from uav_perception_env.config import resolve
from uav_perception_env.platform import Platform
from uav_perception_env.simulator import WorldBatch
from uav_perception_env.spaces import action_space, observation_space, rate_action

from .config import NMPC_BASES, EnvConfig, TrainConfig
from .monitor import BatchEpisodeMetrics, EpisodeMetricsWrapper

EVAL_SEED_OFFSET = 10_000


def env_spec_kwargs(env_id: str, env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The registered kwargs of ``env_id`` updated with ``env_kwargs`` (what ``gym.make`` would pass)."""
    if env_id not in gym.registry:
        raise ValueError(f"env_id must be a registered id such as 'UAVPerception/Follow-v0' (got {env_id!r}); "
                         f"known: {sorted(k for k in gym.registry if k.startswith('UAVPerception/'))}")
    return {**gym.spec(env_id).kwargs, **(env_kwargs or {})}


class HoverActionMap:
    """a_env = clip(a_hover + band * a, -1, 1), with a_hover the normalised hover rate command.

    Args:
        platform: the nominal platform (its ``hover_omega``).
        band: half-width of the band in the env's normalised units.
    """

    def __init__(self, platform: Platform, band: float) -> None:
        if not 0 < band <= 2:
            raise ValueError(f"hover_band must be in (0, 2] (got {band!r})")
        self.band = float(band)
        omega = platform.hover_omega
        self.center = rate_action(platform, omega)

    def __call__(self, action: np.ndarray) -> np.ndarray:
        return np.clip(self.center + self.band * np.asarray(action, dtype=np.float64), -1.0, 1.0)

    def inverse(self, env_action: np.ndarray) -> np.ndarray:
        """The agent action that maps to ``env_action`` (inside the band)."""
        return (np.asarray(env_action, dtype=np.float64) - self.center) / self.band


class HoverActionWrapper(gym.ActionWrapper):
    """Agent actions in [-1, 1]^K act on a band around hover (rate mode only)."""

    def __init__(self, env: gym.Env, band: float) -> None:
        super().__init__(env)
        if env.unwrapped.sim_config.action_mode != "rate":
            raise ValueError("hover_band needs action_mode='rate' (acceleration mode already centres on 0)")
        self.action_map = HoverActionMap(env.unwrapped.platform, band)
        self.action_space = env.action_space

    def action(self, action: np.ndarray) -> np.ndarray:
        return self.action_map(action)


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None, hover_band: float | None = None,
             max_episode_steps: int | None = None) -> gym.Env:
    """One env: ``gym.make(env_id, **env_kwargs)``, optionally with the hover band and a shorter limit."""
    env_spec_kwargs(env_id)
    kwargs = dict(env_kwargs or {})
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    env = gym.make(env_id, **kwargs)
    if hover_band is not None:
        env = HoverActionWrapper(env, hover_band)
    return env


class BatchVecEnv(VecEnv):
    """SB3 ``VecEnv`` over ``num_envs`` numba-batched worlds, with same-step autoreset.

    Args:
        env_id: registered id (its scenario, platform and options, updated by ``env_kwargs``).
        num_envs: number of worlds.
        env_kwargs: as for ``gym.make``.
        action_transform: maps the agent's (num_envs, K) actions to env actions (the hover band).
        max_episode_steps: truncate earlier than the scenario's duration.
        seed: world i's first episode is seeded with ``seed + i``.
        constraint_penalty: reward shaping weight on body-rate and speed bound excess
            (:class:`training.config.EnvConfig`); 0 keeps the env's reward.
    """

    def __init__(self, env_id: str, num_envs: int, env_kwargs: dict[str, Any] | None = None,
                 action_transform: Callable[[np.ndarray], np.ndarray] | None = None,
                 max_episode_steps: int | None = None, seed: int | None = None,
                 constraint_penalty: float = 0.0) -> None:
        kwargs = env_spec_kwargs(env_id, env_kwargs)
        kwargs.pop("render_mode", None)
        self.scenario, self.platform, self.camera, self.realism, self.sim_config = resolve(
            kwargs.pop("scenario"), kwargs.pop("platform", "quad_x"), kwargs.pop("camera", None),
            kwargs.pop("realism", None), kwargs.pop("reward_weights", None), **kwargs)
        self.env_id = env_id
        self._world = WorldBatch(self.platform, self.camera, self.scenario, self.realism, self.sim_config, num_envs)
        self.observation_layout = self._world.layout
        self.render_mode = None
        super().__init__(num_envs, observation_space(self.observation_layout, self.platform, self.scenario),
                         action_space(self.platform))
        self.action_transform = action_transform
        self.max_episode_steps = max_episode_steps
        self.constraint_penalty = float(constraint_penalty)
        self._seed = seed
        self._rngs = [seeding.np_random(None if seed is None else seed + i)[0] for i in range(num_envs)]
        self._actions = np.zeros((num_envs, self.platform.num_rotors))
        self._all = np.ones(num_envs, dtype=np.bool_)
        self.episode_metrics = BatchEpisodeMetrics(num_envs)

    # -- VecEnv API -------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        if seeds is not None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._reset_seeds()
        world = self._world
        self.episode_metrics.clear()
        world.reset_worlds(np.arange(self.num_envs), self._rngs)
        world.observe(self._all)
        return world.obs.copy()

    def seed(self, seed: int | None = None):
        """Seed world i with ``seed + i`` at the next ``reset()``."""
        return super().seed(seed)

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)
        if self.action_transform is not None:
            a = self.action_transform(a)
        self._actions = a

    def step_wait(self):
        world = self._world
        world.action[:] = self._actions
        world.active[:] = True
        world.step()
        self.episode_metrics.update(world)
        obs = world.obs.copy()
        rewards = world.reward.astype(np.float32)
        if self.constraint_penalty > 0:
            m = world.metrics
            excess = (np.maximum(m[K.M_BODY_RATE] / self.platform.max_body_rate - 1.0, 0.0)
                      + np.maximum(m[K.M_SPEED] / self.platform.max_speed - 1.0, 0.0))
            rewards -= (self.constraint_penalty * np.nan_to_num(excess, nan=0.0, posinf=0.0)).astype(np.float32)
        terminated = world.termination != 0
        limit = world.max_steps if self.max_episode_steps is None else np.minimum(world.max_steps,
                                                                                   self.max_episode_steps)
        truncated = (world.step_index >= limit) & ~terminated
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            done_idx = np.flatnonzero(dones)
            for b in done_idx:
                infos[b]["terminal_observation"] = obs[b].copy()
                infos[b]["TimeLimit.truncated"] = bool(truncated[b])
                infos[b]["episode_metrics"] = self.episode_metrics.pop(world, b)
            world.reset_worlds(done_idx, [self._rngs[b] for b in done_idx])  # together, each from its generator
            world.observe(dones)
            obs[done_idx] = world.obs[done_idx]
        return obs, rewards, dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


class BatchedBaseVecEnv(DummyVecEnv):
    """SB3 ``VecEnv`` of residual worlds whose NMPC bases decide in one batch call per step.

    ``DummyVecEnv`` over :class:`~training.residual.ResidualWrapper` envs (the outermost wrapper of
    each), except that a step first steps every world's env (``env_step``), then computes all
    worlds' base actions on their new observations (a reset observation for a world whose episode
    just ended, after ``env_reset``) with one :class:`controllers.BatchNMPCPolicy` over the
    wrappers' own base policies, then composes the agent's observations (``agent_observation``).
    Each world does what its wrapper's ``step`` and ``reset`` do, in the same order, so the
    transitions are ``DummyVecEnv``'s of the same wrappers, seeded alike.

    Args:
        env_fns: functions returning a ``ResidualWrapper`` whose base is a ``controllers.NMPCPolicy``.
        threads: the batch's threads (``None``: one per CPU, at most one per world).
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], threads: int | None = None) -> None:
        from controllers import BatchNMPCPolicy, NMPCPolicy

        from .residual import ResidualWrapper

        super().__init__(env_fns)
        for i, env in enumerate(self.envs):
            if not (isinstance(env, ResidualWrapper) and isinstance(env.base, NMPCPolicy)):
                raise ValueError(f"BatchedBaseVecEnv needs ResidualWrapper envs on an NMPCPolicy base (world {i}: "
                                 f"{type(env).__name__} on {type(getattr(env, 'base', None)).__name__})")
        self.batch = BatchNMPCPolicy([env.base for env in self.envs], threads)
        self.base_compute_time = 0.0
        """Wall time of the last step's batch call [s]."""

    def _bases(self, raw: list[np.ndarray]) -> np.ndarray:
        t0 = time.perf_counter()
        actions, _ = self.batch.predict(np.stack(raw))
        self.base_compute_time = time.perf_counter() - t0
        return actions

    def reset(self) -> VecEnvObs:
        raw = []
        for i, env in enumerate(self.envs):
            maybe_options = {"options": self._options[i]} if self._options[i] else {}
            obs, self.reset_infos[i] = env.env_reset(seed=self._seeds[i], **maybe_options)
            raw.append(obs)
        self._reset_seeds()
        self._reset_options()
        actions = self._bases(raw)
        for i, env in enumerate(self.envs):
            info = self.reset_infos[i]
            self._save_obs(i, env.agent_observation(raw[i], info, actions[i], self.batch.last_info[i]["times"]["total"],
                                                    first=True))
        return self._obs_from_buf()

    def step_wait(self) -> VecEnvStepReturn:
        raw = []
        for i, env in enumerate(self.envs):
            obs, self.buf_rews[i], terminated, truncated, self.buf_infos[i] = env.env_step(self.actions[i])
            self.buf_dones[i] = terminated or truncated
            self.buf_infos[i]["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[i]:
                self.buf_infos[i]["terminal_observation"] = env.agent_observation(obs, self.buf_infos[i], None, 0.0,
                                                                                  first=False)
                obs, self.reset_infos[i] = env.env_reset()
            raw.append(obs)
        actions = self._bases(raw)
        for i, env in enumerate(self.envs):
            info = self.reset_infos[i] if self.buf_dones[i] else self.buf_infos[i]
            self._save_obs(i, env.agent_observation(raw[i], info, actions[i], self.batch.last_info[i]["times"]["total"],
                                                    first=bool(self.buf_dones[i])))
        return self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones), deepcopy(self.buf_infos)

    def close(self) -> None:
        self.batch.close()
        super().close()


def _residual_env_fn(cfg: TrainConfig, evaluation: bool = False) -> Callable[[], gym.Env]:
    def _init() -> gym.Env:
        from .residual import ResidualWrapper, make_base_policy

        env = EpisodeMetricsWrapper(make_env(cfg.env.env_id, cfg.env.env_kwargs, None, cfg.env.max_episode_steps))
        res = cfg.residual
        shaping = {} if evaluation else {"correction_penalty": res.correction_penalty,
                                         "violation_penalty": res.violation_penalty}
        return ResidualWrapper(env, make_base_policy(res.base, env), res.scale, res.disturbance, res.time_constant,
                               space=res.space, shield_margin=res.shield_margin, **shaping)

    return _init


def _raw_vec_env(cfg: TrainConfig, n_envs: int, seed: int, subprocess: bool, evaluation: bool) -> VecEnv:
    env_cfg: EnvConfig = cfg.env
    if cfg.params.enabled:
        from .params import make_params_vec_env

        return make_params_vec_env(cfg, n_envs, seed, evaluation)
    if cfg.residual.enabled:
        fns = [_residual_env_fn(cfg, evaluation) for _ in range(n_envs)]
        res = cfg.residual
        if n_envs > 1 and res.batch_base and res.base in NMPC_BASES:
            venv = BatchedBaseVecEnv(fns, res.base_threads)
        elif subprocess and n_envs > 1:
            venv = SubprocVecEnv(fns, start_method="spawn")
        else:
            venv = DummyVecEnv(fns)
        venv.seed(seed)
        return venv
    kwargs = env_spec_kwargs(env_cfg.env_id, env_cfg.env_kwargs)
    transform = None
    if env_cfg.hover_band is not None:
        from uav_perception_env.presets import get_platform

        transform = HoverActionMap(get_platform(kwargs.get("platform", "quad_x")), env_cfg.hover_band)
    venv = BatchVecEnv(env_cfg.env_id, n_envs, env_cfg.env_kwargs, transform, env_cfg.max_episode_steps, seed,
                       constraint_penalty=0.0 if evaluation else env_cfg.constraint_penalty)
    venv.seed(seed)
    return venv


def make_vec_env(cfg: TrainConfig, *, evaluation: bool = False, subprocess: bool = True) -> VecNormalize | VecEnv:
    """The ``VecEnv`` for training (``evaluation=False``) or periodic evaluation of ``cfg``.

    Training: ``cfg.env.n_envs`` worlds seeded ``cfg.seed + i``. Evaluation: one world seeded
    ``cfg.seed + EVAL_SEED_OFFSET``, reward left unnormalised, statistics frozen (the
    ``EvalCallback`` copies the training statistics into it).
    """
    n = 1 if evaluation else cfg.env.n_envs
    seed = cfg.seed + (EVAL_SEED_OFFSET if evaluation else 0)
    venv = VecMonitor(_raw_vec_env(cfg, n, seed, subprocess and not evaluation, evaluation))
    if cfg.env.normalize_obs or cfg.env.normalize_reward:
        venv = VecNormalize(venv, training=not evaluation, norm_obs=cfg.env.normalize_obs,
                            norm_reward=cfg.env.normalize_reward and not evaluation, gamma=cfg.algo_config.gamma)
    return venv
