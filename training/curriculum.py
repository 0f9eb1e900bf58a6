"""A training curriculum for pure RL under mismatch, and a reward under which staying alive always pays.

Why (issue 14): on ``FollowRandom-v0`` the env's per-step reward of a hovering vehicle is negative
(measured on the development seeds 100-163: ``target_distance`` -2.66, ``target_in_view`` +0.25,
``centering`` -0.25, ``alive`` +1.0 per step, so -1.7 per step for 176-533 steps), while a crash costs
``termination`` = 50 once: a policy that crashes sooner earns more, and PPO learned exactly that.

:class:`VectorSurvivalReward` (training only) replaces the reward by

    r' = alive_bonus * exp((r_task - w n) / scale)        on every step that does not terminate,
    r' = -termination_penalty                             on a terminating step,

with ``r_task`` the env's reward without its ``alive`` and ``termination`` terms
(``info["reward_terms"]``), ``n`` the body-rate and speed bounds violated at the step
(:func:`~uav_perception_env.wrappers.violation_count`) and ``w`` the stage's violation weight. Every
surviving step pays a positive amount, bounded by ``alive_bonus * exp(max r_task / scale)``, so ending an
episode never raises the return; the task terms and the penalty shape it multiplicatively (the form of
Eschmann et al. 2023, "Learning to Fly in Seconds", whose reward is a positive constant minus a weighted
cost, with a termination penalty).

Inside the exponential a violation costs a factor ``exp(-w / scale)`` of the step's reward, i.e. little where
the task terms are bad anyway: at an episode's start (target far, ``r_task`` ~ -1 on the development seeds) a
violating step lost 0.40 x (1 - e^-0.5) = 0.16 of its reward against 1.46 x 0.39 = 0.57 once following (the
median survival factors exp(r_task) of steps 0-52 and 106-158), and the policies broke the body-rate bound on
~30 % of their first 53 steps (docs/training.md, "Pricing the bounds"). A stage's ``excess_penalties`` entry
``c`` therefore prices the amount of the violation outside it:

    r' = alive_bonus * exp((r_task - w n) / scale) - c e - k p - y |omega_z| / omega_bound - q s - u f,
    e = sum_bounds max(0, m / m_max - 1),

``m`` the body rate |omega|_inf and the speed |v| of the true state, ``m_max`` the platform's bounds
(:func:`bound_excess`): a cost that does not fade with the task terms and whose gradient points back inside
the bound. ``p`` is the env's ``obstacle_proximity`` cost (``-info["reward_terms"]["obstacle_proximity"]``,
w_obs sum_l max(0, d_min - d_l) / d_min, target included), priced once more outside at ``proximity_price`` k
for the same reason: the development episodes that end early end in collisions with the (moving) obstacles
(k per run, or per stage with ``proximity_prices``). A stage's ``yaw_rate_prices`` entry ``y`` adds
``y |omega_z| / omega_bound`` (the true yaw rate over the platform's body-rate bound): the yaw mode integrates a
small rotor-torque bias for hundreds of steps before it costs anything, beyond the discount's horizon, and the
policies that left the arena on ``FollowObstaclesRandom-v0`` had spun up to 0.4-0.7 rad/s by then
(docs/training.md, "The yaw spin-up").

A stage's ``clearance_prices`` entry ``q`` adds ``q s``, the clearance shortfall priced by its amount from a margin
above d_min on (:func:`clearance_shortfall`):

    s = sum_bodies max(0, (1 + m) d_min - d_l) / (m d_min),        m = ``clearance_margin``,

over the target and the obstacles (the bodies the benchmark's obstacle violation counts): 0 beyond (1 + m) d_min,
1 per body at d_min, growing by 1 / m per d_min of depth inside. Unlike ``p`` (0 down to d_min) its gradient exists
before the violation, and a step inside costs at least q: the lean PPO policies on ``FollowObstaclesRandom-v0``
entered d_min by 15 % of it at the median, for 0.8 s, with the obstacle on the way to the target (docs/training.md,
"Pure RL: the clearance priced from a margin").

A stage's ``fov_prices`` entry ``u`` adds ``u f``, the FoV constraint (eq. 4.19) priced by its amount from a margin
inside the FoV's edges on (:func:`fov_shortfall`):

    f = sum_{h, v} max(0, g / d + mu) / mu,        mu = ``fov_margin``,

g the larger linear FoV residual of each axis (|x^C| - tan(theta / 2) z^C of the true target, <= 0 in view), d the
target distance: 0 while the target is more than mu (in units of g / d) inside both edges, 1 per axis at an edge,
more beyond. Inside the exponential the env's ``target_in_view`` term (0 or w_view) has no gradient before the target
leaves, and a lost view costs only the share ``1 - exp(-w_view)`` of a step's survival factor; the clearance-priced
policies that trailed the target climbed 1-2 m above its plane over an episode and lost it through the FoV's lower
edge (docs/training.md, "Pure RL: the field of view priced from a margin").
A stage's ``termination_probabilities`` entry ``p`` makes a body inside d_min a constraint *termination*, as in
CaT (Chane-Sane et al. 2024, "CaT: Constraints as Terminations for Legged Locomotion"): the step ends the episode
with probability ``delta = p min(1, s_in / depth)``, ``s_in = sum_bodies max(0, d_min - d_l) / d_min`` over the
target and the obstacles (:func:`termination_probability`; ``depth`` = ``termination_depth``), taken in
expectation rather than sampled: the world flies on, the step's reward is the expectation
``(1 - delta) r' - delta termination_penalty`` of the surviving and the terminating step, and the learner discounts
what follows by ``1 - delta`` (``info["termination_probability"]``, which :func:`~training.lean_ppo.train_lean_ppo`
folds into its GAE as a termination of that weight). The idea: a price costs the same per step wherever the rest of
the reward stands, so the policy can trade it against the view and the distance terms, while a termination costs what
the rest of the episode was worth. Measured on FollowObstaclesRandom-v0 (docs/training.md, "Round 4") it raised the
obstacle violations, with the clearance price beside it and more without: the weight ``1 - delta`` on what follows
the entry also discounts the price that accumulates over the rest of a violation, so ending there costs less than
staying did. It is kept as an option with that measurement; the clearance-priced policies it was tried on kept
cutting through d_min toward the target in about 11 % of their held-out episodes whatever the clearance price (q = 4,
6, 10: "Round 3").
A surviving step can then pay less than zero; the price is meant to be ramped on after the policy flies (the
anchor ramps its penalties after hovering is learnt): by fine-tuning a flying run, or in one run from scratch by
stages whose ``excess_penalties`` and ``proximity_prices`` are 0 until the policy flies.

:class:`CurriculumConfig` schedules stages by env steps: stage k starts at ``stage_steps[k]`` and trains on
the registered id's scenario randomization and plant perturbation scaled by ``difficulties[k]``
(:func:`scaled_env_kwargs`: 0 the nominal plant and the base layout, 1 the id itself) with the violation
weight ``penalties[k]``. The env is rebuilt per stage through its public kwargs (``realism``,
``scenario``); the evaluation env is always the id itself.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.vector import VectorEnv

from uav_perception_env import kernels as K
from uav_perception_env.errors import ConfigError
from uav_perception_env.platform import Platform
from uav_perception_env.realism import Realism
from uav_perception_env.scenarios import Randomization, Scenario
from uav_perception_env.state import RATE
from uav_perception_env.wrappers import NextStepAutoreset, violation_count

from .envs import env_spec_kwargs


@dataclass(frozen=True)
class CurriculumConfig:
    """Stages of a lean PPO run and the survival reward (see the module docstring).

    Attributes:
        stage_steps: env step at which each stage starts, strictly increasing, the first 0.
        difficulties: per stage, the scale in [0, 1] of the id's randomization and plant perturbation.
        penalties: per stage, the violation weight w >= 0 (one bound violated costs a factor exp(-w / scale)).
        survival: use :class:`VectorSurvivalReward`; False: the env's reward minus ``w n``
            (:class:`~uav_perception_env.wrappers.VectorViolationPenalty`'s form).
        alive_bonus: the survival reward's positive per-step scale (> 0).
        scale: the task cost's scale inside the exponential (> 0).
        termination_penalty: the reward of a terminating step is its negative (>= 0).
        excess_penalties: per stage, the price c >= 0 of the bounds' relative excess, outside the exponential
            (module docstring); empty: 0 in every stage.
        proximity_price: k >= 0, the multiple of the env's ``obstacle_proximity`` cost priced outside the
            exponential (module docstring), in every stage.
        proximity_prices: per stage, k >= 0 instead of ``proximity_price`` (which must then be 0); empty: the
            run's ``proximity_price`` in every stage. With ``excess_penalties`` it lets one run from scratch price
            the bounds and the obstacles only in its later stages, once the policy flies.
        yaw_rate_prices: per stage, the price y >= 0 of the true yaw rate |omega_z| over the body-rate bound,
            outside the exponential (module docstring); empty: 0 in every stage.
        clearance_prices: per stage, the price q >= 0 of the clearance shortfall (:func:`clearance_shortfall`),
            outside the exponential (module docstring); empty: 0 in every stage.
        clearance_margin: the margin m > 0 above d_min, as a fraction of it, from which the shortfall grows.
        fov_prices: per stage, the price u >= 0 of the FoV shortfall (:func:`fov_shortfall`), outside the
            exponential (module docstring); empty: 0 in every stage.
        fov_margin: the margin mu > 0 inside the FoV's edges, in units of the residual over the target distance,
            from which the FoV shortfall grows.
        termination_probabilities: per stage, the probability p in [0, 1] of the constraint termination of a step
            with a body inside d_min (:func:`termination_probability`, module docstring); empty: 0 in every stage.
        termination_depth: the depth inside d_min, as a fraction of it (> 0), at which the termination's
            probability reaches p.
        actor_delay: env steps at the run's start during which only the critic learns (>= 0): a warm-started
            actor keeps its behaviour while the critic learns this run's reward.
        obstacle_counts: per stage, the (low, high) inclusive number of crossing obstacles the stage's training
            layouts draw in place of the id's ``Randomization.obstacle_count`` (e.g. (4, 4): every episode crowded,
            more obstacle crossings per env step); empty: the id's in every stage. The observation keeps the id's
            obstacle slots, so high may not exceed them (:func:`scaled_env_kwargs`).
    """

    stage_steps: tuple[int, ...] = (0, 1_000_000, 2_000_000, 3_000_000)
    difficulties: tuple[float, ...] = (0.0, 0.4, 0.7, 1.0)
    penalties: tuple[float, ...] = (0.1, 0.25, 0.5, 0.5)
    survival: bool = True
    alive_bonus: float = 1.0
    scale: float = 1.0
    termination_penalty: float = 10.0
    excess_penalties: tuple[float, ...] = ()
    proximity_price: float = 0.0
    proximity_prices: tuple[float, ...] = ()
    yaw_rate_prices: tuple[float, ...] = ()
    clearance_prices: tuple[float, ...] = ()
    clearance_margin: float = 0.25
    fov_prices: tuple[float, ...] = ()
    fov_margin: float = 0.5
    termination_probabilities: tuple[float, ...] = ()
    termination_depth: float = 0.1
    actor_delay: int = 0
    obstacle_counts: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        k = len(self.stage_steps)
        if k == 0 or len(self.difficulties) != k or len(self.penalties) != k:
            raise ConfigError(f"CurriculumConfig: stage_steps, difficulties and penalties need the same length >= 1 "
                              f"(got {len(self.stage_steps)}, {len(self.difficulties)}, {len(self.penalties)})")
        steps = np.asarray(self.stage_steps)
        if steps[0] != 0 or np.any(np.diff(steps) <= 0):
            raise ConfigError(f"CurriculumConfig.stage_steps must start at 0 and increase strictly "
                              f"(got {self.stage_steps})")
        if not all(0.0 <= d <= 1.0 for d in self.difficulties):
            raise ConfigError(f"CurriculumConfig.difficulties must lie in [0, 1] (got {self.difficulties})")
        if not all(np.isfinite(w) and w >= 0 for w in self.penalties):
            raise ConfigError(f"CurriculumConfig.penalties must be finite and >= 0 (got {self.penalties})")
        # the optional per-stage prices
        for name in ("excess_penalties", "proximity_prices", "yaw_rate_prices", "clearance_prices", "fov_prices",
                     "termination_probabilities"):
            prices = getattr(self, name)
            if len(prices) not in (0, k):
                raise ConfigError(f"CurriculumConfig.{name} needs one entry per stage ({k}) or none "
                                  f"(got {len(prices)})")
            if not all(np.isfinite(c) and c >= 0 for c in prices):
                raise ConfigError(f"CurriculumConfig.{name} must be finite and >= 0 (got {prices})")
        if not all(p <= 1.0 for p in self.termination_probabilities):
            raise ConfigError(f"CurriculumConfig.termination_probabilities must lie in [0, 1] "
                              f"(got {self.termination_probabilities})")
        if len(self.obstacle_counts) not in (0, k):
            raise ConfigError(f"CurriculumConfig.obstacle_counts needs one (low, high) pair per stage ({k}) or none "
                              f"(got {len(self.obstacle_counts)})")
        if self.obstacle_counts:  # JSON gives lists: held as tuples, as the other per-stage fields
            object.__setattr__(self, "obstacle_counts", tuple(
                tuple(pair) if isinstance(pair, list | tuple) else pair for pair in self.obstacle_counts))
        for pair in self.obstacle_counts:
            if not (np.shape(pair) == (2,) and all(isinstance(n, int) and not isinstance(n, bool) for n in pair)
                    and 0 <= pair[0] <= pair[1]):
                raise ConfigError(f"CurriculumConfig.obstacle_counts: each entry must be a (low, high) pair of "
                                  f"integers with 0 <= low <= high (got {pair!r})")
        if self.proximity_prices and self.proximity_price != 0:
            raise ConfigError(f"CurriculumConfig: give proximity_price (one for the run, got {self.proximity_price!r}) "
                              f"or proximity_prices (per stage), not both")
        if isinstance(self.actor_delay, bool) or not isinstance(self.actor_delay, int) or self.actor_delay < 0:
            raise ConfigError(f"CurriculumConfig.actor_delay must be an int >= 0 (got {self.actor_delay!r})")
        for name in ("alive_bonus", "scale", "clearance_margin", "fov_margin", "termination_depth"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"CurriculumConfig.{name} must be finite and > 0 (got {value!r})")
        if not (np.isfinite(self.proximity_price) and self.proximity_price >= 0):
            raise ConfigError(f"CurriculumConfig.proximity_price must be finite and >= 0 "
                              f"(got {self.proximity_price!r})")
        if not (np.isfinite(self.termination_penalty) and self.termination_penalty >= 0):
            raise ConfigError(f"CurriculumConfig.termination_penalty must be finite and >= 0 "
                              f"(got {self.termination_penalty!r})")

    @classmethod
    def flat(cls, penalty: float, *, survival: bool = True, **kwargs: Any) -> CurriculumConfig:
        """No curriculum: one stage on the id itself with the violation weight ``penalty``."""
        return cls(stage_steps=(0,), difficulties=(1.0,), penalties=(penalty,), survival=survival, **kwargs)

    @staticmethod
    def _stage_price(prices: tuple[float, ...], stage: int, default: float = 0.0) -> float:
        """``prices[stage]`` of an optional per-stage price, ``default`` where the tuple is empty."""
        return float(prices[stage]) if prices else float(default)

    def excess_penalty(self, stage: int) -> float:
        """Stage ``stage``'s price of the bounds' relative excess (0 without ``excess_penalties``)."""
        return self._stage_price(self.excess_penalties, stage)

    def proximity_price_at(self, stage: int) -> float:
        """Stage ``stage``'s multiple k of the ``obstacle_proximity`` cost (``proximity_prices[stage]``, else the
        run's ``proximity_price``)."""
        return self._stage_price(self.proximity_prices, stage, self.proximity_price)

    def yaw_rate_price(self, stage: int) -> float:
        """Stage ``stage``'s price y of the relative yaw rate (0 without ``yaw_rate_prices``)."""
        return self._stage_price(self.yaw_rate_prices, stage)

    def clearance_price(self, stage: int) -> float:
        """Stage ``stage``'s price q of the clearance shortfall (0 without ``clearance_prices``)."""
        return self._stage_price(self.clearance_prices, stage)

    def fov_price(self, stage: int) -> float:
        """Stage ``stage``'s price u of the FoV shortfall (0 without ``fov_prices``)."""
        return self._stage_price(self.fov_prices, stage)

    def termination_probability_at(self, stage: int) -> float:
        """Stage ``stage``'s probability p of a constraint termination (0 without ``termination_probabilities``)."""
        return self._stage_price(self.termination_probabilities, stage)

    def obstacle_count_at(self, stage: int) -> tuple[int, int] | None:
        """Stage ``stage``'s (low, high) obstacle count, ``None`` (the id's) without ``obstacle_counts``."""
        return tuple(self.obstacle_counts[stage]) if self.obstacle_counts else None

    def stage_at(self, step: int) -> int:
        """The index of the stage that env step ``step`` (>= 0) belongs to."""
        return int(np.searchsorted(np.asarray(self.stage_steps), step, side="right") - 1)

    def save(self, path: Path) -> None:
        """Write the config as JSON (read back with :meth:`load`)."""
        Path(path).write_text(json.dumps(asdict(self), indent=2))

    @classmethod
    def load(cls, path: Path) -> CurriculumConfig:
        """The config :meth:`save` wrote to ``path``."""
        data = json.loads(Path(path).read_text())
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def _scale_range(r: tuple[float, float], centre: float, d: float) -> tuple[float, float]:
    return (centre + d * (r[0] - centre), centre + d * (r[1] - centre))


def scaled_realism(realism: Realism, d: float) -> Realism:
    """``realism`` with every perturbation scaled by ``d`` in [0, 1] (0: the nominal plant, no wind, no noise)."""
    return replace(realism, mass_scale=_scale_range(realism.mass_scale, 1.0, d),
                   inertia_scale=_scale_range(realism.inertia_scale, 1.0, d),
                   thrust_scale=_scale_range(realism.thrust_scale, 1.0, d),
                   wind_force=d * realism.wind_force, gust_force=d * realism.gust_force,
                   position_noise=d * realism.position_noise, velocity_noise=d * realism.velocity_noise)


def scaled_randomization(randomization: Randomization, d: float) -> Randomization:
    """``randomization`` with its start and target jitters scaled by ``d``. The obstacle count is kept: it sets
    the observation's obstacle slots, which every stage's agent must share."""
    return replace(randomization, start_jitter=d * randomization.start_jitter,
                   target_jitter=d * randomization.target_jitter)


def scaled_env_kwargs(env_id: str, env_kwargs: dict[str, Any] | None, d: float,
                      obstacle_count: tuple[int, int] | None = None) -> dict[str, Any]:
    """The ``gym.make_vec`` kwargs of ``env_id`` (with ``env_kwargs``) at difficulty ``d`` in [0, 1]:
    its realism scaled by :func:`scaled_realism`, its scenario's randomization by :func:`scaled_randomization`.

    ``obstacle_count`` (low, high), if given, replaces the randomization's obstacle count; the observation keeps
    the id's obstacle slots (``max_obstacles``), so ``high`` may not exceed them, and the id must be randomized."""
    from uav_perception_env.config import REALISM_PRESETS
    from uav_perception_env.named import resolve_named
    from uav_perception_env.scenarios import get_scenario

    if not 0.0 <= d <= 1.0:
        raise ConfigError(f"difficulty must lie in [0, 1] (got {d!r})")
    spec = env_spec_kwargs(env_id, env_kwargs)
    out = dict(env_kwargs or {})
    realism = resolve_named(spec.get("realism"), Realism, "realism", REALISM_PRESETS, fields=True,
                            none_is_default=True)
    out["realism"] = scaled_realism(realism, d)
    scenario: Scenario = get_scenario(spec["scenario"])
    if obstacle_count is not None:
        slots = scenario.max_obstacles if out.get("max_obstacles") is None else out["max_obstacles"]
        if scenario.randomization is None:
            raise ConfigError(f"CurriculumConfig.obstacle_counts needs a randomized id ({env_id} draws no layouts)")
        if not 0 <= obstacle_count[0] <= obstacle_count[1] <= slots:
            raise ConfigError(f"CurriculumConfig.obstacle_counts: (low, high) must satisfy 0 <= low <= high <= "
                              f"{slots}, the observation's obstacle slots of {env_id} (got {obstacle_count!r})")
        out["max_obstacles"] = slots
        scenario = replace(scenario, randomization=replace(scenario.randomization,
                                                           obstacle_count=tuple(obstacle_count)))
    if scenario.randomization is not None:
        scenario = replace(scenario, randomization=scaled_randomization(scenario.randomization, d))
    out["scenario"] = scenario
    return out


def bound_excess(metrics: np.ndarray, platform: Platform) -> np.ndarray:
    """Per world, the summed relative excess over the penalised bounds, ``max(0, |omega|_inf / omega_max - 1) +
    max(0, |v| / v_max - 1)``, from the kernel's metric rows (``WorldBatch.metrics``, (METRICS_SIZE, B): the
    true state after the step) and the bounds of ``platform``."""
    rate = np.maximum(metrics[K.M_BODY_RATE] / platform.max_body_rate - 1.0, 0.0)
    speed = np.maximum(metrics[K.M_SPEED] / platform.max_speed - 1.0, 0.0)
    return rate + speed


def relative_yaw_rate(state: np.ndarray, platform: Platform) -> np.ndarray:
    """Per world, ``|omega_z| / omega_bound`` of the true states ``state`` (B, n_x) and ``platform``'s body-rate
    bound."""
    return np.abs(state[:, RATE.stop - 1]) / platform.max_body_rate


def clearance_shortfall(target_distance: np.ndarray, obstacle_distances: np.ndarray, d_min: np.ndarray,
                        margin: float) -> np.ndarray:
    """Per world, ``sum_bodies max(0, (1 + margin) d_min - d) / (margin d_min)`` over the target distance
    ``target_distance`` (B,) and the obstacle distances ``obstacle_distances`` (B, L; an empty slot is inf), with
    the worlds' safety distances ``d_min`` (B,) (eq. 4.8's d_min): 0 beyond (1 + margin) d_min, 1 per body at
    d_min, linear in the depth inside."""
    d = np.column_stack([target_distance, obstacle_distances])
    edge = ((1.0 + margin) * d_min)[:, None]
    return (np.maximum(edge - d, 0.0) / (margin * d_min)[:, None]).sum(axis=1)


def termination_probability(target_distance: np.ndarray, obstacle_distances: np.ndarray, d_min: np.ndarray,
                            probability: float, depth: float) -> np.ndarray:
    """Per world, the constraint termination's probability ``probability * min(1, s_in / depth)`` (CaT), with
    ``s_in = sum_bodies max(0, d_min - d) / d_min`` over the target distance ``target_distance`` (B,) and the
    obstacle distances ``obstacle_distances`` (B, L; an empty slot is inf) and the worlds' safety distances
    ``d_min`` (B,): 0 outside d_min, ``probability`` from ``depth`` d_min inside on."""
    d = np.column_stack([target_distance, obstacle_distances])
    inside = (np.maximum(d_min[:, None] - d, 0.0) / d_min[:, None]).sum(axis=1)
    return probability * np.minimum(inside / depth, 1.0)


def fov_shortfall(metrics: np.ndarray, margin: float) -> np.ndarray:
    """Per world, ``sum_{h, v} max(0, g / d + margin) / margin`` from the kernel's metric rows (``WorldBatch.metrics``,
    (METRICS_SIZE, B)): g the larger linear FoV residual of each axis (eq. 4.19, ``M_FOV_H`` and ``M_FOV_V``; <= 0
    with the true target inside that axis' edges), d the target distance (``M_TARGET_DIST``, at least 1e-9): 0 deep
    inside the FoV, 1 per axis at its edge, linear in g / d."""
    d = np.maximum(metrics[K.M_TARGET_DIST], 1e-9)
    return sum(np.maximum(metrics[row] / d + margin, 0.0) for row in (K.M_FOV_H, K.M_FOV_V)) / margin


def survival_reward(task: np.ndarray, violations: np.ndarray, terminated: np.ndarray, penalty: float,
                    cfg: CurriculumConfig, outside: np.ndarray | float = 0.0) -> np.ndarray:
    """The survival reward of the module docstring, per world: ``task`` the env's reward without its ``alive``
    and ``termination`` terms, ``violations`` the count of violated bounds, ``penalty`` the weight w, ``outside``
    the cost priced outside the exponential (``c e + k p + y |omega_z| / omega_bound + q s + u f``)."""
    alive = cfg.alive_bonus * np.exp((task - penalty * violations) / cfg.scale) - outside
    return np.where(terminated, -cfg.termination_penalty, alive)


class VectorSurvivalReward(NextStepAutoreset):
    """Vector env, training only: the reward of :func:`survival_reward` (or, with ``cfg.survival`` False, the
    env's minus ``w n + c e + k p + y |omega_z| / omega_bound + q s + u f``); 0 in a world's autoreset step.
    ``info["env_reward"]`` keeps the env's own reward, ``info["violation_penalty"]`` the priced
    ``w n + c e + k p + y |omega_z| / omega_bound + q s + u f`` of the step.

    Args:
        env: the batched env, possibly wrapped (its ``info["reward_terms"]`` and ``["constraint_violations"]``;
            the excess is read from the compiled worlds' metrics of its ``unwrapped`` env).
        cfg: the curriculum (its reward fields).
        penalty: this stage's violation weight w >= 0.
        excess_penalty: this stage's price c >= 0 of the bounds' relative excess (:func:`bound_excess`).
        proximity_price: this stage's multiple k >= 0 of the ``obstacle_proximity`` cost; None: the run's
            ``cfg.proximity_price``.
        yaw_rate_price: this stage's price y >= 0 of the relative yaw rate (:func:`relative_yaw_rate`).
        clearance_price: this stage's price q >= 0 of the clearance shortfall (:func:`clearance_shortfall`, with
            ``cfg.clearance_margin``).
        fov_price: this stage's price u >= 0 of the FoV shortfall (:func:`fov_shortfall`, with ``cfg.fov_margin``).
        termination_probability: this stage's probability p in [0, 1] of a constraint termination inside d_min
            (:func:`termination_probability`, with ``cfg.termination_depth``); > 0 adds
            ``info["termination_probability"]`` delta (0 in a world's autoreset step) and makes the reward of a step
            that does not terminate ``(1 - delta) r - delta cfg.termination_penalty``.
    """

    def __init__(self, env: VectorEnv, cfg: CurriculumConfig, penalty: float, excess_penalty: float = 0.0,
                 proximity_price: float | None = None, yaw_rate_price: float = 0.0,
                 clearance_price: float = 0.0, fov_price: float = 0.0, termination_probability: float = 0.0) -> None:
        super().__init__(env)
        proximity_price = cfg.proximity_price if proximity_price is None else proximity_price
        for name, value in (("penalty", penalty), ("excess_penalty", excess_penalty),
                            ("proximity_price", proximity_price), ("yaw_rate_price", yaw_rate_price),
                            ("clearance_price", clearance_price), ("fov_price", fov_price)):
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be finite and >= 0 (got {value!r})")
        if not 0.0 <= termination_probability <= 1.0:
            raise ConfigError(f"termination_probability must lie in [0, 1] (got {termination_probability!r})")
        self.termination_probability = float(termination_probability)
        self.cfg, self.penalty, self.excess_penalty = cfg, float(penalty), float(excess_penalty)
        self.proximity_price, self.yaw_rate_price = float(proximity_price), float(yaw_rate_price)
        self.clearance_price, self.fov_price = float(clearance_price), float(fov_price)
        self._world, self._platform = env.unwrapped._world, env.unwrapped.platform  # the true state; read only

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        self._reset_all()
        return self.env.reset(seed=seed, options=options)

    def step(self, actions: np.ndarray):
        obs, reward, terminated, truncated, info, resetting = self._step(actions)
        terms = info["reward_terms"]
        n = violation_count(info["constraint_violations"])
        outside = (self.excess_penalty * bound_excess(self._world.metrics, self._platform)
                   - self.proximity_price * terms["obstacle_proximity"]
                   + self.yaw_rate_price * relative_yaw_rate(self._world.state, self._platform))
        if self.clearance_price > 0:
            outside = outside + self.clearance_price * clearance_shortfall(
                info["target_distance"], info["obstacle_distances"], self._world.world[:, K.W_D_MIN],
                self.cfg.clearance_margin)
        if self.fov_price > 0:
            outside = outside + self.fov_price * fov_shortfall(self._world.metrics, self.cfg.fov_margin)
        if self.cfg.survival:
            task = reward - terms["alive"] - terms["termination"]
            new = survival_reward(task, n, terminated, self.penalty, self.cfg, outside)
        else:
            new = reward - self.penalty * n - outside
        if self.termination_probability > 0:  # the constraint termination in expectation: its reward too
            delta = np.where(resetting, 0.0, termination_probability(
                info["target_distance"], info["obstacle_distances"], self._world.world[:, K.W_D_MIN],
                self.termination_probability, self.cfg.termination_depth))
            new = np.where(terminated, new, (1.0 - delta) * new - delta * self.cfg.termination_penalty)
            info["termination_probability"], info["_termination_probability"] = delta, np.ones(self.num_envs, bool)
        new = np.where(resetting, 0.0, new)
        mask = np.ones(self.num_envs, dtype=np.bool_)
        priced = self.penalty * n + outside
        info["env_reward"], info["_env_reward"] = np.where(resetting, 0.0, reward), mask
        info["violation_penalty"], info["_violation_penalty"] = np.where(resetting, 0.0, priced), mask
        return obs, new, terminated, truncated, info
