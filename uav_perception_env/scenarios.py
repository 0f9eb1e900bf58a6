"""Scenarios of chapter 5 as data: target motion, obstacles, reference, start, limits.

Task variants are configurations of one env, not subclasses. A :class:`Scenario` is a
concrete episode layout; a :class:`Randomization` turns it into a distribution that the
env samples from at every reset with its own ``np_random``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numba
import numpy as np

from .errors import ConfigError, require
from .motion import BodyPath, constant_velocity, path_state, waypoints
from .named import resolve_named

TASKS = ("follow", "track")
MAX_OBSTACLE_DRAWS = 20
_T0 = np.zeros(1)  # the knot time of a drawn obstacle (read-only, shared)
_T0.setflags(write=False)
_NEAR = 1e-9  # relative band around the obstacles' minimum start distance decided with np.linalg.norm


def unit_to_range(u: np.ndarray | float, low: float, high: float) -> np.ndarray | float:
    """Uniform draws in [low, high) from unit draws ``u`` = ``rng.random(...)``, as ``rng.uniform`` computes
    them: ``low + (high - low) * u``, the same bits (a test holds the two equal)."""
    return low + (high - low) * u


def facing_yaw(target: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Yaw [rad] that faces ``target`` from ``start`` (arrays (..., 3)): the start yaw of section 5.2."""
    rel = target - start
    return np.arctan2(rel[..., 1], rel[..., 0])


@numba.njit(cache=True)
def _path_positions(times, positions, velocities, which, ts, out):
    """Position at time ``ts[i]`` of the path with knot times ``times`` (M,), knot velocities ``velocities``
    (M, 3) and knot positions ``positions[which[i]]`` (P, M, 3) into ``out[i]``:
    :func:`~uav_perception_env.motion.path_state`, compiled without fastmath, the same bits as ``BodyPath.state``."""
    m = times.shape[0]
    t_knots, p_knots, v_knots = np.empty((1, 1, m)), np.empty((1, 1, m, 3)), np.empty((1, 1, m, 3))
    t_knots[0, 0] = times
    v_knots[0, 0] = velocities
    body = np.empty(9)
    for i in range(ts.shape[0]):
        p_knots[0, 0] = positions[which[i]]
        path_state(t_knots, p_knots, v_knots, 0, 0, m, ts[i], body)
        out[i, 0], out[i, 1], out[i, 2] = body[0], body[1], body[2]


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
        builds it, not validated again: only the start can leave what ``__post_init__`` checked (the arena),
        which the caller checks (:meth:`Layouts.scenarios`, for all worlds at once)."""
        drawn = object.__new__(Scenario)
        drawn.__dict__.update(self.__dict__)
        drawn.__dict__.update(start_position=tuple(start), target=target, obstacles=obstacles, randomization=None,
                              name=self.name + "-sample")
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
        return float(facing_yaw(self.target.state(0.0)[0], np.asarray(self.start_position)))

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
        """One layout drawn from ``rng``: :meth:`draw` for one world."""
        return self.draw(base, [rng])[0].scenarios(base)[0]

    def draw(self, base: Scenario, rngs: Sequence[np.random.Generator], trailing: int = 0
             ) -> tuple[Layouts, np.ndarray]:
        """The layouts of len(rngs) worlds, world w's from ``rngs[w]``, and then ``trailing`` unit draws of each
        world for the caller (the realism's), as (layouts, (W, trailing) array).

        Each world consumes its generator as one draw after the other would: the start jitter (2), the
        target jitter (M knots x 2), the obstacle count (``rng.integers``), per obstacle the crossing time,
        heading and speed (redrawn while the obstacle would start within 2 d_min of the UAV, at most
        MAX_OBSTACLE_DRAWS times), then the trailing draws. Unit draws are consecutive doubles of the
        stream, so each world calls its generator three times in the common case (no redraw) and the
        arithmetic runs for all worlds at once; the numbers are those of one scalar draw after the other.
        """
        num, m, high = len(rngs), base.target.num_knots, self.obstacle_count[1]
        head = np.empty((num, 2 + 2 * m))
        counts = np.empty(num, dtype=np.int64)
        stream = _Stream(num, 3 * high + trailing)  # each world's draws after its count: triples, then trailing
        for w, rng in enumerate(rngs):
            rng.random(out=head[w])
            counts[w] = rng.integers(self.obstacle_count[0], high + 1)
            stream.draw(w, rng, 3 * int(counts[w]) + trailing)
        start = np.empty((num, 3))
        start[:] = base.start_position
        start[:, :2] += unit_to_range(head[:, :2], -self.start_jitter, self.start_jitter)
        jitter = np.zeros((num, m, 3))
        jitter[:, :, :2] = unit_to_range(head[:, 2:].reshape(num, m, 2), -self.target_jitter, self.target_jitter)
        target = base.target.positions + jitter
        target.setflags(write=False)
        if base.task == "track":  # the obstacles cross the reference, which is not drawn
            ref = base.reference
            guide, lag = (ref.times, ref.positions[None], ref.velocities), 0.0
        else:
            guide, lag = (base.target.times, target, base.target.velocities), self.crossing_lag
        candidates = _ObstacleCandidates(self, base, guide, lag, start)
        accept, position, velocity = candidates.evaluate(stream.values)
        chosen = np.zeros((num, high), dtype=np.int64)
        ours = np.empty((num, trailing))
        for w, rng in enumerate(rngs):
            j = 0  # the next triple of world w's stream
            for l in range(int(counts[w])):
                for _attempt in range(MAX_OBSTACLE_DRAWS):
                    if 3 * (j + 1) > stream.length[w]:  # more redraws than drawn for: draw on, as the scalar loop
                        stream.draw(w, rng, 3 * (j + 1) - stream.length[w])
                        accept, position, velocity = candidates.evaluate(stream.values)
                    j += 1
                    if accept[w][j - 1]:
                        break
                chosen[w, l] = j - 1
            if stream.length[w] < 3 * j + trailing:
                stream.draw(w, rng, 3 * j + trailing - stream.length[w])
            ours[w] = stream.values[w, 3 * j:3 * j + trailing]
        has = np.arange(high) < counts[:, None]
        rows = np.arange(num)[:, None]
        positions = np.where(has[..., None], position[rows, chosen], 0.0)
        obstacle_velocities = np.where(has[..., None], velocity[rows, chosen], 0.0)
        if base.start_yaw is None:
            target_start = np.empty((num, 3))
            _path_positions(base.target.times, target, base.target.velocities, np.arange(num), np.zeros(num),
                            target_start)
            yaw = facing_yaw(target_start, start)
        else:
            yaw = np.full(num, float(base.start_yaw))
        return Layouts(start, target, counts, positions, obstacle_velocities, yaw), ours


class _Stream:
    """Unit draws of W worlds, world w's in row w (its first ``length[w]``), widened when a world draws on."""

    def __init__(self, num: int, width: int) -> None:
        self.values = np.full((num, width), 0.5)  # past a world's length: placeholders, never used
        self.length = [0] * num

    def draw(self, w: int, rng: np.random.Generator, n: int) -> None:
        """Append world w's next ``n`` unit draws."""
        end = self.length[w] + n
        if end > self.values.shape[1]:
            self.values = np.concatenate([self.values, np.full((self.values.shape[0], end - self.values.shape[1]),
                                                               0.5)], axis=1)
        rng.random(out=self.values[w, self.length[w]:end])
        self.length[w] = end


class _ObstacleCandidates:
    """The obstacle each triple (crossing time, heading, speed) of unit draws gives, and whether it starts far
    enough from the UAV, for every whole triple of the worlds' streams at once (the same arithmetic as one
    scalar draw: elementwise, and the path compiled without fastmath)."""

    def __init__(self, randomization: Randomization, base: Scenario, guide: tuple, lag: float,
                 start: np.ndarray) -> None:
        self.r, self.duration, self.guide, self.lag, self.start = randomization, base.duration, guide, lag, start
        self.min_distance = 2.0 * base.d_min

    def evaluate(self, values: np.ndarray) -> tuple[list[list[bool]], np.ndarray, np.ndarray]:
        """For each world (row of ``values``) and triple: accepted (lists), start position and velocity (W, J, 3)."""
        r = self.r
        num, n = values.shape[0], values.shape[1] // 3
        u = values[:, :3 * n].reshape(num, n, 3)
        t_cross = unit_to_range(u[..., 0], *r.crossing_window) * self.duration
        heading = unit_to_range(u[..., 1], 0, 2 * np.pi)
        speed = unit_to_range(u[..., 2], *r.obstacle_speed)
        which = np.zeros(num * n, dtype=np.int64) if self.guide[1].shape[0] == 1 else np.repeat(np.arange(num), n)
        points = np.empty((num * n, 3))
        _path_positions(*self.guide, which, np.maximum(t_cross - self.lag, 0.0).ravel(), points)
        direction = np.zeros((num, n, 3))
        np.cos(heading, out=direction[..., 0])
        np.sin(heading, out=direction[..., 1])
        velocity = speed[..., None] * direction
        position = points.reshape(num, n, 3) - velocity * t_cross[..., None]
        offset = position - self.start[:, None]
        distance = np.sqrt(np.einsum("wjk,wjk->wj", offset, offset))
        accept = distance > self.min_distance
        # The scalar draw tests np.linalg.norm (a BLAS dot, its own rounding): within a few ulp of the bound,
        # decide as it does.
        near = np.abs(distance - self.min_distance) <= _NEAR * self.min_distance
        if near.any():
            for w, j in zip(*np.nonzero(near), strict=True):
                accept[w, j] = np.linalg.norm(offset[w, j]) > self.min_distance
        return accept.tolist(), position, velocity


@dataclass(frozen=True, eq=False)
class Layouts:
    """Layouts drawn for W worlds (:meth:`Randomization.draw`), as arrays.

    Attributes:
        start: UAV start positions [m], (W, 3).
        target: the target's knot positions [m], (W, M, 3) (its knot times and velocities are the base's).
        obstacle_counts: obstacles drawn per world, (W,).
        obstacle_positions, obstacle_velocities: start position [m] and velocity [m/s] of obstacle l of
            world w at [w, l] (zero past the world's count), (W, L, 3).
        yaw: start yaw [rad], (W,).
    """

    start: np.ndarray
    target: np.ndarray
    obstacle_counts: np.ndarray
    obstacle_positions: np.ndarray
    obstacle_velocities: np.ndarray
    yaw: np.ndarray

    def scenarios(self, base: Scenario) -> list[Scenario]:
        """The drawn layouts as scenarios (no randomization of their own), built without validating again
        what the draw keeps valid; only the start can leave the arena, and that is checked (all at once)."""
        lo, hi = np.asarray(base.arena_low, float), np.asarray(base.arena_high, float)
        inside = np.all((self.start > lo) & (self.start < hi), axis=1)
        if not inside.all():
            base._require_start_in_arena(self.start[np.flatnonzero(~inside)[0]])
        times, velocities = base.target.times, base.target.velocities
        positions, obstacle_velocities = self.obstacle_positions, self.obstacle_velocities
        positions.setflags(write=False)
        obstacle_velocities.setflags(write=False)
        out = []
        for w, count in enumerate(self.obstacle_counts.tolist()):
            target = BodyPath.from_valid_arrays(times, self.target[w], velocities)
            # constant_velocity(position, velocity), from arrays that are finite by construction
            obstacles = tuple(BodyPath.from_valid_arrays(_T0, positions[w, l:l + 1], obstacle_velocities[w, l:l + 1])
                              for l in range(count))
            out.append(base._drawn(self.start[w], target, obstacles))
        return out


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

