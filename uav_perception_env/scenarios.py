"""Scenarios of chapter 5 as data: target motion, obstacles, reference, start, limits.

Task variants are configurations of one env, not subclasses. A :class:`Scenario` is a
concrete episode layout; a :class:`Randomization` turns it into a distribution that the
env samples from at every reset with its own ``np_random``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import ConfigError, require
from .motion import BodyPath, constant_velocity, waypoints
from .named import resolve_named
from .rng import draw_uniform

TASKS = ("follow", "track")
MAX_OBSTACLE_DRAWS = 20
_T0 = np.zeros(1)  # the knot time of a drawn obstacle (read-only, shared)
_T0.setflags(write=False)


@dataclass(frozen=True, eq=False)
class Scenario:
    """One episode layout.

    Attributes:
        name: identifier.
        task: ``"follow"`` (keep a distance to the target, section 5.2) or ``"track"``
            (follow ``reference`` while keeping the target in view, section 5.3).
        duration: episode length [s]; the env truncates after it.
        start_position: UAV start [m]; it starts hovering, level.
        start_yaw: UAV start yaw [rad]; ``None`` faces the target (section 5.2).
        target: target UAV motion (also an obstacle, section 4.3.5).
        obstacles: obstacle motions, point obstacles (section 4.2).
        reference: position reference, ``None`` for follow tasks (v_ref = a_ref = 0 then).
        d_min: minimum safe distance to obstacles and target [m] (eq. 4.8).
        d_target: desired distance to the target [m] (eq. 4.26), > d_min.
        collision_distance: a distance below this to any body is a collision [m].
        arena_low, arena_high: the episode terminates outside this box [m].
        randomization: how the randomized variant perturbs this layout, or ``None``.
    """

    name: str
    task: str
    duration: float
    start_position: tuple[float, float, float]
    target: BodyPath
    obstacles: tuple[BodyPath, ...] = ()
    reference: BodyPath | None = None
    start_yaw: float | None = None
    d_min: float = 0.5
    d_target: float = 1.0
    collision_distance: float = 0.25
    arena_low: tuple[float, float, float] = (-15.0, -15.0, -10.0)
    arena_high: tuple[float, float, float] = (15.0, 15.0, 10.0)
    randomization: Randomization | None = None

    def __post_init__(self) -> None:
        require(self.task in TASKS, "Scenario.task", f"one of {TASKS}", self.task)
        require(np.isfinite(self.duration) and self.duration > 0, "Scenario.duration", "finite and > 0 s",
                self.duration)
        start = np.asarray(self.start_position, dtype=float)
        require(start.shape == (3,) and bool(np.all(np.isfinite(start))), "Scenario.start_position",
                "a finite 3-vector", self.start_position)
        if not isinstance(self.target, BodyPath):
            raise ConfigError(f"Scenario.target must be a BodyPath (got {type(self.target).__name__})")
        for i, obs in enumerate(self.obstacles):
            if not isinstance(obs, BodyPath):
                raise ConfigError(f"Scenario.obstacles[{i}] must be a BodyPath (got {type(obs).__name__})")
        if self.reference is not None and not isinstance(self.reference, BodyPath):
            raise ConfigError(f"Scenario.reference must be a BodyPath or None (got {type(self.reference).__name__})")
        require(self.task != "track" or self.reference is not None, "Scenario.reference",
                "a BodyPath for task 'track'", self.reference)
        require(self.start_yaw is None or np.isfinite(self.start_yaw), "Scenario.start_yaw",
                "finite or None", self.start_yaw)
        require(self.d_min > 0, "Scenario.d_min", "> 0 m", self.d_min)
        require(self.d_target > self.d_min, "Scenario.d_target", f"> d_min = {self.d_min} m", self.d_target)
        require(0 < self.collision_distance < self.d_min, "Scenario.collision_distance",
                f"in (0, d_min = {self.d_min}) m", self.collision_distance)
        lo, hi = np.asarray(self.arena_low, float), np.asarray(self.arena_high, float)
        require(lo.shape == (3,) and hi.shape == (3,) and bool(np.all(lo < hi)), "Scenario.arena_low/high",
                "3-vectors with low < high", (self.arena_low, self.arena_high))
        self._require_start_in_arena(start)

    def _require_start_in_arena(self, start: np.ndarray) -> None:
        lo, hi = np.asarray(self.arena_low, float), np.asarray(self.arena_high, float)
        require(bool(np.all((start > lo) & (start < hi))), "Scenario.start_position",
                f"inside the arena {self.arena_low}..{self.arena_high}", self.start_position)

    def _drawn(self, start: np.ndarray, target: BodyPath, obstacles: tuple[BodyPath, ...]) -> Scenario:
        """This layout with a drawn start, target and obstacles and no randomization, as ``replace``
        builds it; only the start can leave what ``__post_init__`` checked (the arena), and only that
        is checked again (a vector env draws one per episode)."""
        drawn = object.__new__(Scenario)
        drawn.__dict__.update(self.__dict__)
        drawn.__dict__.update(start_position=tuple(start), target=target, obstacles=obstacles, randomization=None,
                              name=self.name + "-sample")
        drawn._require_start_in_arena(start)
        return drawn

    @property
    def max_obstacles(self) -> int:
        """Largest obstacle count this scenario (or its randomization) can produce."""
        n = len(self.obstacles)
        if self.randomization is not None:
            n = max(n, self.randomization.obstacle_count[1])
        return n

    def initial_yaw(self) -> float:
        """Start yaw: ``start_yaw`` or facing the target's start position."""
        if self.start_yaw is not None:
            return float(self.start_yaw)
        rel = self.target.state(0.0)[0] - np.asarray(self.start_position)
        return float(np.arctan2(rel[1], rel[0]))

    def sample(self, rng: np.random.Generator) -> Scenario:
        """A concrete layout for one episode: itself, or a draw from its randomization."""
        if self.randomization is None:
            return self
        return self.randomization.apply(self, rng)


@dataclass(frozen=True)
class Randomization:
    """Distribution over layouts around a base scenario.

    Attributes:
        start_jitter: uniform jitter of the start position per axis [m] (z kept).
        target_jitter: uniform jitter of every target knot per horizontal axis [m].
        obstacle_count: (low, high) inclusive number of crossing obstacles.
        obstacle_speed: (low, high) crossing speed [m/s].
        crossing_window: (low, high) fraction of the duration at which an obstacle
            crosses the path the UAV is expected to fly (the target's, or the reference).
        crossing_lag: the crossing point is where the target was this long before [s]
            (the follower trails its target), 0 for track tasks.
    """

    start_jitter: float = 0.3
    target_jitter: float = 0.5
    obstacle_count: tuple[int, int] = (0, 0)
    obstacle_speed: tuple[float, float] = (0.3, 0.8)
    crossing_window: tuple[float, float] = (0.2, 0.8)
    crossing_lag: float = 1.0

    def __post_init__(self) -> None:
        require(self.start_jitter >= 0, "Randomization.start_jitter", ">= 0 m", self.start_jitter)
        require(self.target_jitter >= 0, "Randomization.target_jitter", ">= 0 m", self.target_jitter)
        for name in ("obstacle_count", "obstacle_speed", "crossing_window"):
            require(np.shape(getattr(self, name)) == (2,), f"Randomization.{name}", "a (low, high) pair",
                    getattr(self, name))
        lo, hi = self.obstacle_count
        require(0 <= lo <= hi and all(isinstance(n, int | np.integer) for n in (lo, hi)),
                "Randomization.obstacle_count", "(low, high) integers with 0 <= low <= high", self.obstacle_count)
        s_lo, s_hi = self.obstacle_speed
        require(0 < s_lo <= s_hi, "Randomization.obstacle_speed", "(low, high) with 0 < low <= high",
                self.obstacle_speed)
        w_lo, w_hi = self.crossing_window
        require(0 <= w_lo <= w_hi <= 1, "Randomization.crossing_window", "within [0, 1], low <= high",
                self.crossing_window)
        require(self.crossing_lag >= 0, "Randomization.crossing_lag", ">= 0 s", self.crossing_lag)

    def apply(self, base: Scenario, rng: np.random.Generator) -> Scenario:
        start = np.asarray(base.start_position, float).copy()
        start[:2] += draw_uniform(rng, -self.start_jitter, self.start_jitter, 2)
        jitter = np.zeros((base.target.num_knots, 3))
        jitter[:, :2] = draw_uniform(rng, -self.target_jitter, self.target_jitter, (base.target.num_knots, 2))
        target = BodyPath.from_valid_arrays(base.target.times, base.target.positions + jitter,
                                            base.target.velocities)
        guide = base.reference if base.task == "track" else target
        lag = 0.0 if base.task == "track" else self.crossing_lag
        count = int(rng.integers(self.obstacle_count[0], self.obstacle_count[1] + 1))
        obstacles = []
        for _ in range(count):
            # Redraw (a bounded number of times) obstacles that start on top of the UAV.
            for _attempt in range(MAX_OBSTACLE_DRAWS):
                t_cross = draw_uniform(rng, *self.crossing_window) * base.duration
                point = guide.state(max(t_cross - lag, 0.0))[0]
                heading = draw_uniform(rng, 0, 2 * np.pi)
                speed = draw_uniform(rng, *self.obstacle_speed)
                velocity = speed * np.array([np.cos(heading), np.sin(heading), 0.0])
                position = point - velocity * t_cross
                if np.linalg.norm(position - start) > 2.0 * base.d_min:
                    break
            # constant_velocity(position, velocity), from arrays that are finite by construction
            obstacles.append(BodyPath.from_valid_arrays(_T0, position[None], velocity[None]))
        # The drawn layout is concrete: it carries no randomization of its own.
        return base._drawn(start, target, tuple(obstacles))


# ---- chapter 5 layouts -------------------------------------------------------------

def follow() -> Scenario:
    """Follower, section 5.2.1 (fig. 5.1-5.3): the target moves quickly from (4, 0, 1) to
    (0, -4, 1) while the UAV, hovering at (0, 0, 1) and facing it, keeps it in view."""
    return Scenario(
        name="follow",
        task="follow",
        duration=8.0,
        start_position=(0.0, 0.0, 1.0),
        target=waypoints([[4.0, 0.0, 1.0], [0.0, -4.0, 1.0]], [1.0, 4.0]),
        d_min=0.5,
        d_target=1.0,
    )


def follow_obstacles() -> Scenario:
    """Follower among obstacles, section 5.2.2 (fig. 5.4-5.6): UAV at (0, 0, 0), target from
    (2, 2, 0), two obstacles crossing the way, d_min = 1, 12 s, the target hovers from 10 s.

    The thesis keeps d_target = 1 = d_min, which puts the desired distance on the constraint
    boundary; we take d_target = 1.5 (> d_min, as section 4.3.5 asks).
    """
    return Scenario(
        name="follow_obstacles",
        task="follow",
        duration=12.0,
        start_position=(0.0, 0.0, 0.0),
        target=waypoints(
            [[2.0, 2.0, 0.0], [4.0, 4.5, 0.0], [7.0, 5.0, 0.0], [9.0, 3.0, 0.0]], [0.5, 4.0, 7.0, 10.0]
        ),
        obstacles=(
            constant_velocity([4.5, 1.5, 0.0], [-0.35, 0.35, 0.0]),
            constant_velocity([8.5, 7.0, 0.0], [-0.3, -0.35, 0.0]),
        ),
        d_min=1.0,
        d_target=1.5,
        randomization=None,
    )


def track_trajectory() -> Scenario:
    """Trajectory tracking, section 5.3 (fig. 5.7-5.8): track (0, 0, 0) -> (4, 2, 0) while
    another UAV flying near (2, 2, 0) stays in view; the straight path passes it closer
    than d_min = 1, so the NMPC must deviate."""
    return Scenario(
        name="track_trajectory",
        task="track",
        duration=10.0,
        start_position=(0.0, 0.0, 0.0),
        target=waypoints([[2.0, 2.0, 0.0], [2.2, 2.1, 0.0], [2.0, 2.0, 0.0]], [0.0, 5.0, 10.0]),
        reference=waypoints([[0.0, 0.0, 0.0], [4.0, 2.0, 0.0]], [0.0, 7.0]),
        d_min=1.0,
        d_target=1.5,
    )


FOLLOW_RANDOMIZATION = Randomization(obstacle_count=(0, 2))
OBSTACLE_RANDOMIZATION = Randomization(obstacle_count=(1, 4))
TRACK_RANDOMIZATION = Randomization(target_jitter=0.3, obstacle_count=(0, 2), crossing_lag=0.0)


def randomized(base: Scenario, randomization: Randomization) -> Scenario:
    """``base`` with a randomization attached (a distribution over layouts)."""
    return replace(base, name=base.name + "_random", randomization=randomization)


SCENARIOS = {
    "follow": follow,
    "follow_obstacles": follow_obstacles,
    "track_trajectory": track_trajectory,
    "follow_random": lambda: randomized(follow(), FOLLOW_RANDOMIZATION),
    "follow_obstacles_random": lambda: randomized(follow_obstacles(), OBSTACLE_RANDOMIZATION),
    "track_trajectory_random": lambda: randomized(track_trajectory(), TRACK_RANDOMIZATION),
}


def get_scenario(scenario: str | Scenario) -> Scenario:
    """A scenario by name (see ``SCENARIOS``) or the given :class:`Scenario`."""
    return resolve_named(scenario, Scenario, "scenario", SCENARIOS)

