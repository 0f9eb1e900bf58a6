"""Every hyperparameter of training, per agent and per env, in one documented place.

A run is one :class:`TrainConfig`: the env (:class:`EnvConfig`), the algorithm's
hyperparameters (:class:`PPOConfig` or :class:`SACConfig`), the residual setting
(:class:`ResidualConfig`) and the bookkeeping (seed, budget, evaluation, output).
:func:`default_config` returns the tuned defaults for an (algo, env, residual) triple;
the CLI and :mod:`training.sweep` start from it and override single fields.

What makes learning work on these envs (see ``docs/training.md``):

- ``hover_band``: the agent's action a in [-1, 1] is mapped to a band around the
  *hover* rotor command, ``a_env = a_hover + hover_band * a``, instead of the env's full
  [16, 110] Hz range. At initialisation a Gaussian policy's mean is ~0, so the vehicle
  starts near hover instead of near 63 Hz with +-47 Hz of exploration noise on each rotor,
  which crashes in well under a second and leaves PPO no signal (peers' reports of no hover
  after 1e6-2e7 steps). 0.3 (+-14 Hz) covers the hover rate under the robustness mismatch
  (up to +13 %) with room for control.
- ``log_std_init``: a small initial exploration noise (std e^-1 ~ 0.37 of the band for PPO).
- Observation normalisation (``VecNormalize``), saved with the model, because the
  observation mixes metres, m/s, rad/s and rotor rates near 65 Hz.
- The env's dense reward terms (``alive``, ``target_distance``, ``target_in_view``,
  ``centering``) shape the task; ``reward_weights`` overrides them per run.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

ALGOS = ("ppo", "sac")
NMPC_BASES: dict[str, tuple[bool, str | None]] = {
    "nmpc": (False, None),
    "nmpc_offset_free": (True, None),
    "nmpc_offset_free_view": (True, "follower_view"),
}
"""The NMPC base policies: name -> (``NMPCConfig.disturbance_observer``, weights preset; ``None``: the
task's thesis preset). ``nmpc`` is the thesis's NMPC; ``nmpc_offset_free_view`` is the offset-free
NMPC with :func:`controllers.weights.follower_view` (follow tasks only)."""
BASE_POLICIES = (*NMPC_BASES, "geometric", "hover")
CORRECTION_SPACES = ("rotor", "collective")


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and value > 0):
        raise ValueError(f"{name} must be > 0 (got {value!r})")


@dataclass
class EnvConfig:
    """Which env to train on and how the agent's actions reach it.

    Attributes:
        env_id: a registered id, e.g. ``"UAVPerception/Follow-v0"``.
        env_kwargs: extra ``gym.make`` kwargs (``platform``, ``realism``, ``reward_weights``, ...).
        hover_band: half-width of the action band around hover, in the env's normalised units
            (``None``: the agent acts on the raw rotor commands). Pure RL only; the residual
            agent's correction has its own ``ResidualConfig.scale``.
        max_episode_steps: shorter episodes than the scenario's duration (``None``: the scenario's).
        n_envs: parallel worlds (numba batch env for pure RL, worker processes for residual RL).
        normalize_obs, normalize_reward: ``VecNormalize`` options.
        constraint_penalty: training-only shaping (batch env, pure RL): subtract
            ``w * (max(0, max|omega| / omega_max - 1) + max(0, |v| / v_max - 1))`` per step, so the
            agent learns the body-rate and speed bounds (section 4.1.3) that the env's reward does
            not price; 0 trains on the env's reward unchanged. Evaluation always uses the env's reward.
    """

    env_id: str = "UAVPerception/Follow-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    hover_band: float | None = 0.3
    max_episode_steps: int | None = None
    n_envs: int = 8
    normalize_obs: bool = True
    normalize_reward: bool = True
    constraint_penalty: float = 0.0

    def __post_init__(self) -> None:
        if not (isinstance(self.constraint_penalty, int | float) and self.constraint_penalty >= 0):
            raise ValueError(f"constraint_penalty must be >= 0 (got {self.constraint_penalty!r})")
        if self.hover_band is not None and not 0 < self.hover_band <= 2:
            raise ValueError(f"hover_band must be in (0, 2] or None (got {self.hover_band!r})")
        if self.max_episode_steps is not None:
            _positive("max_episode_steps", self.max_episode_steps)
        if not (isinstance(self.n_envs, int) and self.n_envs >= 1):
            raise ValueError(f"n_envs must be an integer >= 1 (got {self.n_envs!r})")


@dataclass
class PPOConfig:
    """PPO hyperparameters (SB3 names). Tuned for the 8-world batch env on a 2-core CPU."""

    learning_rate: float = 3e-4
    n_steps: int = 512
    batch_size: int = 256
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -1.0
    net_arch: tuple[int, ...] = (128, 128)

    def __post_init__(self) -> None:
        for name in ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "clip_range"):
            _positive(name, getattr(self, name))

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``stable_baselines3.PPO``."""
        kw = asdict(self)
        policy_kwargs = {"log_std_init": kw.pop("log_std_init"), "net_arch": list(kw.pop("net_arch"))}
        return {**kw, "policy_kwargs": policy_kwargs}


@dataclass
class SACConfig:
    """SAC hyperparameters (SB3 names). ``gradient_steps`` per ``train_freq`` env-steps of all worlds."""

    learning_rate: float = 3e-4
    buffer_size: int = 300_000
    learning_starts: int = 2_000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = 1
    ent_coef: str | float = "auto"
    log_std_init: float = -2.0
    net_arch: tuple[int, ...] = (256, 256)

    def __post_init__(self) -> None:
        for name in ("learning_rate", "buffer_size", "batch_size", "tau", "gamma", "train_freq", "gradient_steps"):
            _positive(name, getattr(self, name))
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0 (got {self.learning_starts!r})")

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``stable_baselines3.SAC``."""
        kw = asdict(self)
        policy_kwargs = {"log_std_init": kw.pop("log_std_init"), "net_arch": list(kw.pop("net_arch"))}
        return {**kw, "policy_kwargs": policy_kwargs}


@dataclass
class ResidualConfig:
    """Residual RL: env action = clip(base action + scale * correction, -1, 1).

    Attributes:
        enabled: train a residual agent on top of ``base``.
        base: the base policy, one of ``BASE_POLICIES`` (``"nmpc"``: controllers.NMPCPolicy;
            ``"nmpc_offset_free"``: the same with ``NMPCConfig.disturbance_observer``;
            ``"nmpc_offset_free_view"``: that with the ``follower_view`` weights, follow tasks only).
        scale: the correction's authority, in normalised rotor-command units. 0.03 is +-1.4 Hz,
            about 2 % of the hover rate (4 % of thrust) per rotor: enough to trim thrust and
            torque biases under the robustness mismatch, small enough that SAC's uniform random
            warm-up corrections do not crash the NMPC. Measured: with uniform random corrections
            at scale 0.1 (+-4.7 Hz) the NMPC crashed or left the arena within 80-160 steps on
            FollowObstaclesRandom-v0 (seeds 0, 1); at 0.03 it flew the whole 300-step check.
            Keep it below the rotor's rate change per control period, 2 * Omega_dot_max * T /
            (Omega_max - Omega_min) = 0.057: a larger correction against a base command that is at its
            rate limit moves the rotor rate further every step. Even below that, the NMPC does not
            tolerate a *persistent* correction: a constant +-0.03 on every rotor (+-4 % thrust) on
            FollowRandom-v0 seeds 0-3 (NMPC distance error 0.7-1.3 m) ended 3 of the 8 episodes early
            and raised the error to 0.8-6.4 m in the others: the follower weights hold altitude only
            through the target distance.
        disturbance: append the :class:`~controllers.disturbance.DisturbanceObserver` estimate (6 entries)
            to the agent's observation: the model mismatch the correction is there to cancel.
        time_constant: that estimate's low-pass time constant [s].
        correction_penalty: training-only reward shaping ``-w mean(c^2)`` on the correction (0: off).
        shield_margin: fade the correction out within this distance above d_min and over the last
            20 % of the body-rate bound (:class:`training.residual.CorrectionShield`), in training
            and evaluation; 0: off.
        violation_penalty: training-only reward shaping ``-w n`` per step, ``n`` the number of obstacle,
            speed and body-rate constraints violated (0: off). The env's obstacle term is graded
            (5 (d_min - d) / d_min: 0.1 at 1 % inside d_min) and smaller than the view reward (0.5), so
            an agent that gains view by flying just inside d_min is paid for it; this makes any
            violation cost as much as the whole step's view reward or more.
        actor_delay: SAC only: env steps during which only the critic learns
            (:class:`training.train.PolicyWarmupSAC`).
        actor_lr_scale: SAC only: the actor's learning rate relative to ``SACConfig.learning_rate``.
        space: ``"rotor"`` (a correction per rotor) or ``"collective"`` (one thrust correction added to
            every rotor), see :mod:`training.residual`.
    """

    enabled: bool = False
    base: str = "nmpc"
    scale: float = 0.03
    disturbance: bool = False
    time_constant: float = 0.25
    correction_penalty: float = 0.0
    violation_penalty: float = 0.0
    shield_margin: float = 0.0
    actor_delay: int = 0
    actor_lr_scale: float = 1.0
    space: str = "rotor"

    def __post_init__(self) -> None:
        if self.base not in BASE_POLICIES:
            raise ValueError(f"residual base must be one of {BASE_POLICIES} (got {self.base!r})")
        if not 0 < self.scale <= 2:
            raise ValueError(f"residual scale must be in (0, 2] (got {self.scale!r})")
        if not (isinstance(self.time_constant, int | float) and self.time_constant > 0):
            raise ValueError(f"residual time_constant must be > 0 s (got {self.time_constant!r})")
        for name in ("correction_penalty", "violation_penalty", "shield_margin"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and value >= 0):
                raise ValueError(f"residual {name} must be >= 0 (got {value!r})")
        if self.space not in CORRECTION_SPACES:
            raise ValueError(f"residual space must be one of {CORRECTION_SPACES} (got {self.space!r})")
        if not (isinstance(self.actor_delay, int) and self.actor_delay >= 0):
            raise ValueError(f"residual actor_delay must be an integer >= 0 (got {self.actor_delay!r})")
        if not (isinstance(self.actor_lr_scale, int | float) and 0 < self.actor_lr_scale <= 1):
            raise ValueError(f"residual actor_lr_scale must be in (0, 1] (got {self.actor_lr_scale!r})")


@dataclass
class TrainConfig:
    """One training run.

    Attributes:
        algo: ``"ppo"`` or ``"sac"``.
        env, ppo, sac, residual: the parts above (only the chosen algo's is used).
        total_timesteps: env steps over all worlds.
        seed: seeds torch, numpy and the envs (world i of the training env gets seed + i,
            the evaluation env seed + 10_000).
        eval_freq: evaluate every this many env steps (all worlds), 0 disables evaluation.
        eval_episodes: episodes per evaluation.
        checkpoint_freq: save a checkpoint every this many env steps, 0 disables.
        out: output directory (model, normalisation, TensorBoard, evaluations, config).
        progress_bar: show a tqdm progress bar.
        torch_threads: ``torch.set_num_threads`` (1 suits small MLPs on a shared CPU).
        device: torch device.
        init_model: a saved model ``.zip`` of the same algorithm and spaces to start from (its
            weights and normalisation statistics, :func:`training.train.init_from_saved`); ``None``
            starts from scratch.
    """

    algo: str = "ppo"
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    residual: ResidualConfig = field(default_factory=ResidualConfig)
    total_timesteps: int = 200_000
    seed: int = 0
    eval_freq: int = 20_000
    eval_episodes: int = 5
    checkpoint_freq: int = 100_000
    out: str = "runs/default"
    progress_bar: bool = True
    torch_threads: int = 1
    device: str = "cpu"
    init_model: str | None = None

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {ALGOS} (got {self.algo!r})")
        _positive("total_timesteps", self.total_timesteps)
        if self.eval_freq < 0 or self.checkpoint_freq < 0:
            raise ValueError(f"eval_freq and checkpoint_freq must be >= 0 (got {self.eval_freq}, "
                             f"{self.checkpoint_freq})")
        _positive("eval_episodes", self.eval_episodes)
        _positive("torch_threads", self.torch_threads)
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0 (got {self.seed!r})")

    @property
    def algo_config(self) -> PPOConfig | SACConfig:
        return self.ppo if self.algo == "ppo" else self.sac

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2, sort_keys=True))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        parts = {"env": EnvConfig, "ppo": PPOConfig, "sac": SACConfig, "residual": ResidualConfig}
        kwargs = {}
        for key, value in data.items():
            if key in parts:
                sub = dict(value)
                if "net_arch" in sub:
                    sub["net_arch"] = tuple(sub["net_arch"])
                kwargs[key] = parts[key](**sub)
            else:
                kwargs[key] = value
        return cls(**kwargs)

    @classmethod
    def load(cls, path: str | Path) -> TrainConfig:
        return cls.from_dict(json.loads(Path(path).read_text()))

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)


# Per-(algo, env) overrides of the defaults above. Keys are dataclass field paths.
# The residual agent runs the NMPC in every env step (~ms), so it uses few worker processes,
# SAC's sample efficiency and frequent, short evaluations.
ENV_OVERRIDES: dict[tuple[str, str], dict[str, Any]] = {
    ("sac", "*"): {"env.n_envs": 4, "sac.gradient_steps": 2},
    # The residual agent's SAC (train.PolicyWarmupSAC, train.init_sac_actor):
    # - warm-up with the policy, not uniform actions: the first 5k steps fly the NMPC with a zero
    #   correction plus small noise (std e^-2 before tanh) while the critic learns;
    # - critic-only burn-in to 15k steps, then the actor at 0.1x the learning rate. Measured without
    #   them (actor updates from step 1, or at the full rate after the warm-up): within 1-5k actor
    #   updates the correction ran to saturation, where the critic has no data, and the episodes ended
    #   in crashes (mean length 130-290 of 533 steps);
    # - the entropy coefficient starts at 0.01 instead of 1, where the bonus outweighs the normalised
    #   reward and the noise grows;
    # - small nets, one gradient step per env step: a (256, 256) SAC update costs 14 ms on one CPU
    #   thread, a (64, 64) one 5 ms, against ~5 ms for the NMPC's env step.
    ("sac", "residual"): {"env.n_envs": 2, "env.hover_band": None, "sac.learning_starts": 5_000,
                          "sac.gradient_steps": 1, "sac.net_arch": (64, 64), "sac.log_std_init": -2.0,
                          "sac.ent_coef": "auto_0.01", "eval_freq": 10_000, "eval_episodes": 3,
                          "residual.disturbance": True, "residual.actor_delay": 15_000,
                          "residual.actor_lr_scale": 0.1},
    ("ppo", "residual"): {"env.n_envs": 2, "env.hover_band": None, "ppo.n_steps": 1024, "eval_freq": 10_000,
                          "eval_episodes": 3},
    ("ppo", "UAVPerception/FollowObstacles-v0"): {"ppo.gamma": 0.995},
    ("ppo", "UAVPerception/FollowObstaclesRandom-v0"): {"ppo.gamma": 0.995},
}


def _set_path(cfg: TrainConfig, path: str, value: Any) -> None:
    obj: Any = cfg
    parts = path.split(".")
    for p in parts[:-1]:
        obj = getattr(obj, p)
    if not hasattr(obj, parts[-1]):
        raise ValueError(f"unknown config field {path!r}")
    setattr(obj, parts[-1], value)


def default_config(algo: str = "ppo", env_id: str = "UAVPerception/Follow-v0", residual: bool = False,
                   base: str = "nmpc", **overrides: Any) -> TrainConfig:
    """The tuned configuration for ``algo`` on ``env_id`` (residual on ``base`` if ``residual``).

    ``overrides`` are field paths with dots replaced by double underscores, e.g.
    ``default_config("sac", total_timesteps=1000, sac__batch_size=64)``.
    """
    cfg = TrainConfig(algo=algo, env=EnvConfig(env_id=env_id), residual=ResidualConfig(enabled=residual, base=base))
    for key in (("*",), (env_id,), ("residual",) if residual else ()):
        if not key:
            continue
        for path, value in ENV_OVERRIDES.get((algo, key[0]), {}).items():
            _set_path(cfg, path, value)
    for key, value in overrides.items():
        _set_path(cfg, key.replace("__", "."), value)
    # Re-validate after the field updates.
    return TrainConfig.from_dict(cfg.to_dict())
