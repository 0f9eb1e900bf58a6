"""Scenarios of chapter 5 as data: target motion, obstacles, reference, start, limits.

Task variants are configurations of one env, not subclasses. A :class:`Scenario` is a
concrete episode layout; a :class:`Randomization` turns it into a distribution that the
env samples from at every reset with its own ``np_random``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numba
import numpy as np

from .errors import ConfigError, require
from .motion import BodyPath, constant_velocity, path_state, waypoints
from .named import resolve_named
from .rng import bitgen_addresses, bitgen_double, bitgen_integer

TASKS = ("follow", "track")
MAX_OBSTACLE_DRAWS = 20
MAX_OBSTACLES = 2**31  # obstacle_count's bound (its draw takes 32-bit integers, rng.bitgen_integer)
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
        drawn.__dict__.update(self._drawn_fields())
        drawn.__dict__.update(start_position=tuple(start), target=target, obstacles=obstacles)
        return drawn

    def _drawn_fields(self) -> dict:
        """The fields of a layout drawn from this one (:meth:`_drawn`) before its start, target and obstacles are
        set: this one's, with no randomization and the name of a sample."""
        fields = self.__dict__.copy()
        fields.update(randomization=None, name=self.name + "-sample")
        return fields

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
        require(0 <= lo <= hi < MAX_OBSTACLES and all(isinstance(n, int | np.integer) for n in (lo, hi)),
                "Randomization.obstacle_count", f"(low, high) integers with 0 <= low <= high < {MAX_OBSTACLES}",
                self.obstacle_count)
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
        MAX_OBSTACLE_DRAWS times), then the trailing draws. The generator calls and the arithmetic are compiled,
        for all worlds in one call (:func:`_draw_heads`, :func:`_place_obstacles`, the generators' own C
        functions, :mod:`~uav_perception_env.rng`); a world whose redraws outrun the doubles drawn up front draws
        on (rare). The numbers are those of one scalar draw after the other, bit for bit.
        """
        num, m, high = len(rngs), base.target.num_knots, self.obstacle_count[1]
        bitgens = bitgen_addresses(rngs)
        start, target = np.empty((num, 3)), np.empty((num, m, 3))
        counts, length = np.empty(num, dtype=np.int64), np.empty(num, dtype=np.int64)
        values = np.empty((num, 3 * high + trailing))  # each world's draws after its count: triples, then trailing
        target_start = np.empty((num, 3))
        _draw_heads(bitgens, np.asarray(base.start_position, dtype=np.float64), self.start_jitter,
                    base.target.times, base.target.positions, base.target.velocities, self.target_jitter,
                    self.obstacle_count[0], high, trailing, start, target, target_start, counts, values, length)
        target.setflags(write=False)
        if base.task == "track":  # the obstacles cross the reference, which is not drawn
            ref = base.reference
            guide, lag = (ref.times, ref.positions[None], ref.velocities), 0.0
        else:
            guide, lag = (base.target.times, target, base.target.velocities), self.crossing_lag
        positions, velocities = np.zeros((num, high, 3)), np.zeros((num, high, 3))
        used, status = np.empty(num, dtype=np.int64), np.empty(num, dtype=np.int64)
        near = np.empty((num, 3))  # the offset of a candidate that the compiled test cannot decide
        decided = np.zeros((num, 0), dtype=np.int8)
        window = (float(self.crossing_window[0]), float(self.crossing_window[1]), float(base.duration))
        speed = (float(self.obstacle_speed[0]), float(self.obstacle_speed[1]))
        while True:
            _place_obstacles(values, length, counts, start, *guide, guide[1].shape[0] > 1, *window, *speed, lag,
                             2.0 * base.d_min, _NEAR, decided, MAX_OBSTACLE_DRAWS, positions, velocities, used, status,
                             near)
            if not status.any():
                break
            for w in np.flatnonzero(status).tolist():
                if status[w] == _DRAW_ON:  # up to the next triple, as the scalar loop draws on
                    end = 3 * int(used[w]) + 3
                    values, decided = _widen(values, decided, end)
                    rngs[w].random(out=values[w, length[w]:end])
                    length[w] = end
                else:  # _UNDECIDED: the scalar draw tests np.linalg.norm (a BLAS dot, its own rounding)
                    j = int(used[w])
                    values, decided = _widen(values, decided, values.shape[1])
                    decided[w, j] = 1 if np.linalg.norm(near[w]) > 2.0 * base.d_min else -1
        short = 3 * used + trailing - length
        for w in np.flatnonzero(short > 0).tolist():  # the trailing draws past the stream: draw on
            values, decided = _widen(values, decided, int(length[w] + short[w]))
            rngs[w].random(out=values[w, length[w]:length[w] + short[w]])
        ours = np.take_along_axis(values, 3 * used[:, None] + np.arange(trailing), axis=1)
        if base.start_yaw is None:
            yaw = facing_yaw(target_start, start)
        else:
            yaw = np.full(num, float(base.start_yaw))
        return Layouts(start, target, counts, positions, velocities, yaw), ours


_DRAW_ON, _UNDECIDED = 1, 2  # _place_obstacles' status of a world: it needs another triple, a test decided


def _widen(values: np.ndarray, decided: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """``values`` (W, N) widened to at least ``width`` columns and ``decided`` (W, J) to its triples (J = N // 3),
    the new entries 0."""
    if width > values.shape[1]:
        values = np.concatenate([values, np.zeros((values.shape[0], width - values.shape[1]))], axis=1)
    triples = values.shape[1] // 3 + 1
    if decided.shape[1] < triples:
        decided = np.concatenate([decided, np.zeros((decided.shape[0], triples - decided.shape[1]), np.int8)], axis=1)
    return values, decided


@numba.njit(cache=True, nogil=True)
def _draw_heads(bitgens, base_start, start_jitter, times, base_target, velocities, target_jitter, count_low,
                count_high, trailing, start, target, target_start, counts, values, length):
    """Each world's first draws from its generator (``bitgens``, :func:`~uav_perception_env.rng.bitgen_addresses`),
    one after the other as :meth:`Randomization.draw` describes: the start jitter into ``start``, the target
    jitter into ``target`` (the base knots plus ``low + (high - low) u``, as ``rng.uniform`` computes it; z
    plus 0), the obstacle count, then 3 doubles per obstacle and ``trailing`` into ``values`` (``length``);
    ``target_start`` the drawn target's position at t = 0 (``path_state``, for the start yaw)."""
    m = times.shape[0]
    t_knots, p_knots, v_knots = np.empty((1, 1, m)), np.empty((1, 1, m, 3)), np.empty((1, 1, m, 3))
    t_knots[0, 0] = times
    v_knots[0, 0] = velocities
    body = np.empty(9)
    lo_s, hi_s, lo_t, hi_t = -start_jitter, start_jitter, -target_jitter, target_jitter
    for w in range(bitgens.shape[0]):
        g = bitgens[w]
        for a in range(2):
            start[w, a] = base_start[a] + (lo_s + (hi_s - lo_s) * bitgen_double(g))
        start[w, 2] = base_start[2]
        for k in range(m):
            for a in range(2):
                target[w, k, a] = base_target[k, a] + (lo_t + (hi_t - lo_t) * bitgen_double(g))
            target[w, k, 2] = base_target[k, 2] + 0.0
        counts[w] = bitgen_integer(g, count_low, count_high)
        n = 3 * counts[w] + trailing
        for i in range(n):
            values[w, i] = bitgen_double(g)
        length[w] = n
        p_knots[0, 0] = target[w]
        path_state(t_knots, p_knots, v_knots, 0, 0, m, 0.0, body)
        target_start[w, 0], target_start[w, 1], target_start[w, 2] = body[0], body[1], body[2]


@numba.njit(cache=True, nogil=True)
def _place_obstacles(values, length, counts, start, times, guide, velocities, per_world, window_low, window_high,
                     duration, speed_low, speed_high, lag, min_distance, near, decided, max_draws, positions,
                     obstacle_velocities, used, status, offset_out):
    """Each world's obstacles from its triples of unit draws (``values[w, :length[w]]``), one after the other:
    crossing time, heading, speed, the obstacle crossing the guide path (the world's drawn target if
    ``per_world``, else ``guide[0]``) where it was ``lag`` earlier; accepted if it starts farther than
    ``min_distance`` from the UAV, else the next triple (at most ``max_draws`` per obstacle; the last is kept).
    The arithmetic of one scalar draw, elementwise, without fastmath (cos and sin are libm's, as NumPy's).

    Writes ``positions``, ``obstacle_velocities`` (slot l of world w, the others left), ``used`` (triples taken)
    and ``status``: 0 done; ``_DRAW_ON`` if a world needs a triple it has not drawn; ``_UNDECIDED`` if a distance
    lies within ``near`` (relative) of the bound and ``decided[w, j]`` (+1 accept, -1 reject) does not say,
    its offset in ``offset_out[w]``: the caller decides as the scalar draw did and calls again."""
    m = times.shape[0]
    t_knots, p_knots, v_knots = np.empty((1, 1, m)), np.empty((1, 1, m, 3)), np.empty((1, 1, m, 3))
    t_knots[0, 0] = times
    v_knots[0, 0] = velocities
    body = np.empty(9)
    two_pi = 2 * np.pi
    for w in range(values.shape[0]):
        p_knots[0, 0] = guide[w if per_world else 0]
        status[w] = 0
        j = 0
        for l in range(counts[w]):
            for _attempt in range(max_draws):
                if 3 * (j + 1) > length[w]:
                    status[w] = _DRAW_ON
                    break
                t_cross = (window_low + (window_high - window_low) * values[w, 3 * j]) * duration
                heading = 0.0 + (two_pi - 0.0) * values[w, 3 * j + 1]
                speed = speed_low + (speed_high - speed_low) * values[w, 3 * j + 2]
                t = t_cross - lag
                path_state(t_knots, p_knots, v_knots, 0, 0, m, t if (t >= 0.0 or t != t) else 0.0, body)
                vx, vy, vz = speed * math.cos(heading), speed * math.sin(heading), speed * 0.0
                px, py, pz = body[0] - vx * t_cross, body[1] - vy * t_cross, body[2] - vz * t_cross
                ox, oy, oz = px - start[w, 0], py - start[w, 1], pz - start[w, 2]
                distance = math.sqrt(ox * ox + oy * oy + oz * oz)
                verdict = decided[w, j] if j < decided.shape[1] else 0
                if verdict == 0 and abs(distance - min_distance) <= near * min_distance:
                    status[w] = _UNDECIDED
                    offset_out[w, 0], offset_out[w, 1], offset_out[w, 2] = ox, oy, oz
                    break
                positions[w, l, 0], positions[w, l, 1], positions[w, l, 2] = px, py, pz
                obstacle_velocities[w, l, 0], obstacle_velocities[w, l, 1], obstacle_velocities[w, l, 2] = vx, vy, vz
                j += 1
                if (verdict > 0) if verdict != 0 else distance > min_distance:
                    break
            if status[w]:
                break
        used[w] = j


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
        what the draw keeps valid; only the start can leave the arena, and that is checked (all at once).

        Each is :meth:`Scenario._drawn` of its world's start, target and obstacles, the objects built here for
        all worlds in one loop (a vector env builds one per autoreset): the bodies' arrays are read-only views
        of this draw's (:meth:`~uav_perception_env.motion.BodyPath.from_valid_arrays`)."""
        lo, hi = np.asarray(base.arena_low, float), np.asarray(base.arena_high, float)
        inside = np.all((self.start > lo) & (self.start < hi), axis=1)
        if not inside.all():
            base._require_start_in_arena(self.start[np.flatnonzero(~inside)[0]])
        times, velocities = base.target.times, base.target.velocities
        for arr in (self.target, self.obstacle_positions, self.obstacle_velocities):
            arr.setflags(write=False)  # so are their views, the bodies' knots
        path = BodyPath.from_read_only_arrays
        fields = base._drawn_fields()
        # (W, L, 1, 3): obstacle l of a world is one knot, a view [l]
        positions, obstacle_velocities = self.obstacle_positions[:, :, None], self.obstacle_velocities[:, :, None]
        out = []
        for start, target, count, position, velocity in zip(self.start, self.target, self.obstacle_counts.tolist(),
                                                            positions, obstacle_velocities, strict=True):
            # constant_velocity(position, velocity), from arrays that are finite by construction
            obstacles = tuple(path(_T0, position[l], velocity[l]) for l in range(count))
            drawn = object.__new__(Scenario)
            drawn.__dict__.update(fields)
            drawn.__dict__.update(start_position=tuple(start), target=path(times, target, velocities),
                                  obstacles=obstacles)
            out.append(drawn)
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

