"""Train PPO, SAC or a residual agent from a :class:`~training.config.TrainConfig`.

Reads top to bottom like cleanrl's ``ppo_continuous_action.py``: the config, the seeding
block, ``make_vec_env``, the agent, the callbacks, ``learn``, save. The output directory holds:

========================  ====================================================================
``config.json``           the full :class:`TrainConfig` (enough to rebuild the run)
``final_model.zip``       the agent after ``total_timesteps``
``vecnormalize.pkl``      its observation (and reward) normalisation statistics
``best_model.zip``        the best agent of the periodic evaluations, with
``best_vecnormalize.pkl`` the statistics it was evaluated with
``checkpoints/``          ``model_<steps>_steps.zip`` and ``model_vecnormalize_<steps>_steps.pkl``
``eval/evaluations.npz``  the periodic evaluations (timesteps, results, ep_lengths): learning curves
``tb/``                   TensorBoard logs: SB3's scalars, the env's metrics (``env/...``, ``eval/...``,
                          :mod:`training.monitor`)
========================  ====================================================================
"""

from __future__ import annotations

import pickle
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecNormalize

from .config import TrainConfig
from .envs import make_vec_env
from .monitor import EnvMetricsCallback, MetricsEvalCallback

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}


class TqdmCallback(BaseCallback):
    """A tqdm progress bar over the training steps (SB3's own needs ``rich``)."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total
        self._bar = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self._bar = tqdm(total=self.total, unit="step", desc="train", dynamic_ncols=True)

    def _on_step(self) -> bool:
        self._bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self._bar.close()


class SaveVecNormalizeCallback(BaseCallback):
    """Saves the training ``VecNormalize`` statistics next to the new best model."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = path

    def _on_step(self) -> bool:
        venv = self.model.get_vec_normalize_env()
        if venv is not None:
            venv.save(str(self.path))
        return True


@dataclass
class TrainResult:
    """Paths and numbers of a finished run."""

    out: Path
    final_model: Path
    vecnormalize: Path | None
    best_model: Path | None
    wall_time: float
    timesteps: int


class PolicyWarmupSAC(SAC):
    """SAC for a residual agent: policy warm-up, a critic-only burn-in, a slower actor.

    - Warm-up steps (before ``learning_starts``) act with the initial policy, not uniformly: a zero
      correction with small noise (:func:`init_sac_actor`), so the replay buffer fills with the base
      policy's flight; uniform corrections would crash it.
    - For the first ``actor_delay`` env steps only the critic learns (the actor's learning rate is
      0), so the actor first follows a critic that has seen some data.
    - The actor then learns at ``actor_lr_scale`` times the learning rate: the critic only knows
      corrections near the ones flown, and a fast actor runs past them.

    The saved model is a plain SAC model (``SAC.load`` reads it).
    """

    def __init__(self, *args, actor_delay: int = 0, actor_lr_scale: float = 1.0, **kwargs) -> None:
        self.actor_delay, self.actor_lr_scale = int(actor_delay), float(actor_lr_scale)
        super().__init__(*args, **kwargs)

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        return super()._sample_action(0, action_noise, n_envs)

    def _update_learning_rate(self, optimizers) -> None:
        super()._update_learning_rate(optimizers)
        scale = 0.0 if self.num_timesteps < self.actor_delay else self.actor_lr_scale
        for group in self.actor.optimizer.param_groups:
            group["lr"] *= scale


def init_sac_actor(model: SAC, log_std_init: float, zero_mean: bool) -> None:
    """Start SAC's Gaussian at std ``exp(log_std_init)`` everywhere (and at mean 0 if ``zero_mean``).

    SB3's SAC ignores ``log_std_init`` unless gSDE is on: its log-std is a linear layer of the
    features, randomly initialised, so the first policy explores with std ~ 1 before tanh, which
    in a residual agent is a +-0.76 correction on every rotor. Zeroing that layer's weights and
    setting its bias gives the intended noise; zeroing the mean layer makes a residual agent start
    at exactly the base policy (a zero correction), the usual residual-RL initialisation.
    """
    actor = model.policy.actor
    with torch.no_grad():
        actor.log_std.weight.zero_()
        actor.log_std.bias.fill_(log_std_init)
        if zero_mean:
            actor.mu.weight.zero_()
            actor.mu.bias.zero_()


def vecnormalize_path(model_path: Path) -> Path:
    """The normalisation statistics saved with ``model_path`` (best, checkpoint or final model)."""
    name = model_path.stem
    if name == "best_model":
        return model_path.parent / "best_vecnormalize.pkl"
    match = re.fullmatch(r"(.*)_(\d+)_steps", name)
    if match:
        return model_path.parent / f"{match.group(1)}_vecnormalize_{match.group(2)}_steps.pkl"
    return model_path.parent / "vecnormalize.pkl"


def init_from_saved(model: BaseAlgorithm, venv, path: str | Path) -> None:
    """Start ``model`` from a saved agent of the same algorithm: its network weights, SAC's entropy
    coefficient, and the normalisation statistics saved with it (fine-tuning, e.g. with new shaping).

    The optimiser states and the replay buffer start fresh; for a residual SAC the warm-up and
    the critic-only burn-in (:class:`PolicyWarmupSAC`) then let the critic learn the new reward
    under the loaded policy before the actor moves.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"init_model must be a saved model .zip (no file at {path})")
    saved = type(model).load(path, device=model.device)
    for name in ("observation_space", "action_space"):
        if getattr(saved, name).shape != getattr(model, name).shape:
            raise ValueError(f"init_model {path} has {name} of shape {getattr(saved, name).shape}; this run needs "
                             f"{getattr(model, name).shape}")
    model.policy.load_state_dict(saved.policy.state_dict())
    if isinstance(model, SAC) and model.ent_coef_optimizer is not None and saved.ent_coef_optimizer is not None:
        with torch.no_grad():
            model.log_ent_coef.copy_(saved.log_ent_coef)
    if isinstance(venv, VecNormalize):
        vn_path = vecnormalize_path(path)
        if not vn_path.exists():
            raise ValueError(f"this run normalises observations but {vn_path} (saved with {path.name}) is missing")
        with vn_path.open("rb") as f:
            stats = pickle.load(f)
        venv.obs_rms, venv.ret_rms = stats.obs_rms, stats.ret_rms


def build_agent(cfg: TrainConfig, venv) -> BaseAlgorithm:
    """The SB3 agent for ``cfg`` on ``venv``, seeded, logging to ``<out>/tb``."""
    kwargs = cfg.algo_config.sb3_kwargs()
    cls = ALGORITHMS[cfg.algo]
    if cfg.algo == "sac" and (cfg.residual.enabled or cfg.params.enabled):
        cls = PolicyWarmupSAC
        warm = cfg.params if cfg.params.enabled else cfg.residual
        kwargs.update(actor_delay=warm.actor_delay, actor_lr_scale=warm.actor_lr_scale)
    model = cls("MlpPolicy", venv, seed=cfg.seed, device=cfg.device, verbose=0,
                tensorboard_log=str(Path(cfg.out) / "tb"), **kwargs)
    if cfg.init_model is not None:
        init_from_saved(model, venv, cfg.init_model)
    elif isinstance(model, SAC):
        init_sac_actor(model, cfg.sac.log_std_init, zero_mean=cfg.residual.enabled or cfg.params.enabled)
    return model


def train(cfg: TrainConfig) -> TrainResult:
    """Run one training job; see the module docstring for what it writes under ``cfg.out``.

    ``algo="lean_ppo"`` runs :func:`training.lean_ppo.train_lean_ppo` (the same files, its own model format).
    """
    if cfg.algo == "lean_ppo":
        from .lean_ppo import train_lean_ppo

        lean = train_lean_ppo(cfg)
        out = Path(cfg.out)
        best = out / "best_model.zip"
        return TrainResult(out=out, final_model=out / "final_model.zip", vecnormalize=None,
                           best_model=best if best.exists() else None, wall_time=lean.wall_time,
                           timesteps=lean.timesteps)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    cfg.save(out / "config.json")

    # Seeding: python, numpy, torch; the envs get seed + i (training) and seed + 10_000 (evaluation).
    torch.set_num_threads(cfg.torch_threads)
    set_random_seed(cfg.seed)

    venv = make_vec_env(cfg)
    model = build_agent(cfg, venv)

    # The callbacks count vector-env steps; an NMPC-parameter agent's is params.hold env steps per world.
    n_envs = venv.num_envs * cfg.env_steps_per_transition
    callbacks: list[BaseCallback] = [EnvMetricsCallback()]
    eval_env = None
    if cfg.eval_freq > 0:
        eval_env = make_vec_env(cfg, evaluation=True)
        on_best = SaveVecNormalizeCallback(out / "best_vecnormalize.pkl") if isinstance(venv, VecNormalize) else None
        callbacks.append(MetricsEvalCallback(eval_env, n_eval_episodes=cfg.eval_episodes,
                                             eval_freq=max(cfg.eval_freq // n_envs, 1), log_path=str(out / "eval"),
                                             best_model_save_path=str(out), deterministic=True,
                                             callback_on_new_best=on_best, verbose=0))
    if cfg.checkpoint_freq > 0:
        callbacks.append(CheckpointCallback(max(cfg.checkpoint_freq // n_envs, 1), str(out / "checkpoints"),
                                            name_prefix="model", save_vecnormalize=True))
    if cfg.progress_bar:
        callbacks.append(TqdmCallback(cfg.planned_timesteps // cfg.env_steps_per_transition))

    t0 = time.perf_counter()
    kind = "_residual" if cfg.residual.enabled else "_params" if cfg.params.enabled else ""
    model.learn(total_timesteps=-(-cfg.total_timesteps // cfg.env_steps_per_transition),
                callback=CallbackList(callbacks), tb_log_name=f"{cfg.algo}{kind}_s{cfg.seed}")
    wall = time.perf_counter() - t0

    model.save(out / "final_model.zip")
    vecnorm_path = None
    if isinstance(venv, VecNormalize):
        vecnorm_path = out / "vecnormalize.pkl"
        venv.save(str(vecnorm_path))
    venv.close()
    if eval_env is not None:
        eval_env.close()
    best = out / "best_model.zip"
    return TrainResult(out=out, final_model=out / "final_model.zip", vecnormalize=vecnorm_path,
                       best_model=best if best.exists() else None, wall_time=wall,
                       timesteps=int(model.num_timesteps) * cfg.env_steps_per_transition)


def evaluations_path(run_dir: str | Path, what: str = "run_dir") -> Path:
    """``<run>/eval/evaluations.npz``, or a ``ValueError`` saying why it is not there."""
    run = Path(run_dir)
    if not run.is_dir():
        raise ValueError(f"{what} must be a training run directory (no directory at {run})")
    path = run / "eval" / "evaluations.npz"
    if not path.is_file():
        raise ValueError(f"{what} has no periodic evaluations (no {path}); train it with eval_freq > 0")
    return path


def learning_curve(run_dir: str | Path) -> dict[str, np.ndarray]:
    """Timesteps and the mean/std evaluation return from ``<run>/eval/evaluations.npz``."""
    data = np.load(evaluations_path(run_dir))
    results = data["results"]
    return {"timesteps": data["timesteps"], "mean": results.mean(axis=1), "std": results.std(axis=1)}
