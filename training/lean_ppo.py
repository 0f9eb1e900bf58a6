"""A lean torch PPO over the batched vector env, so that the learner is not the bottleneck.

stable-baselines3's PPO on the 8-world :class:`~training.envs.BatchVecEnv` runs at ~3.6k env steps/s
including its updates, while the compiled worlds step at millions per second. This module is a
single-file PPO in the manner of cleanrl's ``ppo_continuous_action.py``, shaped for that env:

- many worlds (``env.n_envs``, 1024 by default) stepped by one ``gym.make_vec(...,
  vectorization_mode="vector_entry_point")`` call, short rollouts (``lean_ppo.num_steps``), a few
  large minibatches, small tanh MLPs, ``torch.set_num_threads(cfg.torch_threads)``;
- observations go from the env's array into preallocated torch buffers (``torch.from_numpy``,
  no per-step tensor allocation besides the network's), running normalisation in torch;
- the env's next-step autoreset is used as it is: a step that ends an episode returns its true
  last observation (so a truncated episode bootstraps on it), and the following step (the reset)
  is masked out of the loss;
- an asymmetric critic: with ``lean_ppo.privileged_critic`` the critic's input is the actor's
  observation plus ``info["privileged"]`` (:class:`~uav_perception_env.wrappers.VectorPrivilegedInfo`);
- the actor's observation optionally carries the action history and the model-error estimate, and
  the reward a violation penalty (:func:`make_lean_vec_env`).

The run directory is the one :func:`training.train.train` writes (``config.json``,
``final_model.zip``, ``best_model.zip``, ``eval/evaluations.npz``, ``tb/``), so ``uavpe evaluate``
and ``uavpe benchmark --run`` read it. A model file is a ``torch.save`` archive (a zip) of the
network's tensors, the observation statistics among them, read with ``torch.load(weights_only=True)``
(:class:`LeanAgentPolicy`): unlike the SB3 runs, loading one runs no code from it.

Example::

    from training.config import default_config
    from training.train import train

    cfg = default_config("lean_ppo", "UAVPerception/FollowRandom-v0", total_timesteps=2_000_000, seed=1000,
                         out="runs/lean")
    result = train(cfg)       # dispatches to train_lean_ppo
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

# OpenMP threads that spin at their barriers while another process holds a core make every small op of a
# 1024-row MLP wait for a scheduler quantum: on the shared 2-core machine a (64, 64) forward took 74 ms with
# 2 spinning threads, 1.1 ms with passive ones. Read when OpenMP starts, i.e. only if torch is not loaded yet
# (the ``uavpe`` command sets it before it loads torch).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import torch  # noqa: E402
from gymnasium.vector import VectorEnv
from torch import nn

import uav_perception_env  # noqa: F401  (registers the ids)
from uav_perception_env.wrappers import (
    PRIVILEGED_SIZE,
    VectorActionHistoryObservation,
    VectorPrivilegedInfo,
    VectorViolationPenalty,
)

from .config import TrainConfig
from .curriculum import CurriculumConfig, VectorSurvivalReward, scaled_env_kwargs
from .envs import EVAL_SEED_OFFSET, HoverActionMap, env_spec_kwargs
from .observers import PureRLObservation, VectorDisturbanceObservation

MODEL_FORMAT = "uavpe-lean-ppo-1"
"""The ``format`` entry of a saved model; :func:`load_agent` refuses any other."""


# -- the env ------------------------------------------------------------------------------------------
def make_lean_vec_env(cfg: TrainConfig, num_envs: int, *, evaluation: bool = False,
                      curriculum: CurriculumConfig | None = None, stage: int = 0) -> VectorEnv:
    """The batched env of ``cfg`` with the agent's observation and (training only) the violation penalty.

    With a ``curriculum`` (training only) the env is stage ``stage``'s (:func:`~training.curriculum.scaled_env_kwargs`
    at its difficulty) and its reward :class:`~training.curriculum.VectorSurvivalReward` with the stage's
    violation weight, in place of ``lean_ppo.violation_penalty``.

    Wrappers, inside out: :class:`~uav_perception_env.wrappers.VectorActionHistoryObservation`
    (``lean_ppo.action_history > 0``), :class:`~training.observers.VectorDisturbanceObservation`
    (``lean_ppo.disturbance``), :class:`~uav_perception_env.wrappers.VectorPrivilegedInfo` (always: the
    critic may use it), :class:`~uav_perception_env.wrappers.VectorViolationPenalty` (training with a
    weight > 0). The env receives the agent's actions through the hover band (:func:`env_action`), and
    its history records those env actions.
    """
    lean = cfg.lean_ppo
    env_spec_kwargs(cfg.env.env_id, cfg.env.env_kwargs)  # a known id
    use_curriculum = curriculum is not None and not evaluation
    kwargs = (scaled_env_kwargs(cfg.env.env_id, cfg.env.env_kwargs, curriculum.difficulties[stage],
                                curriculum.obstacle_count_at(stage)) if use_curriculum
              else dict(cfg.env.env_kwargs))
    if cfg.env.max_episode_steps is not None:
        kwargs["max_episode_steps"] = cfg.env.max_episode_steps
    env = gym.make_vec(cfg.env.env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    if lean.action_history > 0:
        env = VectorActionHistoryObservation(env, lean.action_history)
    if lean.disturbance:
        env = VectorDisturbanceObservation(env)
    env = VectorPrivilegedInfo(env)
    if use_curriculum:
        env = VectorSurvivalReward(env, curriculum, curriculum.penalties[stage], curriculum.excess_penalty(stage),
                                   curriculum.proximity_price_at(stage), curriculum.yaw_rate_price(stage),
                                   curriculum.clearance_price(stage), curriculum.fov_price(stage),
                                   curriculum.termination_probability_at(stage))
    elif not evaluation and lean.violation_penalty > 0:
        env = VectorViolationPenalty(env, lean.violation_penalty)
    return env


def action_map(cfg: TrainConfig, env: gym.Env | VectorEnv) -> HoverActionMap | None:
    """The hover band of ``cfg`` on ``env``'s nominal platform (``None``: the agent acts on raw commands)."""
    band = cfg.env.hover_band
    return None if band is None else HoverActionMap(env.unwrapped.platform, band)


def env_action(agent_action: np.ndarray, band: HoverActionMap | None) -> np.ndarray:
    """The env action (float32) of the agent's: clipped to [-1, 1], then through the hover band if any."""
    a = np.clip(agent_action, -1.0, 1.0)
    return (a if band is None else band(a)).astype(np.float32)


# -- the networks -------------------------------------------------------------------------------------
class RunningNorm(nn.Module):
    """Running mean and variance of its inputs (the parallel update of Chan et al.), applied as
    ``clip((x - mean) / sqrt(var + 1e-8), -10, 10)``; the statistics are buffers, saved with the model."""

    def __init__(self, size: int, clip: float = 10.0) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("var", torch.ones(size, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))
        self.clip = clip

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Fold the rows of ``x`` (n, size) into the statistics; an empty batch (every world in its autoreset step,
        as after a fleet that started together truncates together) leaves them as they are."""
        x = x.to(torch.float64)
        n = x.shape[0]
        if n == 0:
            return
        mean, var = x.mean(0), x.var(0, unbiased=False)
        delta, total = mean - self.mean, self.count + n
        self.mean += delta * n / total
        self.var.copy_((self.var * self.count + var * n + delta.square() * self.count * n / total) / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean.float()) / torch.sqrt(self.var.float() + 1e-8)).clamp(-self.clip, self.clip)


def _mlp(inputs: int, widths: tuple[int, ...], outputs: int, out_gain: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    for w in widths:
        layer = nn.Linear(inputs, w)
        nn.init.orthogonal_(layer.weight, math.sqrt(2.0))
        nn.init.zeros_(layer.bias)
        layers += [layer, nn.Tanh()]
        inputs = w
    head = nn.Linear(inputs, outputs)
    nn.init.orthogonal_(head.weight, out_gain)
    nn.init.zeros_(head.bias)
    return nn.Sequential(*layers, head)


@dataclass(frozen=True)
class AgentDims:
    """Sizes of a :class:`LeanAgent`: the actor's observation, the critic's extra inputs, the actions,
    and whether the inputs are normalised by running statistics."""

    obs: int
    privileged: int
    actions: int
    actor_arch: tuple[int, ...] = (64, 64)
    critic_arch: tuple[int, ...] = (128, 128)
    log_std_init: float = -1.0
    normalize: bool = True


class LeanAgent(nn.Module):
    """A Gaussian tanh-MLP actor with a state-independent log std, and a critic on (obs, privileged).

    The actor's mean layer starts at std 0.01 (mean ~0: hover under the band), the critic's at 1.
    """

    def __init__(self, dims: AgentDims) -> None:
        super().__init__()
        self.dims = dims
        self.obs_norm = RunningNorm(dims.obs)
        self.privileged_norm = RunningNorm(max(dims.privileged, 1))
        self.actor = _mlp(dims.obs, dims.actor_arch, dims.actions, 0.01)
        self.critic = _mlp(dims.obs + dims.privileged, dims.critic_arch, 1, 1.0)
        self.log_std = nn.Parameter(torch.full((dims.actions,), float(dims.log_std_init)))

    def inputs(self, obs: torch.Tensor, privileged: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The networks' inputs: the observation (N, obs) and the privileged entries (N, P), normalised if
        ``dims.normalize``; ``None`` for the privileged part of an agent without it."""
        if self.dims.privileged == 0 or privileged is None:
            return (self.obs_norm(obs) if self.dims.normalize else obs), None
        if not self.dims.normalize:
            return obs, privileged
        return self.obs_norm(obs), self.privileged_norm(privileged)

    def value(self, x: torch.Tensor, p: torch.Tensor | None) -> torch.Tensor:
        """V of normalised observations ``x`` (N, obs) and normalised privileged inputs ``p`` (N, P) or ``None``."""
        return self.critic(x if p is None else torch.cat([x, p], dim=1)).squeeze(1)


# -- saving and loading -------------------------------------------------------------------------------
def _dims_list(d: AgentDims) -> list:
    return [d.obs, d.privileged, d.actions, list(d.actor_arch), list(d.critic_arch), d.log_std_init, d.normalize]


def save_agent(agent: LeanAgent, path: Path, optimizer: torch.optim.Optimizer | None = None,
               return_norm: RunningNorm | None = None) -> None:
    """Write ``agent`` (tensors, observation statistics, sizes) to ``path`` (``torch.save``'s zip archive), with
    the optimiser's state and the return normaliser's statistics if given (for :func:`warm_start`)."""
    data = {"format": MODEL_FORMAT, "state_dict": agent.state_dict(), "dims": _dims_list(agent.dims)}
    if optimizer is not None:
        data["optimizer"] = optimizer.state_dict()
    if return_norm is not None:
        data["return_norm"] = return_norm.state_dict()
    torch.save(data, path)


def _read_model(path: str | Path) -> dict:
    data = torch.load(Path(path), map_location="cpu", weights_only=True)
    if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path} is not a lean PPO model (format {MODEL_FORMAT!r})")
    return data


def load_agent(path: str | Path) -> LeanAgent:
    """The :class:`LeanAgent` saved at ``path`` (read with ``weights_only=True``: tensors and numbers only)."""
    data = _read_model(path)
    obs, privileged, actions, actor_arch, critic_arch, log_std, normalize = data["dims"]
    agent = LeanAgent(AgentDims(obs, privileged, actions, tuple(actor_arch), tuple(critic_arch), log_std, normalize))
    agent.load_state_dict(data["state_dict"])
    return agent.eval()


def warm_start(agent: LeanAgent, path: str | Path, optimizer: torch.optim.Optimizer | None = None,
               return_norm: RunningNorm | None = None) -> list[str]:
    """Load the lean PPO model at ``path`` into ``agent`` (weights, log std, observation statistics) and, if the
    file holds them, the optimiser's state into ``optimizer`` and the return statistics into ``return_norm``.

    Raises ``ValueError`` naming both sizes when the saved agent's dims (observation, privileged, action
    entries, architectures, normalisation) differ from ``agent``'s, i.e. from this run's env and config.
    Returns what was loaded: ``"weights"`` and any of ``"optimizer"``, ``"return_norm"``.
    """
    data = _read_model(path)
    names = ("obs", "privileged", "actions", "actor_arch", "critic_arch", "log_std_init", "normalize")
    saved, here = data["dims"], _dims_list(agent.dims)
    for name, a, b in zip(names, saved, here, strict=True):
        if name != "log_std_init" and a != b:
            raise ValueError(f"init_model {path} has {name} {a}; this run's env and config need {b} "
                             f"(saved dims {dict(zip(names, saved, strict=True))})")
    agent.load_state_dict(data["state_dict"])
    loaded = ["weights"]
    if optimizer is not None and "optimizer" in data:
        optimizer.load_state_dict(data["optimizer"])
        loaded.append("optimizer")
    if return_norm is not None and "return_norm" in data:
        return_norm.load_state_dict(data["return_norm"])
        loaded.append("return_norm")
    return loaded


class LeanAgentPolicy:
    """A saved lean PPO agent acting on one env's raw observations (``reset(info)``, ``predict(obs)``).

    Builds the agent's observation as training did (:class:`~training.observers.PureRLObservation`:
    action history, disturbance estimate), applies the saved normalisation and the hover band, and
    acts with the Gaussian's mean.

    Args:
        model_path: a ``.zip`` written by :func:`train_lean_ppo` (its run's ``config.json`` next to it).
        env: the env it acts in.
    """

    def __init__(self, model_path: str | Path, env: gym.Env) -> None:
        from .agents import resolve_model_path, saved_config

        self.model_path = resolve_model_path(model_path)
        self.config = saved_config(self.model_path)
        if self.config.algo != "lean_ppo":
            raise ValueError(f"{self.model_path} was trained with {self.config.algo!r}, not 'lean_ppo'")
        self.agent = load_agent(self.model_path)
        lean = self.config.lean_ppo
        self.compose = PureRLObservation(env, lean.action_history, lean.disturbance)
        expected = env.observation_space.shape[0] + self.compose.extra
        if self.agent.dims.obs != expected:
            raise ValueError(f"model {self.model_path} was trained on {self.config.env.env_id} with observations of "
                             f"{self.agent.dims.obs} entries; this env gives {expected}")
        self.band = action_map(self.config, env)
        self.last_info: dict = {}
        self._first = True

    def reset(self, info: dict | None = None) -> None:
        """Start an episode (the history and the estimate restart)."""
        self._first = True

    @torch.no_grad()
    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        """The env action for one raw observation (the mean action; ``deterministic=False`` samples)."""
        x = torch.from_numpy(self.compose(obs, first=self._first))[None]
        self._first = False
        mean = self.agent.actor(self.agent.inputs(x, None)[0])
        a = (mean if deterministic else mean + self.agent.log_std.exp() * torch.randn_like(mean))[0].numpy()
        action = env_action(a, self.band)
        self.compose.record(action)
        return action, None


# -- training -----------------------------------------------------------------------------------------
@dataclass
class Timings:
    """Wall time [s] spent in each part of the loop."""

    env: float = 0.0
    policy: float = 0.0
    update: float = 0.0
    evaluation: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return {"env": self.env, "policy": self.policy, "update": self.update, "evaluation": self.evaluation}


def evaluate_agent(agent: LeanAgent, env: VectorEnv, band: HoverActionMap | None,
                   seed: int) -> tuple[np.ndarray, np.ndarray]:
    """One deterministic episode in each world of ``env`` (reset with ``seed``): env returns and lengths."""
    n = env.num_envs
    obs, _ = env.reset(seed=seed)
    returns, lengths = np.zeros(n), np.zeros(n, dtype=np.int64)
    running = np.ones(n, dtype=np.bool_)
    with torch.no_grad():
        while running.any():
            mean = agent.actor(agent.inputs(torch.from_numpy(obs), None)[0]).numpy()
            obs, reward, terminated, truncated, _ = env.step(env_action(mean, band))
            returns[running] += reward[running]
            lengths[running] += 1
            running &= ~(terminated | truncated)
    return returns, lengths


class _Buffers:
    """The rollout's preallocated tensors, (T, B, ...): the raw observations and privileged entries (normalised
    in one batch at the update, with the statistics the rollout acted with), the sampled actions, rewards, ends."""

    def __init__(self, t: int, b: int, dims: AgentDims) -> None:
        self.obs = torch.zeros(t, b, dims.obs)
        self.privileged = torch.zeros(t, b, dims.privileged)
        self.actions = torch.zeros(t, b, dims.actions)
        self.rewards = torch.zeros(t, b)
        self.terminated = torch.zeros(t, b)
        self.done = torch.zeros(t, b)
        self.valid = torch.zeros(t, b, dtype=torch.bool)


def gaussian_log_prob(mean: torch.Tensor, log_std: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """log N(actions; mean, diag(exp(log_std))^2), summed over the action entries (N,)."""
    z = (actions - mean) * torch.exp(-log_std)
    return (-0.5 * z.square() - log_std - 0.5 * math.log(2.0 * math.pi)).sum(-1)


def gae(rewards: torch.Tensor, values: torch.Tensor, next_value: torch.Tensor, terminated: torch.Tensor,
        done: torch.Tensor, gamma: float, lam: float) -> torch.Tensor:
    """Generalised advantage estimates (T, B) with next-step autoreset.

    Step t's successor is the observation step t returned (the episode's true last one when it ended),
    whose value is ``values[t + 1]`` (``next_value`` after the last step): a terminated step does not
    bootstrap, a truncated one does, and an ended episode's chain stops there. ``terminated`` and ``done`` may
    be probabilities in [0, 1] (a constraint termination taken in expectation, CaT): the bootstrap and the
    chain are then weighted by ``1 - terminated[t]`` and ``1 - done[t]``.
    """
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    steps = rewards.shape[0]
    for t in reversed(range(steps)):
        nxt = next_value if t == steps - 1 else values[t + 1]
        delta = rewards[t] + gamma * nxt * (1.0 - terminated[t]) - values[t]
        last = delta + gamma * lam * (1.0 - done[t]) * last
        adv[t] = last
    return adv


@dataclass
class LeanResult:
    """What :func:`train_lean_ppo` returns besides the files: the steps and where the time went."""

    timesteps: int
    wall_time: float
    timings: Timings
    evaluations: list[tuple[int, float]]


def train_lean_ppo(cfg: TrainConfig, *, max_seconds: float | None = None,
                   curriculum: CurriculumConfig | None = None) -> LeanResult:
    """Train the lean PPO of ``cfg`` (``cfg.algo == "lean_ppo"``); writes the run directory under ``cfg.out``.

    ``max_seconds`` stops after the first rollout that ends past it (a wall-clock budget; the files are
    written as at the end of a full run). With a ``curriculum`` the training env is rebuilt at each stage's
    first step (stage k's worlds reset with seed ``cfg.seed + k * env.n_envs``) and rewarded as
    :class:`~training.curriculum.VectorSurvivalReward`; it is saved as ``curriculum.json`` in the run directory.
    The logged episode returns are the env's own reward in every case. With ``cfg.init_model`` the run starts from
    that saved lean model (:func:`warm_start`; ``init_model.json`` records what was loaded), and the curriculum's
    ``actor_delay`` env steps train the critic only. ``final_model.zip`` holds the optimiser and return statistics.
    """
    from torch.utils.tensorboard import SummaryWriter
    from tqdm.auto import tqdm

    if cfg.algo != "lean_ppo":
        raise ValueError(f"train_lean_ppo needs algo 'lean_ppo' (got {cfg.algo!r})")
    lean, out = cfg.lean_ppo, Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "eval").mkdir(exist_ok=True)
    cfg.save(out / "config.json")
    if curriculum is not None:
        curriculum.save(out / "curriculum.json")

    # Seeding: torch, numpy; world i of the training env gets seed + i, the evaluation env seed + 10_000 + i.
    # The rollout's actor runs on one thread (a per-op barrier costs more than it gains on 1024 rows), the
    # update's large batches on cfg.torch_threads.
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    n, t_steps = cfg.env.n_envs, lean.num_steps
    stage = 0
    env = make_lean_vec_env(cfg, n, curriculum=curriculum, stage=stage)
    eval_env = make_lean_vec_env(cfg, cfg.eval_episodes, evaluation=True) if cfg.eval_freq > 0 else None
    band = action_map(cfg, env)
    dims = AgentDims(env.single_observation_space.shape[0], PRIVILEGED_SIZE if lean.privileged_critic else 0,
                     env.single_action_space.shape[0], lean.actor_arch, lean.critic_arch, lean.log_std_init,
                     cfg.env.normalize_obs)
    agent = LeanAgent(dims)
    optimizer = torch.optim.Adam(agent.parameters(), lr=lean.learning_rate, eps=1e-5)
    ret_rms = RunningNorm(1)  # reward scaling, as VecNormalize's
    if cfg.init_model is not None:  # fine-tuning: the saved agent's weights and statistics, its optimiser if saved
        loaded = warm_start(agent, cfg.init_model, optimizer, ret_rms)
        for group in optimizer.param_groups:
            group["lr"] = lean.learning_rate
        (out / "init_model.json").write_text(json.dumps({"init_model": str(cfg.init_model), "loaded": loaded}))
    actor_delay = 0 if curriculum is None else curriculum.actor_delay
    buf = _Buffers(t_steps, n, dims)
    writer = SummaryWriter(str(out / "tb" / f"lean_ppo_s{cfg.seed}"))

    obs_np, info = env.reset(seed=cfg.seed)
    obs, priv = torch.from_numpy(obs_np), torch.from_numpy(info["privileged"])
    if cfg.env.normalize_obs and cfg.init_model is None:  # the first rollout acts with the first observations' stats
        agent.obs_norm.update(obs)
        if dims.privileged:
            agent.privileged_norm.update(priv)
    valid = torch.ones(n, dtype=torch.bool)  # False in a world's autoreset step (no transition)
    ret = torch.zeros(n, dtype=torch.float64)
    ep_return, ep_length = np.zeros(n), np.zeros(n, dtype=np.int64)
    finished: list[tuple[float, int]] = []
    timings, evaluations = Timings(), []
    eval_steps, eval_returns, eval_lengths = [], [], []
    best, next_eval = -math.inf, cfg.eval_freq
    total = cfg.planned_timesteps
    updates = total // (t_steps * n)
    bar = tqdm(total=total, unit="step", desc="train lean_ppo", dynamic_ncols=True, disable=not cfg.progress_bar)
    steps, t_start = 0, time.perf_counter()
    for update in range(updates):
        if curriculum is not None and curriculum.stage_at(steps) != stage:
            stage = curriculum.stage_at(steps)
            env.close()
            env = make_lean_vec_env(cfg, n, curriculum=curriculum, stage=stage)
            obs_np, info = env.reset(seed=cfg.seed + stage * n)
            obs, priv = torch.from_numpy(obs_np), torch.from_numpy(info["privileged"])
            valid = torch.ones(n, dtype=torch.bool)
            ret.zero_()
            ep_return[:], ep_length[:] = 0.0, 0
            writer.add_scalar("curriculum/stage", stage, steps)
        if lean.anneal_lr:
            optimizer.param_groups[0]["lr"] = lean.learning_rate * (1.0 - update / updates)
        # -- rollout: the actor only, with frozen normalisation statistics -------------------------
        torch.set_num_threads(1)
        for t in range(t_steps):
            t0 = time.perf_counter()
            buf.obs[t], buf.valid[t] = obs, valid
            if dims.privileged:
                buf.privileged[t] = priv
            with torch.no_grad():
                mean = agent.actor(agent.inputs(obs, None)[0])
                action = mean + agent.log_std.exp() * torch.randn_like(mean)
            buf.actions[t] = action
            a_env = env_action(action.numpy(), band)
            t1 = time.perf_counter()
            obs_np, reward, terminated, truncated, info = env.step(a_env)
            t2 = time.perf_counter()
            if "env_reward" in info:
                raw = info["env_reward"]
            else:
                raw = reward + info["violation_penalty"] if "violation_penalty" in info else reward
            active = valid.numpy()
            ep_return[active] += raw[active]
            ep_length[active] += 1
            done = terminated | truncated
            for b in np.flatnonzero(done):
                finished.append((float(ep_return[b]), int(ep_length[b])))
            ep_return[done], ep_length[done] = 0.0, 0
            r = torch.from_numpy(reward)
            if cfg.env.normalize_reward:
                ret = ret * lean.gamma + r
                ret_rms.update(ret[valid][:, None])
                ret[torch.from_numpy(done)] = 0.0
                r = (r / torch.sqrt(ret_rms.var + 1e-8)).clamp(-10.0, 10.0)
            buf.rewards[t] = r
            if "termination_probability" in info:  # a constraint termination of that weight (CaT, in expectation)
                soft = info["termination_probability"]
                buf.terminated[t] = torch.from_numpy(np.maximum(terminated, soft))
                buf.done[t] = torch.from_numpy(np.maximum(done, soft))
            else:
                buf.terminated[t] = torch.from_numpy(terminated)
                buf.done[t] = torch.from_numpy(done)
            obs, priv = torch.from_numpy(obs_np), torch.from_numpy(info["privileged"])
            valid = ~torch.from_numpy(done)
            timings.policy += t1 - t0 + time.perf_counter() - t2
            timings.env += t2 - t1
        steps += t_steps * n
        # -- update: old log-probabilities, values, GAE in one batch; then the statistics, the epochs --
        t0 = time.perf_counter()
        torch.set_num_threads(cfg.torch_threads)
        flat_obs = buf.obs.reshape(-1, dims.obs)
        flat_priv = buf.privileged.reshape(-1, dims.privileged) if dims.privileged else None
        with torch.no_grad():
            x_all, p_all = agent.inputs(flat_obs, flat_priv)
            old_logp = gaussian_log_prob(agent.actor(x_all), agent.log_std, buf.actions.reshape(-1, dims.actions))
            values = agent.value(x_all, p_all).reshape(t_steps, n)
            next_value = agent.value(*agent.inputs(obs, priv if dims.privileged else None))
        adv = gae(buf.rewards, values, next_value, buf.terminated, buf.done, lean.gamma, lean.gae_lambda)
        keep = buf.valid.reshape(-1)
        b_obs, b_act = x_all[keep], buf.actions.reshape(-1, dims.actions)[keep]
        b_priv = p_all[keep] if p_all is not None else None
        b_logp, b_adv, b_ret = old_logp[keep], adv.reshape(-1)[keep], (adv + values).reshape(-1)[keep]
        if cfg.env.normalize_obs:  # the next rollout acts with these
            agent.obs_norm.update(flat_obs[keep])
            if flat_priv is not None:
                agent.privileged_norm.update(flat_priv[keep])
        size = b_obs.shape[0]
        mb = max(size // lean.num_minibatches, 1)
        stats = {}
        for _ in range(lean.update_epochs):
            order = torch.from_numpy(rng.permutation(size))
            for start in range(0, size - mb + 1, mb):
                idx = order[start:start + mb]
                logp = gaussian_log_prob(agent.actor(b_obs[idx]), agent.log_std, b_act[idx])
                log_ratio = logp - b_logp[idx]
                ratio = log_ratio.exp()
                a = b_adv[idx]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg_loss = torch.max(-a * ratio, -a * ratio.clamp(1 - lean.clip_coef, 1 + lean.clip_coef)).mean()
                value = agent.value(b_obs[idx], None if b_priv is None else b_priv[idx])
                v_loss = 0.5 * (value - b_ret[idx]).square().mean()
                entropy = (agent.log_std + 0.5 * math.log(2.0 * math.pi * math.e)).sum()
                if steps <= actor_delay:  # the critic alone learns this run's reward
                    loss = lean.vf_coef * v_loss
                else:
                    loss = pg_loss + lean.vf_coef * v_loss - lean.ent_coef * entropy
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), lean.max_grad_norm)
                optimizer.step()
                stats = {"policy_loss": pg_loss.detach(), "value_loss": v_loss.detach(), "entropy": entropy.detach(),
                         "approx_kl": ((ratio - 1) - log_ratio).mean().detach()}
        timings.update += time.perf_counter() - t0
        bar.update(t_steps * n)
        # -- logging, evaluation -----------------------------------------------------------------
        for key, value in stats.items():
            writer.add_scalar(f"train/{key}", value.item(), steps)
        writer.add_scalar("train/std", agent.log_std.exp().mean().item(), steps)
        writer.add_scalar("time/steps_per_s", steps / (time.perf_counter() - t_start), steps)
        if finished:
            mean_return, mean_length = np.mean([f[0] for f in finished]), np.mean([f[1] for f in finished])
            writer.add_scalar("rollout/ep_rew_mean", float(mean_return), steps)
            writer.add_scalar("rollout/ep_len_mean", float(mean_length), steps)
            bar.set_postfix(ret=f"{mean_return:.0f}", len=f"{mean_length:.0f}")
            finished.clear()
        last = update == updates - 1 or (max_seconds is not None and time.perf_counter() - t_start > max_seconds)
        if eval_env is not None and (steps >= next_eval or last):
            t0 = time.perf_counter()
            torch.set_num_threads(1)
            rets, lens = evaluate_agent(agent, eval_env, band, cfg.seed + EVAL_SEED_OFFSET)
            timings.evaluation += time.perf_counter() - t0
            next_eval += cfg.eval_freq
            eval_steps.append(steps)
            eval_returns.append(rets)
            eval_lengths.append(lens)
            evaluations.append((steps, float(rets.mean())))
            np.savez(out / "eval" / "evaluations.npz", timesteps=np.array(eval_steps), results=np.array(eval_returns),
                     ep_lengths=np.array(eval_lengths))
            writer.add_scalar("eval/mean_reward", float(rets.mean()), steps)
            writer.add_scalar("eval/mean_ep_length", float(lens.mean()), steps)
            if rets.mean() > best:
                best = float(rets.mean())
                save_agent(agent, out / "best_model.zip")
        if last:
            break
    bar.close()
    wall = time.perf_counter() - t_start
    save_agent(agent, out / "final_model.zip", optimizer, ret_rms)
    writer.close()
    return LeanResult(timesteps=steps, wall_time=wall, timings=timings, evaluations=evaluations)
