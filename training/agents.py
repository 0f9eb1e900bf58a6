"""Trained agents as policies with the base-policy protocol, and policies by name.

:class:`AgentPolicy` wraps a saved SB3 model so that it decides from the env's raw
observation like the NMPC does: it applies the saved ``VecNormalize`` statistics, the hover
band (pure RL) or the residual composition with its base policy (residual RL), and returns
the env action. :func:`make_policy` builds any benchmark policy from a spec string:

- ``"nmpc"``: :class:`controllers.NMPCPolicy` (the thesis's NMPC)
- ``"nmpc_offset_free"``: the same NMPC with the disturbance estimate in its model
  (``NMPCConfig.disturbance_observer``)
- ``"nmpc_offset_free_view"``: that NMPC with the ``follower_view`` weights (follow tasks)
- ``"nmpc_schedule"``: that NMPC with the phase schedule of its runtime weights and desired distance
  searched on the env it runs on (:func:`controllers.schedule.searched_schedule`; FollowRandom-v0 and
  FollowObstaclesRandom-v0, a ``ConfigError`` on any other env)
- ``"geometric"``: :class:`controllers.baselines.GeometricBaseline`
- ``"hover"``: :class:`training.residual.HoverPolicy`
- ``"random"``: uniform random actions (seeded by the episode)
- a path to a ``.zip`` saved by :func:`training.train.train` (or a run directory: its ``best_model.zip``);
  a lean PPO run's (:mod:`training.lean_ppo`) acts through :class:`training.lean_ppo.LeanAgentPolicy`, an
  NMPC-parameter run's (:mod:`training.params`) through :class:`training.params.ParamsAgentPolicy`
"""

from __future__ import annotations

import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from .config import BASE_POLICIES, TrainConfig
from .envs import HoverActionMap
from .residual import BasePolicy, CorrectionShield, ResidualObservation, make_base_policy, residual_action
from .train import ALGORITHMS, vecnormalize_path

NAMED_POLICIES = ("nmpc", "nmpc_offset_free", "nmpc_offset_free_view", "nmpc_schedule", "geometric", "hover",
                  "random")


def resolve_model_path(path: str | Path) -> Path:
    """A model ``.zip``: the path itself, or a run directory's ``best_model.zip`` (else ``final_model.zip``)."""
    p = Path(path)
    if p.is_dir():
        for name in ("best_model.zip", "final_model.zip"):
            if (p / name).exists():
                return p / name
        raise ValueError(f"model directory {p} holds neither best_model.zip nor final_model.zip")
    if p.suffix != ".zip":
        p = p.with_suffix(".zip")
    if not p.exists():
        raise ValueError(f"model must be a saved .zip or a run directory (no file at {p})")
    return p


def _run_dir(model_path: Path) -> Path:
    for d in (model_path.parent, model_path.parent.parent):
        if (d / "config.json").exists():
            return d
    raise ValueError(f"no config.json next to {model_path} or in its parent; was it saved by training.train?")


def saved_config(model_path: str | Path) -> TrainConfig:
    """The :class:`TrainConfig` a saved model (``.zip`` or run directory) was trained with."""
    return TrainConfig.load(_run_dir(resolve_model_path(model_path)) / "config.json")


def load_agent(model_path: str | Path) -> tuple[TrainConfig, BaseAlgorithm, VecNormalize | None]:
    """A saved SB3 agent (``.zip`` or run directory): its config, the model on the CPU and the frozen
    observation statistics saved with it (``None`` if the run did not normalise observations)."""
    path = resolve_model_path(model_path)
    config = saved_config(path)
    model = ALGORITHMS[config.algo].load(path, device="cpu")
    obs_rms = None
    if config.env.normalize_obs:
        vn_path = vecnormalize_path(path)
        if not vn_path.exists():
            raise ValueError(f"the run normalised observations but {vn_path} is missing")
        with vn_path.open("rb") as f:
            obs_rms = pickle.load(f)
        obs_rms.training = False
    return config, model, obs_rms


class AgentPolicy:
    """A saved agent acting on raw env observations (``reset(info)``, ``predict(obs)``).

    Args:
        model_path: the ``.zip`` (or run directory).
        env: the env it will act in (builds the residual's base policy and the hover band).
        base: a residual agent's base policy in place of the one its config names (e.g. the same
            NMPC with a tilt limit, ``bench/tilt_limit.py``); ``None``: the config's.
    """

    def __init__(self, model_path: str | Path, env: gym.Env, base: BasePolicy | None = None) -> None:
        self.model_path = resolve_model_path(model_path)
        self.config, self.model, self.obs_rms = load_agent(self.model_path)
        self.residual = self.config.residual.enabled
        res = self.config.residual
        if base is not None and not self.residual:
            raise ValueError(f"base is only for residual agents; {self.model_path} is a pure {self.config.algo} agent")
        self.base: BasePolicy | None = None
        if self.residual:
            self.base = base if base is not None else make_base_policy(res.base, env)
        self.compose = ResidualObservation(env, res.disturbance, res.time_constant) if self.residual else None
        self.shield = CorrectionShield(env, res.shield_margin) if (self.residual and res.shield_margin > 0) else None
        expected = env.observation_space.shape[0] + (self.compose.extra if self.compose is not None else 0)
        if self.model.observation_space.shape != (expected,):
            raise ValueError(f"model {self.model_path} was trained on {self.config.env.env_id} with observations of "
                             f"shape {self.model.observation_space.shape}; this env needs ({expected},)")
        band = self.config.env.hover_band
        self.action_map = HoverActionMap(env.unwrapped.platform, band) if (band and not self.residual) else None
        self.last_info: dict = {}
        self._first = True

    def reset(self, info: dict | None = None) -> None:
        """Start an episode (resets the residual's base policy)."""
        if self.base is not None:
            self.base.reset(info)
        self._first = True

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        """The env action for one raw observation; returns ``(action, None)``."""
        obs = np.asarray(obs, dtype=np.float32)
        base_action = None
        gain = 1.0 if self.shield is None else self.shield.gain(obs)
        if self.base is not None:
            base_action, _ = self.base.predict(obs)
            obs = self.compose(obs, base_action, first=self._first)
            self._first = False
        x = self.obs_rms.normalize_obs(obs) if self.obs_rms is not None else obs
        action, _ = self.model.predict(x, deterministic=deterministic)
        if base_action is not None:
            self.last_info = {"correction": action, "shield_gain": gain}
            return residual_action(base_action, gain * action, self.config.residual.scale), None
        if self.action_map is not None:
            action = self.action_map(action)
        return np.asarray(action, dtype=np.float32), None


class RandomPolicy:
    """Uniform random actions, reseeded at every reset with ``seed + info["episode_seed"]`` (set by
    :func:`training.evaluate.run_episode`), so an episode's actions do not depend on the episodes
    before it; without an ``episode_seed`` the draws continue."""

    def __init__(self, env: gym.Env, seed: int = 0) -> None:
        self.space = env.action_space
        self._seed = seed
        self.space.seed(seed)

    def reset(self, info: dict | None = None) -> None:
        """Reseed from the episode's seed."""
        if info is not None and "episode_seed" in info:
            self.space.seed(self._seed + int(info["episode_seed"]))

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        return self.space.sample(), None


def check_policy_spec(spec: str) -> None:
    """Raise ``ValueError`` unless ``spec`` names a policy: one of ``NAMED_POLICIES``, or a saved model
    (``.zip`` or run directory) whose run's ``config.json`` is there. Loads nothing."""
    if spec in NAMED_POLICIES:
        return
    path = Path(spec)
    if path.suffix != ".zip" and not path.is_dir():
        raise ValueError(f"policy must be one of {NAMED_POLICIES} or a path to a saved model .zip / run directory "
                         f"(got {spec!r})")
    _run_dir(resolve_model_path(path))


def policy_base(spec: str) -> str | None:
    """The base policy a saved agent acts on: a residual agent's ``residual.base``, an NMPC-parameter agent's
    ``params.base`` (one of ``BASE_POLICIES``); ``None`` for a named policy or an agent that acts alone."""
    if spec in NAMED_POLICIES:
        return None
    config = saved_config(spec)
    if config.residual.enabled:
        return config.residual.base
    if config.params.enabled:
        return config.params.base
    return None


def make_policy(spec: str, env: gym.Env) -> BasePolicy:
    """A policy for ``env`` from a spec (one of ``NAMED_POLICIES`` or a model path)."""
    check_policy_spec(spec)
    if spec == "random":
        return RandomPolicy(env)
    if spec in BASE_POLICIES:
        return make_base_policy(spec, env)
    config = saved_config(spec)
    if config.algo == "lean_ppo":
        from .lean_ppo import LeanAgentPolicy

        return LeanAgentPolicy(spec, env)
    if config.params.enabled:
        from .params import ParamsAgentPolicy

        return ParamsAgentPolicy(spec, env)
    return AgentPolicy(spec, env)
