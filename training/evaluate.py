"""One evaluation path for every policy: seeded episodes -> per-episode metrics -> intervals.

:func:`run_episode` plays one episode of any policy with the base-policy protocol
(``reset(info)``, ``predict(obs)``) and reduces the env's step ``info`` to the benchmark's
metrics (:class:`EpisodeMetrics`, through :class:`EpisodeSums`). :func:`run_episodes_batched`
plays several seeds' episodes at once, one env per world, the NMPCs of all worlds in one
:class:`controllers.BatchNMPCPolicy` call per step (:class:`WorldPolicies`): the same episodes
(the same metrics to the bit, but the measured compute times). :func:`evaluate` runs one policy on the seeded
scenarios of several envs: seed ``s`` gives every policy the same layout, plant
perturbation and wind. :func:`summarize` aggregates across seeds with the interquartile
mean (or the mean, for rates) and a 95 % stratified bootstrap interval (strata: envs;
``scipy.stats.bootstrap`` resampling each env's episodes independently, percentile method),
and paired differences to a reference policy with their intervals.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import gymnasium as gym
import numpy as np
from scipy import stats

from controllers.schedule import APPROACH_TIME

from .config import NMPC_BASES
from .envs import make_env
from .residual import BasePolicy, PrecomputedBase, make_base_policy

SUCCESS_IN_VIEW = 0.5  # an episode that loses the target for most of it has not done the task

# metric -> (aggregate, higher is better, description)
METRICS: dict[str, tuple[str, bool, str]] = {
    "success": ("mean", True, "not terminated, obstacle, speed and body-rate constraints met at every step, "
                "target in view >= 50 % of the steps"),
    "terminated": ("mean", False, "episode ended early (collision, crash, out of arena)"),
    "collision": ("mean", False, "terminated by a collision with the target or an obstacle"),
    "in_view_fraction": ("iqm", True, "fraction of steps with the target inside the FoV"),
    "min_obstacle_distance": ("iqm", True, "closest approach to any obstacle or the target [m]"),
    "tracking_error": ("iqm", False, "mean |p - p_ref| (track tasks) [m]"),
    "distance_error": ("iqm", False, "mean |d_target - d*| (follow tasks) [m]"),
    "distance_error_late": ("iqm", False, f"mean |d_target - d*| after the approach (t > {APPROACH_TIME:g} s; follow "
                            "tasks) [m]"),
    "control_effort": ("iqm", False, "mean (Omega_dot / Omega_dot_max)^2"),
    "constraint_violation_fraction": ("iqm", False, "fraction of steps violating obstacle, speed or body rate"),
    "return": ("iqm", True, "undiscounted episode return"),
    "compute_ms": ("iqm", False, "median wall time per decision [ms]"),
}


@dataclass
class EpisodeMetrics:
    """Metrics of one episode (NaN where a metric does not apply, e.g. tracking in a follow task)."""

    policy: str
    env_id: str
    seed: int
    steps: int
    termination_reason: str
    success: float
    collision: float
    in_view_fraction: float
    min_obstacle_distance: float
    tracking_error: float
    distance_error: float
    control_effort: float
    constraint_violation_fraction: float
    fov_violation_steps: int
    obstacle_violation_steps: int
    speed_violation_steps: int
    body_rate_violation_steps: int
    saturated_steps: int
    compute_ms: float
    compute_ms_max: float

    # "return" is a keyword: stored as episode_return, reported as "return".
    episode_return: float = 0.0
    # NaN in rows written before it was measured (their episodes.csv has no such column)
    distance_error_late: float = math.nan

    def as_row(self) -> dict[str, Any]:
        row = asdict(self)
        row["return"] = row.pop("episode_return")
        row["terminated"] = float(self.termination_reason != "")
        return row


class EpisodeSums:
    """The running sums of one episode's step infos, reduced to :class:`EpisodeMetrics` at its end.

    Both evaluation paths (one episode after another, :func:`run_episode`, and several worlds at
    once, :func:`run_episodes_batched`) add the same step infos in the same order.
    """

    def __init__(self, scenario: Any) -> None:
        self.scenario = scenario
        self.total, self.steps = 0.0, 0
        self.in_view = self.dist_err = self.effort = 0.0
        self.dist_err_late, self.late_steps = 0.0, 0
        self.track: list[float] = []
        self.min_dist = math.inf
        self.viol = {"fov": 0, "obstacle": 0, "speed": 0, "body_rate": 0}
        self.any_viol = self.saturated = 0
        self.times: list[float] = []

    def add(self, reward: float, info: dict[str, Any], decision_time: float) -> None:
        """One env step: its reward, its step ``info`` and the wall time of the decision [s]."""
        self.times.append(decision_time)
        self.total += float(reward)
        self.steps += 1
        self.in_view += float(info["target_in_fov"])
        err = abs(info["target_distance"] - self.scenario.d_target)
        self.dist_err += err
        if info["time"] > APPROACH_TIME:  # the step ends after the approach phase (issue 13, section 5)
            self.dist_err_late += err
            self.late_steps += 1
        self.effort += info["control_effort"]
        if "tracking_error" in info:
            self.track.append(info["tracking_error"])
        self.min_dist = min(self.min_dist, info["min_obstacle_distance"], info["target_distance"])
        cv = info["constraint_violations"]
        for k in self.viol:
            self.viol[k] += int(cv[k])
        self.any_viol += int(cv["obstacle"] or cv["speed"] or cv["body_rate"])
        self.saturated += int(any(v > 0 for v in info["saturations"].values()))

    def metrics(self, label: str, env_id: str, seed: int, terminated: bool, info: dict[str, Any]) -> EpisodeMetrics:
        """The episode's metrics; ``info`` is its last step's."""
        steps, viol = self.steps, self.viol
        reason = info["termination_reason"] if terminated else ""
        ok = ((not terminated) and viol["obstacle"] == 0 and viol["speed"] == 0 and viol["body_rate"] == 0
              and self.in_view / steps >= SUCCESS_IN_VIEW)
        follow = self.scenario.task == "follow"
        return EpisodeMetrics(
            policy=label, env_id=env_id, seed=int(seed), steps=steps,
            termination_reason=reason, success=float(ok), collision=float(reason == "collision"),
            in_view_fraction=self.in_view / steps, min_obstacle_distance=self.min_dist,
            tracking_error=float(np.mean(self.track)) if self.track else math.nan,
            distance_error=self.dist_err / steps if follow else math.nan, control_effort=self.effort / steps,
            constraint_violation_fraction=self.any_viol / steps, fov_violation_steps=viol["fov"],
            obstacle_violation_steps=viol["obstacle"], speed_violation_steps=viol["speed"],
            body_rate_violation_steps=viol["body_rate"], saturated_steps=self.saturated,
            compute_ms=1e3 * float(np.median(self.times)), compute_ms_max=1e3 * float(np.max(self.times)),
            episode_return=self.total,
            distance_error_late=self.dist_err_late / self.late_steps if follow and self.late_steps else math.nan)


def _env_id(env: gym.Env) -> str:
    return env.spec.id if env.spec is not None else "?"


def _episode_done(terminated: bool, truncated: bool, steps: int, max_steps: int | None) -> bool:
    return bool(terminated or truncated or (max_steps is not None and steps >= max_steps))


def run_episode(env: gym.Env, policy: BasePolicy, seed: int, label: str = "policy",
                max_steps: int | None = None) -> EpisodeMetrics:
    """Play one episode of ``policy`` on ``env`` reset with ``seed`` and reduce its step infos."""
    obs, info = env.reset(seed=seed)
    policy.reset({**info, "episode_seed": int(seed)})
    sums = EpisodeSums(info["scenario"])
    while True:
        t0 = time.perf_counter()
        action, _ = policy.predict(obs)
        dt = time.perf_counter() - t0
        obs, reward, terminated, truncated, info = env.step(action)
        sums.add(reward, info, dt)
        if _episode_done(terminated, truncated, sums.steps, max_steps):
            return sums.metrics(label, _env_id(env), seed, terminated, info)


def run_episodes_batched(envs: Sequence[gym.Env], policy: WorldPolicies, seeds: Sequence[int],
                         label: str = "policy", max_steps: int | None = None,
                         on_episode: Callable[[EpisodeMetrics], None] | None = None) -> list[EpisodeMetrics]:
    """The episodes of ``seeds``, ``len(envs)`` at a time, with one batched decision per step.

    World ``i`` plays ``envs[i]`` with ``policy``'s world ``i``; a world whose episode ends takes
    the next seed not yet played (reset with that seed, its policy reset with that reset info),
    or stops when none is left, so that each episode is the one :func:`run_episode` plays on
    its seed. Returns the episodes in the order of ``seeds``; ``on_episode`` is called with each
    as it ends.
    """
    if len(envs) != policy.num_worlds:
        raise ValueError(f"envs must hold one env per world of the policy ({policy.num_worlds}, got {len(envs)})")
    pending = deque(enumerate(int(s) for s in seeds))
    out: dict[int, EpisodeMetrics] = {}
    running: dict[int, tuple[int, int, EpisodeSums]] = {}  # world -> (position in seeds, seed, sums)
    obs: dict[int, np.ndarray] = {}

    def start(world: int) -> None:
        position, seed = pending.popleft()
        obs[world], info = envs[world].reset(seed=seed)
        policy.reset(world, {**info, "episode_seed": seed})
        running[world] = (position, seed, EpisodeSums(info["scenario"]))

    for world in range(min(len(envs), len(pending))):
        start(world)
    while running:
        decisions = policy.predict(obs)
        for world, (action, dt) in decisions.items():
            position, seed, sums = running[world]
            obs[world], reward, terminated, truncated, info = envs[world].step(action)
            sums.add(reward, info, dt)
            if _episode_done(terminated, truncated, sums.steps, max_steps):
                out[position] = sums.metrics(label, _env_id(envs[world]), seed, terminated, info)
                if on_episode is not None:
                    on_episode(out[position])
                del running[world], obs[world]
                if pending:
                    start(world)
    return [out[i] for i in range(len(out))]


class WorldPolicies:
    """One policy per world, their NMPCs deciding in one :class:`controllers.BatchNMPCPolicy` call per step.

    Args:
        nmpcs: world ``i``'s :class:`controllers.NMPCPolicy`: the policy itself, or a residual agent's base.
        agents: world ``i``'s residual agent (:class:`training.agents.AgentPolicy` built with
            ``bases[i]`` as its base), or ``None``: the NMPCs act themselves.
        bases: the :class:`~training.residual.PrecomputedBase` of each agent (with ``agents``).
        threads: the batch's worker threads (``None``: one per CPU, at most one per world).

    :meth:`predict` decides for the worlds it is given observations for; the batch holds those
    worlds' NMPCs only (it is rebuilt from the same policy objects when the set changes, e.g.
    when the last episodes end one by one). A world's decision time is its own, measured in its
    thread (``NMPCPolicy.last_info["times"]["total"]``), plus its agent's part.
    """

    def __init__(self, nmpcs: Sequence[Any], agents: Sequence[BasePolicy] | None = None,
                 bases: Sequence[PrecomputedBase] | None = None, threads: int | None = None) -> None:
        if (agents is None) != (bases is None):
            raise ValueError("agents and bases must be given together (or neither)")
        if agents is not None and not len(agents) == len(bases) == len(nmpcs):
            raise ValueError(f"agents and bases need one entry per world ({len(nmpcs)}; got {len(agents)} agents, "
                             f"{len(bases)} bases)")
        self.nmpcs, self.agents, self.bases = list(nmpcs), agents, bases
        self.threads = threads
        self._batch: tuple[tuple[int, ...], Any] | None = None

    @property
    def num_worlds(self) -> int:
        return len(self.nmpcs)

    def reset(self, world: int, info: dict[str, Any]) -> None:
        """Start an episode in ``world`` with its env's reset ``info``."""
        self.nmpcs[world].reset(info)
        if self.agents is not None:
            self.agents[world].reset(info)

    def _batch_of(self, worlds: tuple[int, ...]) -> Any:
        if self._batch is None or self._batch[0] != worlds:
            from controllers import BatchNMPCPolicy

            self.close()
            self._batch = (worlds, BatchNMPCPolicy([self.nmpcs[i] for i in worlds], self.threads))
        return self._batch[1]

    def predict(self, observations: dict[int, np.ndarray]) -> dict[int, tuple[np.ndarray, float]]:
        """``{world: (env action, decision time [s])}`` for ``{world: observation}``."""
        worlds = tuple(sorted(observations))
        batch = self._batch_of(worlds)
        actions, _ = batch.predict(np.stack([observations[i] for i in worlds]))
        out = {}
        for j, i in enumerate(worlds):
            seconds = float(batch.last_info[j]["times"]["total"])
            action = actions[j]
            if self.agents is not None:
                t0 = time.perf_counter()
                self.bases[i].action = action
                action, _ = self.agents[i].predict(observations[i])
                seconds += time.perf_counter() - t0
            out[i] = (action, seconds)
        return out

    def close(self) -> None:
        """Stop the batch's threads."""
        if self._batch is not None:
            self._batch[1].close()
            self._batch = None


def nmpc_base_of(spec: str) -> str | None:
    """The NMPC (a name of ``training.config.NMPC_BASES``) whose decisions ``spec``'s policy runs: the spec
    itself, or a saved residual agent's base; ``None`` for any other policy."""
    from .agents import NAMED_POLICIES, saved_config

    if spec in NMPC_BASES:
        return spec
    if spec in NAMED_POLICIES:
        return None
    res = saved_config(spec).residual
    return res.base if res.enabled and res.base in NMPC_BASES else None


def world_policies(spec: str, envs: Sequence[gym.Env], threads: int | None = None) -> WorldPolicies:
    """``spec``'s policy on each of ``envs`` (one world each), its NMPC batched; see :func:`nmpc_base_of`."""
    from .agents import AgentPolicy

    name = nmpc_base_of(spec)
    if name is None:
        raise ValueError(f"policy {spec!r} runs no NMPC to batch (batched evaluation is for {tuple(NMPC_BASES)} "
                         f"and residual agents on them)")
    nmpcs = [make_base_policy(name, env) for env in envs]
    if spec == name:
        return WorldPolicies(nmpcs, threads=threads)
    bases = [PrecomputedBase() for _ in envs]
    agents = [AgentPolicy(spec, env, base=base) for env, base in zip(envs, bases, strict=True)]
    return WorldPolicies(nmpcs, agents, bases, threads)


PolicyFactory = Callable[[gym.Env], BasePolicy]
DEFAULT_WORLDS = 8
"""Episodes an NMPC-based policy plays at once by default (:func:`evaluate`): enough worlds that the
threads overlap one world's Python with another's compiled solver."""


def evaluate(policy: str | PolicyFactory, env_ids: Sequence[str], seeds: Sequence[int], label: str | None = None,
             env_kwargs: dict[str, Any] | None = None, max_steps: int | None = None,
             progress: bool = False, worlds: int | None = None, threads: int | None = None) -> list[EpisodeMetrics]:
    """Every (env, seed) episode of one policy.

    Args:
        policy: a spec for :func:`training.agents.make_policy` (``"nmpc"``, ``"geometric"``, a model
            path, ...) or a factory ``env -> policy``.
        env_ids: registered ids; the policy is built once per env (per world, batched).
        seeds: episode seeds (the same for every policy: same layouts, perturbations, wind).
        label: name in the results (default: the spec).
        env_kwargs: extra ``gym.make`` kwargs for every env.
        max_steps: cap episodes (quick checks); ``None`` plays them to the end.
        worlds: episodes played at once by an NMPC-based spec (:func:`nmpc_base_of`), each in its own
            env, their NMPCs in one batch (:func:`run_episodes_batched`, the same episodes as one
            after another); ``None``: ``min(len(seeds), DEFAULT_WORLDS)``; 1: one after another.
            Other policies always play one episode after another.
        threads: the batch's threads (``None``: one per CPU).
    """
    if not seeds:
        raise ValueError("seeds must be a non-empty sequence of integers")
    if not env_ids:
        raise ValueError("env_ids must name at least one env")
    for name, value in (("worlds", worlds), ("threads", threads)):
        if value is not None and not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
            raise ValueError(f"{name} must be an integer >= 1 or None (got {value!r})")
    from .agents import make_policy

    n_worlds = 1
    if isinstance(policy, str):
        spec = policy

        def factory(env: gym.Env) -> BasePolicy:
            return make_policy(spec, env)

        label = label or spec
        if nmpc_base_of(spec) is not None:
            n_worlds = min(len(seeds), worlds if worlds is not None else DEFAULT_WORLDS)
    else:
        factory = policy
        label = label or getattr(policy, "__name__", "policy")
    out = []
    for env_id in env_ids:
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(seeds), desc=f"{label} {env_id}", leave=False)
        if n_worlds > 1:
            envs = [make_env(env_id, env_kwargs) for _ in range(n_worlds)]
            batched = world_policies(spec, envs, threads)
            try:
                out += run_episodes_batched(envs, batched, seeds, label, max_steps,
                                            on_episode=None if bar is None else lambda _, b=bar: b.update())
            finally:
                batched.close()
                for env in envs:
                    env.close()
        else:
            env = make_env(env_id, env_kwargs)
            pol = factory(env)
            for seed in seeds:
                out.append(run_episode(env, pol, int(seed), label, max_steps))
                if bar is not None:
                    bar.update()
            env.close()
        if bar is not None:
            bar.close()
    return out


# -- aggregation ----------------------------------------------------------------------------

def iqm(x: np.ndarray, axis: int | None = None) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    return stats.trim_mean(x, 0.25, axis=axis)


def _mean(x: np.ndarray, axis: int | None = None) -> np.ndarray:
    return np.mean(x, axis=axis)


AGGREGATES: dict[str, Callable[..., np.ndarray]] = {"iqm": iqm, "mean": _mean}


@dataclass
class Interval:
    """A point estimate with its confidence interval, from ``n`` values."""

    point: float
    low: float
    high: float
    n: int

    def excludes_zero(self) -> bool:
        """True where the interval lies on one side of 0 (never for fewer than 2 values: no interval)."""
        return bool(self.n >= 2 and (self.low > 0 or self.high < 0))


def stratified_bootstrap(strata: Sequence[np.ndarray], aggregate: str = "iqm", confidence: float = 0.95,
                         n_resamples: int = 2000, seed: int = 0) -> Interval:
    """Aggregate of the pooled values with a stratified bootstrap interval.

    Each stratum (an env's episodes) is resampled with replacement on its own, the
    aggregate computed on the pooled resample (rliable's stratified bootstrap), percentile
    interval. NaN values are dropped; strata left empty are ignored.
    """
    if aggregate not in AGGREGATES:
        raise ValueError(f"aggregate must be one of {sorted(AGGREGATES)} (got {aggregate!r})")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1) (got {confidence!r})")
    func = AGGREGATES[aggregate]
    clean = [np.asarray(s, dtype=float)[np.isfinite(np.asarray(s, dtype=float))] for s in strata]
    clean = [s for s in clean if s.size > 0]
    n = int(sum(s.size for s in clean))
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    point = float(func(np.concatenate(clean)))
    if all(s.size < 2 for s in clean):
        return Interval(point, point, point, n)
    # scipy cannot resample a stratum of one value; it is pooled into every resample as it is.
    resampled = [s for s in clean if s.size >= 2]
    fixed = [s for s in clean if s.size < 2]
    fixed_values = np.concatenate(fixed) if fixed else np.empty(0)

    def statistic(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        pooled = np.concatenate(samples, axis=axis)
        if fixed_values.size:
            extra = np.broadcast_to(fixed_values, pooled.shape[:-1] + fixed_values.shape)
            pooled = np.concatenate([pooled, extra], axis=-1)
        return func(pooled, axis=-1)

    res = stats.bootstrap(tuple(resampled), statistic, n_resamples=n_resamples, confidence_level=confidence,
                          method="percentile", vectorized=True, paired=False,
                          rng=np.random.default_rng(seed))
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not np.isfinite(low) or not np.isfinite(high):  # degenerate (constant) resamples
        low = high = point
    return Interval(point, min(low, point), max(high, point), n)


def _strata(episodes: Sequence[EpisodeMetrics], metric: str) -> list[np.ndarray]:
    by_env: dict[str, list[float]] = {}
    for e in episodes:
        by_env.setdefault(e.env_id, []).append(float(e.as_row()[metric]))
    return [np.array(v) for _, v in sorted(by_env.items())]


def summarize(episodes: Sequence[EpisodeMetrics], reference: str | None = None, confidence: float = 0.95,
              n_resamples: int = 2000, seed: int = 0, bases: dict[str, str] | None = None) -> dict[str, Any]:
    """Per-policy aggregates of every metric, and paired differences to ``reference`` and to each policy's base.

    Returns ``{"policies": {policy: {metric: Interval}}, "differences": {policy: {metric: Interval}},
    "base_differences": {policy: {metric: Interval}}, "bases": {policy: base}, "reference": reference,
    "envs": [...], "seeds": [...]}``. A difference is ``policy - reference`` (or ``policy - base``) on the same
    (env, seed), aggregated with the metric's aggregate. ``bases`` maps a policy (e.g. a residual agent) to the
    policy it corrects (its base NMPC): the "minus its base" column of a residual table.

    Raises:
        ValueError: for a ``reference``, a policy of ``bases`` or a base that is not among the episodes' policies.
    """
    policies = list(dict.fromkeys(e.policy for e in episodes))
    if reference is not None and reference not in policies:
        raise ValueError(f"reference must be one of the evaluated policies {policies} (got {reference!r})")
    bases = dict(bases or {})
    for p, b in bases.items():
        if p not in policies or b not in policies or p == b:
            raise ValueError(f"bases: {p!r} -> {b!r} needs two different evaluated policies (policies: {policies})")
    result: dict[str, Any] = {"policies": {}, "differences": {}, "base_differences": {}, "bases": bases,
                              "reference": reference, "envs": sorted({e.env_id for e in episodes}),
                              "seeds": sorted({e.seed for e in episodes})}
    for p in policies:
        eps = [e for e in episodes if e.policy == p]
        result["policies"][p] = {m: stratified_bootstrap(_strata(eps, m), agg, confidence, n_resamples, seed)
                                 for m, (agg, _, _) in METRICS.items()}
    if reference is not None:
        for p in policies:
            if p != reference:
                result["differences"][p] = _paired_differences(episodes, p, reference, confidence, n_resamples, seed)
    for p, b in bases.items():
        result["base_differences"][p] = _paired_differences(episodes, p, b, confidence, n_resamples, seed)
    return result


def _paired_differences(episodes: Sequence[EpisodeMetrics], policy: str, reference: str, confidence: float,
                        n_resamples: int, seed: int) -> dict[str, Interval]:
    """Every metric's ``policy - reference`` on the scenarios (env, seed) both ran, stratified by env."""
    ref = {(e.env_id, e.seed): e.as_row() for e in episodes if e.policy == reference}
    diffs: dict[str, dict[str, list[float]]] = {m: {} for m in METRICS}
    for e in episodes:
        if e.policy != policy or (e.env_id, e.seed) not in ref:
            continue
        row, r = e.as_row(), ref[(e.env_id, e.seed)]
        for m in METRICS:
            diffs[m].setdefault(e.env_id, []).append(float(row[m]) - float(r[m]))
    return {m: stratified_bootstrap([np.array(v) for _, v in sorted(diffs[m].items())], METRICS[m][0],
                                    confidence, n_resamples, seed) for m in METRICS}


def pool_policies(episodes: Sequence[EpisodeMetrics], label: str, members: Sequence[str]) -> list[EpisodeMetrics]:
    """One policy made of several training runs: per (env, seed), the mean of the ``members``' episodes.

    The pooled episode of a scenario averages every numeric metric over the members that ran it
    (``success`` and ``collision`` become the fraction of runs); it counts as terminated if any
    member's episode ended early (its ``termination_reason`` joins theirs). Appended to ``episodes``,
    :func:`summarize` then aggregates and resamples scenarios, as for any policy, so that runs which
    share the scenarios are not counted as independent draws.

    Raises:
        ValueError: for an empty ``members``, a member without episodes, or a ``label`` already in use.
    """
    present = set(e.policy for e in episodes)
    if not members:
        raise ValueError(f"pool {label!r} needs at least one member policy")
    if label in present:
        raise ValueError(f"pool label {label!r} is already a policy in the episodes")
    missing = [m for m in members if m not in present]
    if missing:
        raise ValueError(f"pool {label!r}: no episodes for {missing} (policies: {sorted(present)})")
    chosen = set(members)
    groups: dict[tuple[str, int], list[EpisodeMetrics]] = {}
    for e in episodes:
        if e.policy in chosen:
            groups.setdefault((e.env_id, e.seed), []).append(e)
    numeric = [f.name for f in fields(EpisodeMetrics) if f.name not in ("policy", "env_id", "seed",
                                                                          "termination_reason")]
    out = []
    for (env_id, seed), group in groups.items():
        reasons = sorted({e.termination_reason for e in group if e.termination_reason})
        means = {name: float(np.mean([getattr(e, name) for e in group])) for name in numeric}
        out.append(EpisodeMetrics(policy=label, env_id=env_id, seed=seed, termination_reason="+".join(reasons),
                                  **means))
    return out


def episodes_from_rows(rows: Sequence[dict[str, Any]]) -> list[EpisodeMetrics]:
    """Rebuild :class:`EpisodeMetrics` from CSV/JSON rows (as written by :mod:`training.report`)."""
    names = {f.name: f.type for f in fields(EpisodeMetrics)}
    out = []
    for row in rows:
        kw = {}
        for key, value in row.items():
            name = "episode_return" if key == "return" else key
            if name not in names:  # derived columns ("terminated")
                continue
            if name in ("policy", "env_id", "termination_reason"):
                kw[name] = "" if value is None else str(value)
            elif name in ("seed", "steps") or name.endswith("_steps"):
                kw[name] = int(float(value))
            else:
                kw[name] = float(value) if value not in ("", None) else math.nan
        out.append(EpisodeMetrics(**kw))
    return out
