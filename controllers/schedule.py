"""A fixed phase schedule of the NMPC's runtime parameters: one set for the approach, one for the follow phase.

The base NMPC's distance error is mostly its initial approach (issue 13: 1.7-2.9 m over the first
100 steps, 0.3-0.6 m after), and constant changes of its parameters do not help: what can help is
parameters that change with the phase. :class:`PhaseSchedule` holds the runtime weights
(:data:`~controllers.weights.RUNTIME_WEIGHTS`) and the desired target distance (eq. 4.26) of an
approach phase (episode time t < ``switch_time``) and of the follow phase after it;
:class:`ScheduledNMPCPolicy` applies them per stage (stage i of the horizon at t + i dt takes the
phase of that time) through :meth:`~controllers.policy.NMPCPolicy.set_weights`, without code
generation. :func:`searched_schedule` is the best schedule of the CMA-ES search of
``bench/schedule_search.py`` on an env (``results/schedule_search/<env>/``), the ``nmpc_schedule`` policy.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from uav_perception_env.errors import ConfigError

from .policy import NMPCPolicy
from .weights import RUNTIME_WEIGHTS, NMPCWeights, follower_view

APPROACH_TIME = 1.5  # s: the approach phase of issue 13's headroom study (the first 100 control steps)
SEARCH_WEIGHTS = ("target_distance", "centering", "velocity")
"""The runtime weights the search scales per phase (by exp of its log-factor)."""
SEARCH_PRICES = MappingProxyType({"view": 5.0, "violation": 50.0, "early_end": 10.0})
"""The prices of the search's objective, per episode J = distance error [m] + 5 (1 - in-view fraction)
+ 50 violation fraction + 10 [ended early] (``bench/schedule_search.py``; the NMPC-parameter agent's
``"goal"`` reward, :func:`training.params.goal_reward`, is its per-step form)."""
PHASES = ("approach", "follow")


@dataclass(frozen=True)
class PhaseSchedule:
    """Runtime weights and desired-distance offsets of the approach (t < ``switch_time``) and follow phases.

    Attributes:
        approach, follow: the weights of each phase (only ``RUNTIME_WEIGHTS`` are applied; the compiled
            ones must be those the NMPC was built with, :meth:`~controllers.ocp.PerceptionOCP.cost_parameters`).
        approach_offset, follow_offset: desired target distance d~_tgt = scenario ``d_target`` + offset [m]
            (eq. 4.26), kept > 0 (checked when applied).
        switch_time: end of the approach phase [s], > 0.
    """

    approach: NMPCWeights
    follow: NMPCWeights
    approach_offset: float = 0.0
    follow_offset: float = 0.0
    switch_time: float = APPROACH_TIME

    def __post_init__(self) -> None:
        for name in ("approach", "follow"):
            if not isinstance(getattr(self, name), NMPCWeights):
                raise ConfigError(f"PhaseSchedule.{name} must be NMPCWeights (got {getattr(self, name)!r})")
        for name in ("approach_offset", "follow_offset"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value)):
                raise ConfigError(f"PhaseSchedule.{name} must be a finite number of metres (got {value!r})")
        if not (isinstance(self.switch_time, int | float) and np.isfinite(self.switch_time) and self.switch_time > 0):
            raise ConfigError(f"PhaseSchedule.switch_time must be finite and > 0 s (got {self.switch_time!r})")

    @classmethod
    def constant(cls, weights: NMPCWeights) -> PhaseSchedule:
        """The same weights in both phases, no offset: the unscheduled NMPC."""
        return cls(weights, weights)

    @classmethod
    def from_vector(cls, x: np.ndarray, base: NMPCWeights, switch_time: float = APPROACH_TIME) -> PhaseSchedule:
        """The schedule of a search vector (:func:`vector_names`): per phase the natural-log factors on
        ``base``'s ``SEARCH_WEIGHTS``, then the distance offset [m]."""
        x = np.asarray(x, dtype=float)
        size = len(vector_names())
        if x.shape != (size,) or not np.all(np.isfinite(x)):
            raise ConfigError(f"schedule vector must hold {size} finite values {vector_names()} (got {x!r})")
        per = len(SEARCH_WEIGHTS) + 1
        phases = []
        for k in range(len(PHASES)):
            part = x[k * per:(k + 1) * per]
            changes = {n: getattr(base, n) * float(np.exp(f)) for n, f in zip(SEARCH_WEIGHTS, part[:-1], strict=True)}
            phases.append((base.with_changes(**changes), float(part[-1])))
        (approach, a_off), (follow, f_off) = phases
        return cls(approach, follow, a_off, f_off, switch_time)

    def to_dict(self) -> dict[str, Any]:
        """The runtime weights and offsets by phase (JSON-ready)."""
        return {"switch_time": self.switch_time,
                "approach": {**{n: getattr(self.approach, n) for n in RUNTIME_WEIGHTS}, "offset": self.approach_offset},
                "follow": {**{n: getattr(self.follow, n) for n in RUNTIME_WEIGHTS}, "offset": self.follow_offset}}

    @classmethod
    def from_dict(cls, data: dict[str, Any], base: NMPCWeights) -> PhaseSchedule:
        """Inverse of :meth:`to_dict`, the compiled weights taken from ``base``."""
        phases = {}
        for name in PHASES:
            entry = dict(data[name])
            offset = entry.pop("offset")
            if set(entry) != set(RUNTIME_WEIGHTS):
                raise ConfigError(f"schedule phase {name!r} must give {RUNTIME_WEIGHTS} and 'offset' "
                                  f"(got {sorted(entry)})")
            phases[name] = (base.with_changes(**entry), offset)
        return cls(phases["approach"][0], phases["follow"][0], phases["approach"][1], phases["follow"][1],
                   data["switch_time"])


def vector_names() -> tuple[str, ...]:
    """Names of the search vector's entries, per phase: ``log_<weight>`` for ``SEARCH_WEIGHTS``, ``offset``."""
    return tuple(f"{p}.{n}" for p in PHASES for n in (*(f"log_{w}" for w in SEARCH_WEIGHTS), "offset"))


class ScheduledNMPCPolicy(NMPCPolicy):
    """:class:`NMPCPolicy` whose runtime weights and desired distance follow a :class:`PhaseSchedule`.

    At the k-th decision of an episode (t = k T, T the control period), stage i of the horizon (at
    t + i dt) takes the approach phase's values if t + i dt < ``switch_time``, else the follow phase's.
    """

    def __init__(self, *args: Any, schedule: PhaseSchedule | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._steps = 0
        self._applied: int | None = None
        self.set_schedule(schedule if schedule is not None else PhaseSchedule.constant(self.ocp.weights))

    def set_schedule(self, schedule: PhaseSchedule) -> None:
        """Use ``schedule`` from the next decision on (its compiled weights checked against the OCP's)."""
        if not isinstance(schedule, PhaseSchedule):
            raise ConfigError(f"schedule must be a PhaseSchedule (got {schedule!r})")
        ocp = self.ocp
        # (N + 1, n_c) each: the terminal node keeps its own weights (NMPCWeights.terminal_velocity)
        self._phase_costs = [ocp.cost_parameters(schedule.approach), ocp.cost_parameters(schedule.follow)]
        self.schedule = schedule
        self._applied = None

    def reset(self, info: dict | None = None) -> None:
        super().reset(info)
        self._steps = 0
        self._applied = None

    def _apply(self) -> None:
        """Set the cost parameters and desired distance of this decision's stages (when they change)."""
        ocp = self.ocp
        n = ocp.options.horizon
        t = self._steps * self.config.control_period + np.arange(n + 1) * ocp.options.dt
        approach = t < self.schedule.switch_time
        count = int(np.count_nonzero(approach))
        if count == self._applied:
            return
        cs = np.where(approach[:, None], self._phase_costs[0], self._phase_costs[1])
        offsets = np.where(approach, self.schedule.approach_offset, self.schedule.follow_offset)
        self.set_weights(cs, target_distance=self.scenario.d_target + offsets)
        self._applied = count

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset({"scenario": self.scenario})
        self._apply()
        self._steps += 1
        return super().predict(observation, state, None, deterministic)


SEARCH_ENV = "UAVPerception/FollowRandom-v0"
"""The env of the first search: :func:`searched_schedule`'s default."""


def searched_schedule(env_id: str | None = SEARCH_ENV) -> PhaseSchedule:
    """The best schedule of the CMA-ES search on ``env_id`` (``results/schedule_search/<env>/best.json``)
    on the ``follower_view`` weights of ``nmpc_offset_free_view``: the ``nmpc_schedule`` policy.

    Raises:
        ConfigError: ``env_id`` has no searched schedule (the ids of :data:`SEARCHED` have one); a
            schedule is searched per env and is not carried over to another.
    """
    if env_id not in SEARCHED:
        raise ConfigError(f"no searched schedule for env {env_id!r}: nmpc_schedule runs on {sorted(SEARCHED)} "
                          f"(search one with bench/schedule_search.py --env {env_id})")
    return PhaseSchedule.from_dict(SEARCHED[env_id], follower_view())


SEARCHED: dict[str, dict[str, Any]] = {
    "UAVPerception/FollowRandom-v0": {
        "switch_time": 1.5,
        "approach": {"target_distance": 1.875745213787051, "centering": 33.44557776491036, "centering_rate": 10.0,
            "velocity": 0.137069561067676, "fov_horizontal": 1000.0, "fov_vertical": 1000.0, "obstacle": 10000.0,
            "offset": 0.6642848937730426},
        "follow": {"target_distance": 1.2768698579107705, "centering": 61.936089004556635, "centering_rate": 10.0,
            "velocity": 0.1315877978252315, "fov_horizontal": 1000.0, "fov_vertical": 1000.0, "obstacle": 10000.0,
            "offset": -0.1892570169071344},
    },
    "UAVPerception/FollowObstaclesRandom-v0": {
        "switch_time": 1.5,
        "approach": {"target_distance": 2.162668641381658, "centering": 55.75472890567169, "centering_rate": 10.0,
            "velocity": 0.05249756754788675, "fov_horizontal": 1000.0, "fov_vertical": 1000.0,
            "obstacle": 10000.0, "offset": -0.1894170615449211},
        "follow": {"target_distance": 2.643010735919023, "centering": 14.707649731975426, "centering_rate": 10.0,
            "velocity": 0.41321986594654503, "fov_horizontal": 1000.0, "fov_vertical": 1000.0,
            "obstacle": 10000.0, "offset": -0.3954800448718507},
    },
}
"""Env id -> the ``schedule`` entry of that env's ``best.json`` (:meth:`PhaseSchedule.to_dict`)."""


NAMED_SCHEDULES = {"nmpc_schedule": searched_schedule}
"""Named policies built on a schedule (``training.config.NMPC_BASES``): name -> the schedule's preset,
called with the env id the policy runs on."""
