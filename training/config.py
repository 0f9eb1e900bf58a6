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
import difflib
import json
import math
import types
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Union, get_args, get_origin, get_type_hints

from uav_perception_env.errors import ConfigError

ALGOS = ("ppo", "sac", "lean_ppo")
NMPC_BASES: dict[str, tuple[bool, str | None]] = {
    "nmpc": (False, None),
    "nmpc_offset_free": (True, None),
    "nmpc_offset_free_view": (True, "follower_view"),
    "nmpc_schedule": (True, "follower_view"),
}
"""The NMPC base policies: name -> (``NMPCConfig.disturbance_observer``, weights preset; ``None``: the
task's thesis preset). ``nmpc`` is the thesis's NMPC; ``nmpc_offset_free_view`` is the offset-free
NMPC with :func:`controllers.weights.follower_view` (follow tasks only); ``nmpc_schedule`` is that NMPC
with the phase schedule searched on the env it runs on (:func:`controllers.schedule.searched_schedule`,
``NAMED_SCHEDULES``; an env without a searched schedule is refused)."""
BASE_POLICIES = (*NMPC_BASES, "geometric", "hover")
PARAMS_BASES: dict[str, str] = {"nmpc_offset_free_view": "nmpc_schedule"}
"""The bases of an NMPC-parameter agent (:mod:`training.params`): base NMPC -> the scheduled policy of
``NMPC_BASES`` whose schedule is its action 0 (the search's solution on that base)."""
PARAMS_REWARDS = ("env", "goal", "paired")
"""What an NMPC-parameter agent maximises (``ParamsConfig.reward``)."""
PARAMS_ACTIONS = ("all", "offset", "offset_distance")
"""Which entries of the searched schedule an NMPC-parameter agent moves (``ParamsConfig.action``; the entries
of each, :data:`training.params.ACTION_ENTRIES`)."""
CORRECTION_SPACES = ("rotor", "collective")


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and value > 0):
        raise ConfigError(f"{name} must be > 0 (got {value!r})")


# -- typed fields ----------------------------------------------------------------------------
# Every config field is checked against its annotation when the dataclass is built (so a config
# from Python, from config.json and from the command line is validated the same way), and the
# command line's strings are parsed by the same annotations (:func:`parse_field`).

CHOICES: dict[str, tuple[str, ...]] = {}
"""Field path -> its allowed values, for the string fields that name one of a set (filled below)."""


def _conform(value: Any, tp: Any) -> Any:
    """``value`` as the annotation ``tp`` (an int where a float is asked becomes a float, a list where a
    tuple is asked a tuple); raises ``TypeError`` where it is not one."""
    if get_origin(tp) in (Union, types.UnionType):
        for arm in get_args(tp):
            try:
                return _conform(value, arm)
            except TypeError:
                continue
        raise TypeError
    if tp is Any or (isinstance(tp, type) and dataclasses.is_dataclass(tp) and isinstance(value, tp)):
        return value
    if tp is type(None) and value is None:
        return None
    if tp is bool and isinstance(value, bool):
        return value
    if not isinstance(value, bool):
        if tp is int and isinstance(value, int):
            return value
        if tp is int and isinstance(value, float) and value.is_integer():
            return int(value)
        if tp is float and isinstance(value, int | float) and math.isfinite(value):
            return float(value)
    if tp is str and isinstance(value, str):
        return value
    if get_origin(tp) is tuple and isinstance(value, list | tuple):
        item = get_args(tp)[0]
        return tuple(_conform(v, item) for v in value)
    if get_origin(tp) is dict and isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return dict(value)
    raise TypeError


def _describe(tp: Any) -> str:
    """What an annotation accepts, in command-line words."""
    if get_origin(tp) in (Union, types.UnionType):
        return " or ".join(_describe(arm) for arm in get_args(tp))
    if get_origin(tp) is tuple:
        return f"a list of {_describe(get_args(tp)[0]).split(' ', 1)[1]}s such as [64, 64]"
    if get_origin(tp) is dict:
        return 'a JSON object such as {"max_obstacles": 4}'
    return {bool: "a bool (true or false)", int: "an integer", float: "a number", str: "a string",
            type(None): "null"}.get(tp, getattr(tp, "__name__", str(tp)))


def _validate_fields(obj: Any) -> None:
    """Check (and conform) every field of a config dataclass against its annotation and ``CHOICES``."""
    hints = get_type_hints(type(obj))
    prefix = f"{obj.SECTION}." if obj.SECTION else ""
    for f in dataclasses.fields(obj):
        path, value = prefix + f.name, getattr(obj, f.name)
        try:
            conformed = _conform(value, hints[f.name])
        except TypeError:
            raise ConfigError(f"{path} must be {_describe(hints[f.name])} (got {value!r})") from None
        if path in CHOICES and conformed not in CHOICES[path]:
            raise ConfigError(f"{path} must be one of {CHOICES[path]} (got {value!r})")
        object.__setattr__(obj, f.name, conformed)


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
        n_envs: parallel worlds (numba batch env for pure RL; for residual RL worlds whose NMPC bases
            decide in one batch, ``ResidualConfig.batch_base``, or worker processes).
        normalize_obs, normalize_reward: ``VecNormalize`` options.
        constraint_penalty: training-only shaping (batch env, pure RL): subtract
            ``w * (max(0, max|omega| / omega_max - 1) + max(0, |v| / v_max - 1))`` per step, so the
            agent learns the body-rate and speed bounds (section 4.1.3) that the env's reward does
            not price; 0 trains on the env's reward unchanged. Evaluation always uses the env's reward.
    """

    SECTION: ClassVar[str] = "env"

    env_id: str = "UAVPerception/Follow-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    hover_band: float | None = 0.3
    max_episode_steps: int | None = None
    n_envs: int = 8
    normalize_obs: bool = True
    normalize_reward: bool = True
    constraint_penalty: float = 0.0

    def __post_init__(self) -> None:
        _validate_fields(self)
        if self.constraint_penalty < 0:
            raise ConfigError(f"env.constraint_penalty must be >= 0 (got {self.constraint_penalty!r})")
        if self.hover_band is not None and not 0 < self.hover_band <= 2:
            raise ConfigError(f"env.hover_band must be in (0, 2] or null (got {self.hover_band!r})")
        if self.max_episode_steps is not None:
            _positive("env.max_episode_steps", self.max_episode_steps)
        if self.n_envs < 1:
            raise ConfigError(f"env.n_envs must be an integer >= 1 (got {self.n_envs!r})")


class _SB3Config:
    """What PPO's and SAC's hyperparameters share: SB3 keyword arguments, the policy's in ``policy_kwargs``."""

    SECTION: ClassVar[str]

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for the ``stable_baselines3`` algorithm."""
        kw = asdict(self)
        policy_kwargs = {"log_std_init": kw.pop("log_std_init"), "net_arch": list(kw.pop("net_arch"))}
        return {**kw, "policy_kwargs": policy_kwargs}


@dataclass
class PPOConfig(_SB3Config):
    """PPO hyperparameters (SB3 names). Tuned for the 8-world batch env on a 2-core CPU."""

    SECTION: ClassVar[str] = "ppo"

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
        _validate_fields(self)
        for name in ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "clip_range"):
            _positive(f"ppo.{name}", getattr(self, name))


@dataclass
class SACConfig(_SB3Config):
    """SAC hyperparameters (SB3 names). ``gradient_steps`` per ``train_freq`` env-steps of all worlds.

    ``ent_coef``: a number > 0 (fixed), ``"auto"`` (learned, from 1) or ``"auto_<v>"`` (learned, from v).
    """

    SECTION: ClassVar[str] = "sac"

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
        _validate_fields(self)
        for name in ("learning_rate", "buffer_size", "batch_size", "tau", "gamma", "train_freq", "gradient_steps"):
            _positive(f"sac.{name}", getattr(self, name))
        if self.learning_starts < 0:
            raise ConfigError(f"sac.learning_starts must be >= 0 (got {self.learning_starts!r})")
        if not _valid_ent_coef(self.ent_coef):
            raise ConfigError(f"sac.ent_coef must be a number > 0, 'auto' or 'auto_<number > 0>' "
                              f"(got {self.ent_coef!r})")


def _valid_ent_coef(value: str | float) -> bool:
    if isinstance(value, float):
        return value > 0
    if value == "auto":
        return True
    head, _, tail = value.partition("_")
    try:
        return head == "auto" and float(tail) > 0
    except ValueError:
        return False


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
        batch_base: with an NMPC base and ``env.n_envs > 1``, run the worlds in this process and their
            NMPCs in one :class:`controllers.BatchNMPCPolicy` call per step over ``base_threads`` threads
            (:class:`training.envs.BatchedBaseVecEnv`, the same transitions); false: one worker
            process per world (``SubprocVecEnv``).
        base_threads: that batch's threads (``None``: one per CPU, at most one per world).
    """

    SECTION: ClassVar[str] = "residual"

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
    batch_base: bool = True
    base_threads: int | None = None

    def __post_init__(self) -> None:
        _validate_fields(self)
        if not 0 < self.scale <= 2:
            raise ConfigError(f"residual.scale must be in (0, 2] (got {self.scale!r})")
        if self.time_constant <= 0:
            raise ConfigError(f"residual.time_constant must be > 0 s (got {self.time_constant!r})")
        for name in ("correction_penalty", "violation_penalty", "shield_margin"):
            value = getattr(self, name)
            if value < 0:
                raise ConfigError(f"residual.{name} must be >= 0 (got {value!r})")
        if self.actor_delay < 0:
            raise ConfigError(f"residual.actor_delay must be an integer >= 0 (got {self.actor_delay!r})")
        if not 0 < self.actor_lr_scale <= 1:
            raise ConfigError(f"residual.actor_lr_scale must be in (0, 1] (got {self.actor_lr_scale!r})")
        if self.base_threads is not None and self.base_threads < 1:
            raise ConfigError(f"residual.base_threads must be an integer >= 1 or null (got {self.base_threads!r})")


@dataclass
class ParamsConfig:
    """An agent whose action is the NMPC's parameter vector, held ``hold`` control steps (:mod:`training.params`).

    Attributes:
        enabled: train an NMPC-parameter agent (SAC only; not with ``residual.enabled``).
        base: the base NMPC, one of ``PARAMS_BASES``; action 0 is its searched phase schedule.
        hold: M, control steps each action is held (the agent decides every M x 0.015 s), >= 1.
        log_scale_bound: the action's log-factors on the searched weights lie in [-b, b], b in (0, 3]
            (1: factors e^-1 to e^1, 0.37x to 2.7x).
        offset_bound: the desired-distance offset on the searched one lies in [-b, b] m, b in (0, 2].
        actor_delay: agent steps (all worlds) during which only the critic learns (the critic's warm-up,
            :class:`training.train.PolicyWarmupSAC`), >= 0.
        actor_lr_scale: the actor's learning rate relative to ``SACConfig.learning_rate``, in (0, 1].
        threads: the NMPC batch's threads (``None``: one per CPU, at most one per world).
        violation_penalty: training-only shaping ``-w n`` per control step, ``n`` the obstacle, speed and
            body-rate constraints violated (the benchmark's definition, as ``residual.violation_penalty``:
            the env's reward prices none but obstacle proximity), >= 0; 0 keeps the env's reward.
        reward: what the agent maximises, one of ``PARAMS_REWARDS``: ``"env"``, the env's own reward; ``"goal"``,
            the per-step form of the search's J (:data:`controllers.schedule.SEARCH_PRICES`: distance error, target
            out of view, violated step, early end), the metrics of issue 13's goal; ``"paired"``, the goal reward
            minus that of a shadow world flying the base schedule (action 0) on the same scenario in lockstep
            (:class:`training.params.ParamsVecEnv`): 0 for matching the base, the scenario's own spread removed.
        violation_price: the ``"goal"`` and ``"paired"`` rewards' price of a control step with an obstacle, speed or
            body-rate bound violated, >= 0 (``None``: J's, ``SEARCH_PRICES["violation"]`` = 50: one violated step then
            outweighs a 0.1 m lower distance error over a whole 533-step episode, the noise that drowns the paired
            signal of a better offset, ``docs/training.md``).
        action: which of the schedule's entries the agent moves, one of ``PARAMS_ACTIONS``: ``"all"`` (the three
            log-factors and the offset), ``"offset"`` (the desired-distance offset alone), ``"offset_distance"``
            (the distance weight's log-factor and the offset); the others stay at the searched schedule.
    """

    SECTION: ClassVar[str] = "params"

    enabled: bool = False
    base: str = "nmpc_offset_free_view"
    hold: int = 10
    log_scale_bound: float = 1.0
    offset_bound: float = 0.5
    actor_delay: int = 0
    actor_lr_scale: float = 1.0
    threads: int | None = None
    violation_penalty: float = 0.0
    reward: str = "env"
    violation_price: float | None = None
    action: str = "all"

    def __post_init__(self) -> None:
        _validate_fields(self)
        if self.violation_penalty < 0:
            raise ConfigError(f"params.violation_penalty must be >= 0 (got {self.violation_penalty!r})")
        if self.violation_price is not None and not (math.isfinite(self.violation_price) and self.violation_price >= 0):
            raise ConfigError("params.violation_price must be a finite number >= 0 or null "
                              f"(got {self.violation_price!r})")
        if self.hold < 1:
            raise ConfigError(f"params.hold must be an integer >= 1 control steps (got {self.hold!r})")
        if not 0 < self.log_scale_bound <= 3:
            raise ConfigError(f"params.log_scale_bound must be in (0, 3] (got {self.log_scale_bound!r})")
        if not 0 < self.offset_bound <= 2:
            raise ConfigError(f"params.offset_bound must be in (0, 2] m (got {self.offset_bound!r})")
        if self.actor_delay < 0:
            raise ConfigError(f"params.actor_delay must be an integer >= 0 (got {self.actor_delay!r})")
        if not 0 < self.actor_lr_scale <= 1:
            raise ConfigError(f"params.actor_lr_scale must be in (0, 1] (got {self.actor_lr_scale!r})")
        if self.threads is not None and self.threads < 1:
            raise ConfigError(f"params.threads must be an integer >= 1 or null (got {self.threads!r})")


@dataclass
class LeanPPOConfig:
    """The lean torch PPO over the batched vector env (:mod:`training.lean_ppo`), and what its agent sees.

    PPO over many worlds with short rollouts, large minibatches and small tanh networks, so that the
    learner keeps up with the batched env (``bench/rl_throughput.py``). The four last fields are the
    pure-RL-under-mismatch ingredients (issue 14), applied as env wrappers
    (:mod:`uav_perception_env.wrappers`, :mod:`training.observers`).

    Attributes:
        learning_rate: Adam's step size (annealed linearly to 0 if ``anneal_lr``).
        num_steps: steps per world per rollout (the rollout is ``num_steps x env.n_envs`` env steps).
        num_minibatches: minibatches per epoch.
        update_epochs: passes over each rollout.
        gamma, gae_lambda: discount and GAE's lambda.
        clip_coef: PPO's ratio clip.
        ent_coef, vf_coef: entropy and value-loss weights.
        max_grad_norm: global gradient-norm clip.
        log_std_init: the Gaussian's initial log std (state-independent, learned).
        actor_arch, critic_arch: hidden widths of the tanh MLPs.
        anneal_lr: decay the learning rate linearly to 0 over the run.
        action_history: H, the last H env actions appended to the actor's (and critic's) observation
            (:class:`~uav_perception_env.wrappers.VectorActionHistoryObservation`); 0: none.
        disturbance: append the model-error estimate (:class:`~training.observers.VectorDisturbanceObservation`).
        privileged_critic: the critic also sees ``info["privileged"]`` (plant factors, wind, true target and
            own state, :data:`~uav_perception_env.wrappers.PRIVILEGED_FIELDS`); the actor never does.
        violation_penalty: training-only ``-w n`` per step, n the body-rate and speed bounds violated
            (:class:`~uav_perception_env.wrappers.VectorViolationPenalty`); 0: off.
    """

    SECTION: ClassVar[str] = "lean_ppo"

    learning_rate: float = 5e-4
    num_steps: int = 32
    num_minibatches: int = 4
    update_epochs: int = 3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_coef: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -1.0
    actor_arch: tuple[int, ...] = (64, 64)
    critic_arch: tuple[int, ...] = (64, 64)
    anneal_lr: bool = False
    action_history: int = 16
    disturbance: bool = True
    privileged_critic: bool = True
    violation_penalty: float = 0.5

    def __post_init__(self) -> None:
        _validate_fields(self)
        for name in ("learning_rate", "num_steps", "num_minibatches", "update_epochs", "gamma", "clip_coef",
                     "max_grad_norm"):
            _positive(f"lean_ppo.{name}", getattr(self, name))
        if not 0 <= self.gae_lambda <= 1:
            raise ConfigError(f"lean_ppo.gae_lambda must be in [0, 1] (got {self.gae_lambda!r})")
        for name in ("ent_coef", "vf_coef", "action_history", "violation_penalty"):
            if getattr(self, name) < 0:
                raise ConfigError(f"lean_ppo.{name} must be >= 0 (got {getattr(self, name)!r})")
        for name in ("actor_arch", "critic_arch"):
            if not getattr(self, name) or min(getattr(self, name)) < 1:
                raise ConfigError(f"lean_ppo.{name} must be a non-empty list of widths >= 1 "
                                  f"(got {getattr(self, name)!r})")


@dataclass
class TrainConfig:
    """One training run.

    Attributes:
        algo: ``"ppo"``, ``"sac"`` (stable-baselines3) or ``"lean_ppo"`` (:mod:`training.lean_ppo`).
        env, ppo, sac, residual, lean_ppo, params: the parts above (only the chosen algo's is used).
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
    lean_ppo: LeanPPOConfig = field(default_factory=LeanPPOConfig)
    params: ParamsConfig = field(default_factory=ParamsConfig)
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

    SECTION: ClassVar[str] = ""

    def __post_init__(self) -> None:
        _validate_fields(self)
        _positive("total_timesteps", self.total_timesteps)
        for name in ("eval_freq", "checkpoint_freq", "seed"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be an integer >= 0 (got {getattr(self, name)!r})")
        _positive("eval_episodes", self.eval_episodes)
        _positive("torch_threads", self.torch_threads)
        if self.algo == "lean_ppo" and self.residual.enabled:
            raise ConfigError("algo 'lean_ppo' trains pure RL only; residual agents train with 'ppo' or 'sac'")
        if self.params.enabled and (self.algo != "sac" or self.residual.enabled):
            raise ConfigError(f"params.enabled trains SAC on the NMPC's parameters: algo must be 'sac' (got "
                              f"{self.algo!r}) and residual.enabled false (got {self.residual.enabled!r})")
        if self.total_timesteps < self.rollout_steps:
            raise ConfigError(
                f"total_timesteps must be at least one rollout of {self.rollout_steps} env steps "
                + f"({self._rollout_field} {self.rollout_steps // self.env.n_envs} x env.n_envs {self.env.n_envs})"
                + f" (got {self.total_timesteps}); raise it or lower those")

    @property
    def algo_config(self) -> PPOConfig | SACConfig | LeanPPOConfig:
        return getattr(self, self.algo)

    @property
    def rollout_steps(self) -> int:
        """Env steps (all worlds) between two of the algorithm's stops: PPO collects ``n_steps`` per
        world before an update, SAC ``train_freq`` steps per world (agent steps of ``params.hold`` env
        steps each for an NMPC-parameter agent), lean PPO ``num_steps``."""
        return (getattr(self.algo_config, self._rollout_field.partition(".")[2]) * self.env.n_envs
                * self.env_steps_per_transition)

    @property
    def env_steps_per_transition(self) -> int:
        """Env steps per world behind one agent transition: ``params.hold`` for an NMPC-parameter agent, else 1."""
        return self.params.hold if self.params.enabled else 1

    @property
    def _rollout_field(self) -> str:
        return {"ppo": "ppo.n_steps", "sac": "sac.train_freq", "lean_ppo": "lean_ppo.num_steps"}[self.algo]

    @property
    def planned_timesteps(self) -> int:
        """The env steps ``learn`` will take: ``total_timesteps`` rounded up to whole rollouts."""
        return -(-self.total_timesteps // self.rollout_steps) * self.rollout_steps

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2, sort_keys=True))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """The config of a :meth:`to_dict` (e.g. a run's ``config.json``), validated as any other."""
        kwargs = {}
        for key, value in data.items():
            if key in SECTIONS:
                if not isinstance(value, dict):
                    raise ConfigError(f"{key} must be a JSON object of its fields (got {value!r})")
                for name in value:
                    if f"{key}.{name}" not in FIELDS:
                        raise _unknown_field(f"{key}.{name}")
                kwargs[key] = SECTIONS[key](**value)
            elif key in FIELDS:
                kwargs[key] = value
            else:
                raise _unknown_field(key)
        return cls(**kwargs)

    @classmethod
    def load(cls, path: str | Path) -> TrainConfig:
        return cls.from_dict(json.loads(Path(path).read_text()))

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)


SECTIONS: dict[str, type] = {"env": EnvConfig, "ppo": PPOConfig, "sac": SACConfig, "residual": ResidualConfig,
                             "lean_ppo": LeanPPOConfig, "params": ParamsConfig}
"""The parts of a :class:`TrainConfig`, by field name."""


def _field_types() -> dict[str, Any]:
    hints = get_type_hints(TrainConfig)
    out = {name: tp for name, tp in hints.items() if name not in SECTIONS and name != "SECTION"}
    for section, cls in SECTIONS.items():
        out.update({f"{section}.{f.name}": get_type_hints(cls)[f.name] for f in dataclasses.fields(cls)})
    return out


FIELDS: dict[str, Any] = _field_types()
"""Every settable field path (``"total_timesteps"``, ``"sac.batch_size"``, ...) -> its annotation."""
CHOICES.update({"algo": ALGOS, "residual.base": BASE_POLICIES, "residual.space": CORRECTION_SPACES,
                "params.base": tuple(PARAMS_BASES), "params.reward": PARAMS_REWARDS,
                "params.action": PARAMS_ACTIONS})


def _unknown_field(path: str) -> ConfigError:
    section = path.partition(".")[0]
    if section in SECTIONS:
        known = [p for p in FIELDS if p.startswith(section + ".")]
    else:
        known = [p for p in FIELDS if "." not in p] + [f"{s}.<field>" for s in SECTIONS]
    close = difflib.get_close_matches(path, list(FIELDS), n=3)
    hint = f"; did you mean {' or '.join(close)}?" if close else ""
    return ConfigError(f"unknown config field {path!r}{hint} (fields: {', '.join(known)})")


def parse_field(path: str, text: str) -> Any:
    """A command-line string as the value of the field ``path``, by its annotation.

    ``true``/``false``, numbers, ``null`` (or ``none``) and JSON lists/objects are read as JSON; a
    string field takes the text as it is. Raises :class:`ConfigError` naming the field, the type
    and the allowed values.
    """
    if path not in FIELDS:
        raise _unknown_field(path)
    tp = FIELDS[path]
    candidates = [text]
    word = text.strip().lower()
    try:
        candidates.insert(0, json.loads("null" if word == "none" else word if word in ("true", "false") else text))
    except json.JSONDecodeError:
        pass
    for value in candidates:
        try:
            value = _conform(value, tp)
        except TypeError:
            continue
        if path in CHOICES and value not in CHOICES[path]:
            raise ConfigError(f"{path} must be one of {CHOICES[path]} (got {text!r})")
        return value
    raise ConfigError(f"{path} must be {_describe(tp)} (got {text!r})")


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
    # The NMPC-parameter agent (training.params): 8 worlds whose NMPCs decide in one batch, one decision per
    # 10 control steps (0.15 s); one gradient update of 256 per agent step (8 per step of all worlds, one per
    # 10 env steps per world); warm-up with the initial policy (action 0 = the searched schedule, noise std
    # e^-1 ~ 0.37 of the bounds before tanh), the critic alone for the first 2k agent steps; gamma 0.95
    # per 0.15 s decision (a 3 s horizon: the approach is 1.5 s); small nets.
    ("sac", "params"): {"env.n_envs": 8, "env.hover_band": None, "sac.learning_starts": 400,
                        "sac.gradient_steps": 8, "sac.batch_size": 256, "sac.gamma": 0.95, "sac.net_arch": (64, 64),
                        "sac.log_std_init": -1.0, "sac.ent_coef": "auto_0.01", "params.actor_delay": 2_000,
                        "eval_freq": 0, "eval_episodes": 2, "checkpoint_freq": 0},
    ("ppo", "residual"): {"env.n_envs": 2, "env.hover_band": None, "ppo.n_steps": 1024, "eval_freq": 10_000,
                          "eval_episodes": 3},
    # Lean PPO: many worlds (one numba call steps them all on 2 threads), torch on 2 threads.
    ("lean_ppo", "*"): {"env.n_envs": 1024, "torch_threads": 2, "eval_freq": 500_000, "checkpoint_freq": 0},
    ("ppo", "UAVPerception/FollowObstacles-v0"): {"ppo.gamma": 0.995},
    ("ppo", "UAVPerception/FollowObstaclesRandom-v0"): {"ppo.gamma": 0.995},
}


def _set_path(cfg: TrainConfig, path: str, value: Any) -> None:
    if path not in FIELDS:
        raise _unknown_field(path)
    section, _, name = path.rpartition(".")
    setattr(getattr(cfg, section) if section else cfg, name, value)


def default_config(algo: str = "ppo", env_id: str = "UAVPerception/Follow-v0", residual: bool = False,
                   base: str = "nmpc", params: bool = False, **overrides: Any) -> TrainConfig:
    """The tuned configuration for ``algo`` on ``env_id`` (residual on ``base`` if ``residual``; with
    ``params`` an agent setting the parameters of the NMPC ``base``, :class:`ParamsConfig`).

    ``overrides`` are field paths with dots replaced by double underscores, e.g.
    ``default_config("sac", total_timesteps=1000, sac__batch_size=64)``. Raises :class:`ConfigError`
    for an unknown field or a value of the wrong type or range.
    """
    if params:
        cfg = TrainConfig(algo=algo, env=EnvConfig(env_id=env_id), residual=ResidualConfig(enabled=residual),
                          params=ParamsConfig(enabled=True, base=base))
    else:
        cfg = TrainConfig(algo=algo, env=EnvConfig(env_id=env_id), residual=ResidualConfig(enabled=residual, base=base))
    for key in (("*",), (env_id,), ("residual",) if residual else (), ("params",) if params else ()):
        if not key:
            continue
        for path, value in ENV_OVERRIDES.get((algo, key[0]), {}).items():
            _set_path(cfg, path, value)
    for key, value in overrides.items():
        _set_path(cfg, key.replace("__", "."), value)
    # Re-validate after the field updates.
    return TrainConfig.from_dict(cfg.to_dict())
