"""A batch of B independent worlds advanced by the compiled kernel.

The single env is a batch of one; the vector env a batch of ``num_envs``. Each world has
its own scenario draw, plant perturbation and wind, all sampled from the generator the
caller passes (the env's ``np_random``).
"""

from __future__ import annotations

import math
import threading
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TypeVar

import numba
import numpy as np
from numba.core.errors import NumbaIRAssumptionWarning

from . import kernels as K
from ._numba_cache import compile_notice
from .camera import Camera
from .errors import ConfigError, require, require_number
from .lane_integrator import LANES, LaneLayout, lane_integrator
from .observation import ObservationLayout
from .platform import Platform, ScaledPlants
from .realism import Realism
from .rewards import RewardWeights
from .rng import seed_states
from .scenarios import Scenario
from .sensing import Sensing, filter_size, ideal_sensor_row, resolve_sensing
from .state import GAMMA_START, POS, QUAT, hover_state, state_size

ACTION_MODES = ("rate", "acceleration")
SIMULATION_RATE = 200.0  # Hz, section 5.1
CONTROL_PERIOD = 0.015  # s, the NMPC's step (section 5.1)
PREVIEW_TIMES = (0.0, 0.25, 0.5)  # s, reference points in the observation
PARALLEL_MIN_WORLDS = 256
T = TypeVar("T")


@dataclass(frozen=True)
class SimulationConfig:
    """Options of the simulation shared by all worlds.

    Attributes:
        action_mode: ``"rate"`` (normalised rotor-rate command) or ``"acceleration"``
            (normalised rotor acceleration, the NMPC's native input; 0 holds the rates).
        control_period: time between actions [s], a multiple of 1 / ``simulation_rate``.
        simulation_rate: RK4 integration rate [Hz].
        max_tilt: tilt from level beyond which the vehicle has crashed [rad].
        preview_times: times ahead [s] at which the observation carries the reference.
        max_obstacles: obstacle slots in the observation (``None``: the scenario's maximum).
        sensing: how the target is sensed: ``"ideal"`` (exact, every step; stored as ``None``),
            ``"camera"`` (:class:`~uav_perception_env.sensing.Sensing` defaults), a ``Sensing`` or a
            dict of its fields.
    """

    action_mode: str = "rate"
    control_period: float = CONTROL_PERIOD
    simulation_rate: float = SIMULATION_RATE
    max_tilt: float = np.pi / 2
    preview_times: tuple[float, ...] = PREVIEW_TIMES
    max_obstacles: int | None = None
    reward_weights: RewardWeights = field(default_factory=RewardWeights)
    sensing: Sensing | str | dict | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sensing", resolve_sensing(self.sensing))
        require(isinstance(self.action_mode, str) and self.action_mode in ACTION_MODES, "action_mode",
                f"one of {ACTION_MODES}", self.action_mode)
        for name in ("control_period", "simulation_rate", "max_tilt"):
            require_number(getattr(self, name), name)
        require(np.isfinite(self.simulation_rate) and self.simulation_rate > 0, "simulation_rate", "> 0 Hz",
                self.simulation_rate)
        require(np.isfinite(self.control_period) and self.control_period > 0, "control_period", "> 0 s",
                self.control_period)
        substeps = self.control_period * self.simulation_rate
        require(abs(substeps - round(substeps)) < 1e-9 and round(substeps) >= 1, "control_period",
                f"a positive multiple of 1/simulation_rate = {1 / self.simulation_rate:g} s", self.control_period)
        require(0 < self.max_tilt <= np.pi, "max_tilt", "in (0, pi] rad", self.max_tilt)
        require(np.ndim(self.preview_times) == 1 and len(self.preview_times) >= 1, "preview_times",
                "a non-empty tuple of times >= 0 s", self.preview_times)
        for i, t in enumerate(self.preview_times):
            require_number(t, f"preview_times[{i}]")
        require(all(np.isfinite(t) and t >= 0 for t in self.preview_times), "preview_times",
                "a non-empty tuple of times >= 0 s", self.preview_times)
        if self.max_obstacles is not None:
            require_number(self.max_obstacles, "max_obstacles", integer=True)
        require(self.max_obstacles is None or self.max_obstacles >= 0, "max_obstacles", "an int >= 0 or None",
                self.max_obstacles)
        if not isinstance(self.reward_weights, RewardWeights):
            raise ConfigError(f"reward_weights must be a RewardWeights (got {type(self.reward_weights).__name__})")

    @property
    def substeps(self) -> int:
        return int(round(self.control_period * self.simulation_rate))


def _call(kernel, *args) -> None:
    """Call a compiled kernel; its first compilation runs with numba's pedantic IR warning muted,
    and says on stderr that it is compiling (:func:`~uav_perception_env._numba_cache.compile_notice`).

    Inlining the model into the kernel trips numba's internal ``NumbaIRAssumptionWarning``
    (an SSA self-check numba itself calls harmless); users should not see it.
    """
    if kernel.overloads:  # a plain dict lookup; ``signatures`` rebuilds a list of hashed types per call
        kernel(*args)
        return
    with warnings.catch_warnings(), compile_notice(f"the simulator kernel {kernel.__name__.removesuffix('_impl')}"):
        warnings.simplefilter("ignore", NumbaIRAssumptionWarning)
        kernel(*args)


_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_pool_lock = threading.Lock()


def _thread_pool() -> ThreadPoolExecutor:
    """The process-wide pool whose threads step blocks with the calling thread (:meth:`WorldBatch.step`):
    ``numba.get_num_threads() - 1`` threads (NUMBA_NUM_THREADS), at least one."""
    global _pool, _pool_size
    threads = numba.get_num_threads()
    with _pool_lock:
        if _pool is None or _pool_size != threads:
            if _pool is not None:
                _pool.shutdown(wait=True)
            _pool, _pool_size = (
                ThreadPoolExecutor(max(threads - 1, 1), thread_name_prefix="uavpe-step"), threads)
        return _pool


def plant_columns(plants: Sequence[Platform]) -> np.ndarray:
    """The plants' parameter columns of the lane integrator (:class:`~uav_perception_env.lane_integrator.LaneLayout`),
    one row per plant."""
    return _columns(np.array([p.mass for p in plants]), np.array([p.gravity for p in plants]),
                    *(np.array([getattr(p, name) for p in plants])
                      for name in ("inertia", "inertia_inv", "force_matrix", "torque_matrix")))


def scaled_plant_columns(scaled: ScaledPlants) -> np.ndarray:
    """:func:`plant_columns` of :meth:`~uav_perception_env.platform.Platform.scaled_batch`'s plants, from the
    stacked arrays their fields are views of: the same numbers without a Python loop over the plants."""
    return _columns(scaled.mass, np.full(scaled.mass.shape[0], scaled.gravity), scaled.inertia, scaled.inertia_inv,
                    scaled.force_matrix, scaled.torque_matrix)


def _columns(mass, gravity, inertia, inertia_inv, force, torque) -> np.ndarray:
    """The columns' layout, once: mass, gravity, then J, J^-1, F_c and M_c row-major, one row per plant."""
    num = mass.shape[0]
    return np.concatenate([np.stack([mass, gravity], axis=1),
                           *(a.reshape(num, -1) for a in (inertia, inertia_inv, force, torque))], axis=1)


def plant_column(plant: Platform) -> np.ndarray:
    """The plant's parameter column of the lane integrator (:func:`plant_columns` of one plant)."""
    return plant_columns([plant])[0]


_NO_SEEDS = np.zeros(0, dtype=np.uint64)
_NO_LAYOUTS = (np.zeros((0, 0, 3)), np.zeros((0, 0, 3)), np.zeros((0, 0, 3)), np.zeros(0, dtype=np.int64))
for _arr in (_NO_SEEDS, *_NO_LAYOUTS):
    _arr.setflags(write=False)  # typed as the drawn arrays are (read-only): one compilation of _write_starts


@numba.njit(cache=True, nogil=True)
def _write_starts(worlds, x0, columns, seeds, wind_rows, has_wind, drawn, target, obstacle_positions,
                  obstacle_velocities, counts, nominal_world, nominal_t, nominal_p, nominal_v, nominal_n,
                  max_steps_value, u_row, mass_row, rng, wind, plant, world, path_t, path_p, path_v, path_n, state,
                  step_index, max_steps, lanes3, fext4, metrics, terms, termination):
    """Write the episodes drawn for ``worlds`` (:class:`EpisodeDraws`) into the batch arrays: copies only.

    Each world ``b = worlds[i]``: its stream seed (``seeds[i]``, none if empty), wind rows and wind flag, the
    unrandomized scenario's world row and path rows, over which, if ``drawn``, its drawn target knots
    (``target[i]``) and its ``counts[i]`` obstacles (one knot at t = 0 each, the other obstacle slots empty);
    the start state (``x0[i]``, or ``x0[0]`` for all), step index 0, the episode's step count, the integrator's
    column (state, zero input from row ``u_row``, plant parameters from row ``mass_row``: ``columns[i]`` or
    ``columns[0]``), a zero wind column, zero metrics and reward terms, no termination.
    """
    nx = x0.shape[1]
    lanes = fext4.shape[3]
    bodies, knots = nominal_t.shape
    for i in range(worlds.shape[0]):
        b = worlds[i]
        if seeds.shape[0]:
            rng[b] = seeds[i]
        wind[b] = wind_rows[i]
        plant[b, K.P_HAS_WIND] = 1.0 if has_wind[i] else 0.0
        world[b] = nominal_world
        for j in range(bodies):
            path_n[b, j] = nominal_n[j]
            for k in range(knots):
                path_t[b, j, k] = nominal_t[j, k]
                for a in range(3):
                    path_p[b, j, k, a] = nominal_p[j, k, a]
                    path_v[b, j, k, a] = nominal_v[j, k, a]
        if drawn:
            for l in range(1, path_n.shape[1] - 1):  # the obstacle slots (the last body is the reference's)
                path_n[b, l] = 0
                for k in range(knots):
                    path_t[b, l, k] = 0.0
                    for a in range(3):
                        path_p[b, l, k, a] = 0.0
                        path_v[b, l, k, a] = 0.0
            for k in range(target.shape[1]):
                for a in range(3):
                    path_p[b, 0, k, a] = target[i, k, a]
            for l in range(counts[i]):
                path_n[b, 1 + l] = 1
                for a in range(3):
                    path_p[b, 1 + l, 0, a] = obstacle_positions[i, l, a]
                    path_v[b, 1 + l, 0, a] = obstacle_velocities[i, l, a]
        x = x0[i if x0.shape[0] > 1 else 0]
        column = columns[i if columns.shape[0] > 1 else 0]
        block, j = b // lanes, b % lanes
        for r in range(nx):
            state[b, r] = x[r]
            lanes3[block, r, j] = x[r]
        for r in range(u_row, mass_row):
            lanes3[block, r, j] = 0.0
        for r in range(column.shape[0]):
            lanes3[block, mass_row + r, j] = column[r]
        fext4[block, :, :, j] = 0.0  # stays 0 for a windless world (kernels.prepare_worlds)
        step_index[b] = 0
        max_steps[b] = max_steps_value
        metrics[:, b] = 0.0
        terms[:, b] = 0.0
        termination[b] = K.TERM_NONE


@numba.njit(cache=True, nogil=True)
def _write_wind_rows(wind, dt, rows, has_wind):
    """Each world's wind parameters (``wind[w]``: mean force, gust amplitudes, frequencies, phases) into its kernel
    rows (``rows[w]``, zeros): the parameters, then each gust's phasor at t = 0 (sin and cos of its phase) and its
    advance per substep of ``dt`` (sin and cos of 2 pi f dt); ``has_wind[w]``: any parameter nonzero. libm's sin and
    cos, as NumPy's; without fastmath."""
    g, two_pi = K.NUM_GUSTS, 2.0 * np.pi
    for w in range(wind.shape[0]):
        has_wind[w] = False
        for r in range(wind.shape[1]):
            for a in range(3):
                rows[w, r, a] = wind[w, r, a]
                has_wind[w] |= wind[w, r, a] != 0.0
        for j in range(g):
            for a in range(3):
                phase, advance = wind[w, K.WIND_PHASE + j, a], two_pi * wind[w, K.WIND_FREQ + j, a] * dt
                rows[w, K.WIND_SIN + j, a], rows[w, K.WIND_COS + j, a] = math.sin(phase), math.cos(phase)
                rows[w, K.WIND_STEP_SIN + j, a], rows[w, K.WIND_STEP_COS + j, a] = math.sin(advance), math.cos(advance)


@dataclass(frozen=True, eq=False)
class EpisodeDraws:
    """The episodes :meth:`WorldBatch.draw_episodes` drew for ``worlds`` (W,), ready to be written by
    :meth:`WorldBatch.start_episodes`: each world's scenario and plant, the seeds of their streams (uint64 (W,),
    ``None`` without observation noise or camera sensing), the drawn layouts (``None`` without randomization), the
    kernel's wind rows (W, WIND_ROWS, 3) and whether each has wind, the start states (W, n_x) or one for all,
    the integrator's plant columns (W, ...) or one for all."""

    worlds: np.ndarray
    scenarios: list[Scenario]
    plants: list[Platform]
    seeds: np.ndarray | None
    layouts: object
    wind_rows: np.ndarray
    has_wind: np.ndarray
    x0: np.ndarray
    columns: np.ndarray


class WorldBatch:
    """B worlds: state, per-world parameters and output buffers, stepped in place."""

    def __init__(self, platform: Platform, camera: Camera, scenario: Scenario, realism: Realism,
                 config: SimulationConfig, num_worlds: int) -> None:
        require_number(num_worlds, "num_envs", integer=True)
        require(num_worlds >= 1, "num_envs", ">= 1", num_worlds)
        # A period longer than the episode gives episodes of no step (and a vector env resetting forever).
        require(config.control_period <= scenario.duration, "control_period",
                f"<= the scenario's duration {scenario.duration:g} s (at least one step per episode)",
                config.control_period)
        self.platform, self.camera, self.scenario, self.realism, self.config = (
            platform, camera, scenario, realism, config)
        self.sensing = sensing = config.sensing
        self.num_worlds = num_worlds
        max_obs = scenario.max_obstacles if config.max_obstacles is None else config.max_obstacles
        require(max_obs >= scenario.max_obstacles, "max_obstacles",
                f">= the scenario's maximum obstacle count {scenario.max_obstacles}", max_obs)
        self.max_obstacles = max_obs
        self.layout = ObservationLayout(platform.num_rotors, max_obs, tuple(config.preview_times),
                                        camera_sensing=sensing is not None)
        k, b, nb = platform.num_rotors, num_worlds, max_obs + 2
        knots = max(scenario.target.num_knots, 1 if scenario.reference is None else scenario.reference.num_knots,
                    max((o.num_knots for o in scenario.obstacles), default=1))
        nx = state_size(k)
        self.state = np.zeros((b, nx))
        self.step_index = np.zeros(b, dtype=np.int64)
        self.plant = np.zeros((b, K.PLANT_SIZE))
        self.wind = np.zeros((b, K.WIND_ROWS, 3))
        self.world = np.zeros((b, K.WORLD_SIZE))
        self.path_t = np.zeros((b, nb, knots))
        self.path_p = np.zeros((b, nb, knots, 3))
        self.path_v = np.zeros((b, nb, knots, 3))
        self.path_n = np.zeros((b, nb), dtype=np.int64)
        tan_h, tan_v = camera.tan_half_fov
        cfg = np.zeros(K.CONFIG_SIZE)
        cfg[K.C_OMEGA_MIN], cfg[K.C_OMEGA_MAX] = platform.omega_min, platform.omega_max
        cfg[K.C_OMEGA_DOT_MIN], cfg[K.C_OMEGA_DOT_MAX] = platform.omega_dot_min, platform.omega_dot_max
        cfg[K.C_PERIOD], cfg[K.C_SUBSTEPS] = config.control_period, config.substeps
        cfg[K.C_TAN_H], cfg[K.C_TAN_V] = tan_h, tan_v
        cfg[K.C_COS_MAX_TILT] = np.cos(config.max_tilt)
        cfg[K.C_MAX_SPEED], cfg[K.C_MAX_BODY_RATE] = platform.max_speed, platform.max_body_rate
        cfg[K.C_ACTION_MODE] = ACTION_MODES.index(config.action_mode)
        self.sim_config = cfg
        self.cam = np.concatenate([camera.quaternion, camera.offset])
        self.preview = np.asarray(config.preview_times, dtype=np.float64)
        self.weights = config.reward_weights.as_array()
        self.action = np.zeros((b, k))
        self.active = np.ones(b, dtype=np.bool_)
        self.obs = np.zeros((b, self.layout.size), dtype=np.float32)  # the envs' observation dtype
        self.metrics = np.zeros((K.METRICS_SIZE, b))  # one row per metric: the info arrays are its rows
        self.obstacle_distances = np.full((b, max(max_obs, 1)), np.inf)[:, :max_obs]
        self.terms = np.zeros((K.REWARD_SIZE, b))
        self.reward = np.zeros(b)
        self.termination = np.zeros(b, dtype=np.int64)
        # The integrator's blocks (lane_integrator): padding columns past the last world hold the
        # nominal platform at hover, so that every column the SIMD loop touches is finite.
        self.lane_layout = LaneLayout(k)
        self.num_blocks = -(-b // LANES)
        self.lanes = np.zeros(self.num_blocks * self.lane_layout.size * LANES)
        self.fext = np.zeros(self.num_blocks * config.substeps * 3 * LANES)
        self._lanes3 = self.lanes.reshape(self.num_blocks, self.lane_layout.size, LANES)
        self._fext4 = self.fext.reshape(self.num_blocks, config.substeps, 3, LANES)
        self._step_blocks = lane_integrator(k).step_blocks
        self._world_rows: dict[tuple, np.ndarray] = {}
        self._nominal_column = plant_column(platform)
        self._max_steps = int(round(scenario.duration / config.control_period))
        self._write_paths(0, scenario)  # the rows of the unrandomized scenario, copied at every reset
        self._nominal_rows = (self._start_state(scenario, platform), self._world_row(scenario), self.path_t[0].copy(),
                              self.path_p[0].copy(), self.path_v[0].copy(), self.path_n[0].copy())
        lay, pad = self.lane_layout, slice(b % LANES or LANES, LANES)
        self._lanes3[-1, :lay.nx, pad] = hover_state(platform, np.zeros(3), 0.0)[:, None]
        self._lanes3[-1, lay.mass:, pad] = self._nominal_column[:, None]
        self.episode_scenarios: list[Scenario] = [scenario] * b
        self.episode_platforms: list[Platform] = [platform] * b
        self.max_steps = np.zeros(b, dtype=np.int64)
        # Observation noise, camera sensing: each world's own random stream (rng.py), seeded at reset.
        self.noise_std = self.layout.noise_std(realism.position_noise, realism.velocity_noise)
        if sensing is not None:  # the filter's estimate carries the sensor's noise, not the realism's
            sl = self.layout.slices
            self.noise_std[sl["target_rel_position"]] = 0.0
            self.noise_std[sl["target_velocity"]] = 0.0
        self.noise = self.layout.noise_plan(self.noise_std)  # the kernels' form
        noisy = bool(self.noise_std.any())
        self.sensor = ideal_sensor_row(noisy) if sensing is None else sensing.as_array(noisy)
        self.needs_stream = noisy or sensing is not None
        self.offsets = self.layout.offsets()
        self.rng = np.zeros(b, dtype=np.uint64)
        self.filt = np.zeros((b, filter_size(sensing)))
        # Below a few hundred worlds, handing work to threads costs more than it saves.
        threads = numba.get_num_threads()
        self._num_shards = min(self.num_blocks, threads) if b >= PARALLEL_MIN_WORLDS else 1

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        del state["_step_blocks"]  # a function of a generated module: looked up again on unpickling
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._step_blocks = lane_integrator(self.platform.num_rotors).step_blocks

    def reset_world(self, b: int, rng: np.random.Generator) -> None:
        """Draw a new episode for world ``b`` from ``rng`` and put its state at the start: :meth:`reset_worlds`
        of one world."""
        self.reset_worlds(np.array([b]), [rng])

    def reset_worlds(self, worlds: np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Draw a new episode for each world ``worlds[i]`` from ``rngs[i]`` and put its state at the start: at
        rest, level, rotors at the drawn plant's hover rate (its ``hover_gamma``); :meth:`draw_episodes`, then
        :meth:`start_episodes`.

        Each world consumes its generator as a reset of that world alone would, one draw after the other:
        the scenario's (:meth:`~uav_perception_env.scenarios.Randomization.draw`), the plant's and the wind's
        (:class:`~uav_perception_env.realism.Realism`), then the seed of its stream; the numbers and all that
        is built from them are the same bits whichever worlds reset together. The arithmetic runs for all of
        them at once (an autoreset draws every world that ended in the step together). The rows of the
        unrandomized scenario and the nominal plant are built once and copied.
        """
        self.start_episodes(self.draw_episodes(worlds, rngs))

    def draw_episodes(self, worlds: np.ndarray, rngs: Sequence[np.random.Generator]) -> EpisodeDraws:
        """The first part of :meth:`reset_worlds`: every draw and all that is computed from them, nothing of the
        batch's arrays written, so that it can run while :meth:`step` steps the other worlds (the vector env's
        autoreset does)."""
        worlds = np.asarray(worlds, dtype=np.int64)
        num, scenario, realism = worlds.size, self.scenario, self.realism
        n_plant, n_wind = realism.plant_draws, realism.wind_draws
        if scenario.randomization is None:
            layouts, scenarios = None, [scenario] * num
            draws = np.array([rng.random(n_plant + n_wind) for rng in rngs]).reshape(num, n_plant + n_wind)
        else:
            layouts, draws = scenario.randomization.draw(scenario, rngs, n_plant + n_wind)
            scenarios = layouts.scenarios(scenario)
        # drawn last, and only when used: the other draws are those of before
        seeds = seed_states(rngs) if self.needs_stream else None
        if n_plant:
            scaled = realism.scaled_plants(self.platform, draws[:, :n_plant])
            plants, gamma, columns = scaled.plants, scaled.hover_gamma, scaled_plant_columns(scaled)
        else:
            gamma = np.broadcast_to(self.platform.hover_gamma, (num, self.platform.num_rotors))
            plants, columns = [self.platform] * num, self._nominal_column
        wind = realism.winds(draws[:, n_plant:])
        if layouts is None and not n_plant:
            x0 = self._nominal_rows[0]
        else:
            if layouts is None:
                start, yaw = np.asarray(scenario.start_position, float), scenario.initial_yaw()
            else:
                start, yaw = layouts.start, layouts.yaw
            x0 = self._start_states(start, yaw, gamma)
        return EpisodeDraws(worlds, scenarios, plants, seeds, layouts, *self._wind_rows(wind), x0, columns)

    def start_episodes(self, draws: EpisodeDraws) -> None:
        """The second part of :meth:`reset_worlds`: the drawn episodes written into their worlds' rows (state,
        paths, plant, wind, stream, the integrator's columns), each world at its start (:func:`_write_starts`,
        one compiled call for all of them)."""
        worlds, layouts = draws.worlds, draws.layouts
        for b, drawn, plant in zip(worlds.tolist(), draws.scenarios, draws.plants, strict=True):
            self.episode_scenarios[b] = drawn
            self.episode_platforms[b] = plant
        _, nominal_world, path_t, path_p, path_v, path_n = self._nominal_rows
        if layouts is None:
            target, obstacle_positions, obstacle_velocities, counts = _NO_LAYOUTS
        else:
            target, obstacle_positions, obstacle_velocities, counts = (
                layouts.target, layouts.obstacle_positions, layouts.obstacle_velocities, layouts.obstacle_counts)
        lay = self.lane_layout
        _call(_write_starts, worlds, np.atleast_2d(draws.x0), np.atleast_2d(draws.columns),
              _NO_SEEDS if draws.seeds is None else draws.seeds, draws.wind_rows, draws.has_wind, layouts is not None,
              target, obstacle_positions, obstacle_velocities, counts, nominal_world, path_t, path_p, path_v, path_n,
              self._max_steps, lay.u, lay.mass, self.rng, self.wind, self.plant, self.world, self.path_t, self.path_p,
              self.path_v, self.path_n, self.state, self.step_index, self.max_steps, self._lanes3, self._fext4,
              self.metrics, self.terms, self.termination)

    def _wind_rows(self, wind: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The kernel's wind rows (``kernels.WIND_*``) of drawn wind parameters (W, 1 + 3 NUM_GUSTS, 3) and whether each
        world has wind (:func:`_write_wind_rows`)."""
        rows, has_wind = np.zeros((wind.shape[0], K.WIND_ROWS, 3)), np.empty(wind.shape[0], dtype=np.bool_)
        _write_wind_rows(wind, self.config.control_period / self.config.substeps, rows, has_wind)
        return rows, has_wind

    @staticmethod
    def _start_state(scenario: Scenario, plant: Platform) -> np.ndarray:
        return hover_state(plant, np.asarray(scenario.start_position), scenario.initial_yaw())

    def _start_states(self, start: np.ndarray, yaw: np.ndarray | float, gamma: np.ndarray) -> np.ndarray:
        """:func:`~uav_perception_env.state.hover_state` of W worlds at once (positions (W, 3) or (3,), yaws (W,)
        or a scalar, hover gammas (W, K)): at rest, level, facing ``yaw``, the same bits."""
        x = np.zeros((gamma.shape[0], self.state.shape[1]))
        x[:, POS] = start
        x[:, QUAT.start] = np.cos(np.divide(yaw, 2.0))
        x[:, QUAT.start + 3] = np.sin(np.divide(yaw, 2.0))
        x[:, GAMMA_START:] = gamma
        return x

    def _world_row(self, scenario: Scenario) -> np.ndarray:
        """The world row of ``scenario`` (memoised on its limits: every draw of a randomization shares them)."""
        key = (scenario.d_min, scenario.d_target, scenario.collision_distance, scenario.arena_low,
               scenario.arena_high, scenario.reference is None)
        row = self._world_rows.get(key)
        if row is None:
            row = np.zeros(K.WORLD_SIZE)
            row[K.W_D_MIN], row[K.W_D_TARGET], row[K.W_COLLISION] = key[:3]
            row[K.W_ARENA_LO:K.W_ARENA_LO + 3] = scenario.arena_low
            row[K.W_ARENA_HI:K.W_ARENA_HI + 3] = scenario.arena_high
            row[K.W_HAS_REF] = 0.0 if scenario.reference is None else 1.0
            self._world_rows[key] = row
        return row

    def _write_paths(self, b: int, scenario: Scenario) -> None:
        """The knots of ``scenario``'s bodies into world ``b``'s path rows (target, obstacle slots, reference)."""
        path_t, path_p, path_v, path_n = self.path_t[b], self.path_p[b], self.path_v[b], self.path_n[b]
        path_t[:] = 0.0
        path_p[:] = 0.0
        path_v[:] = 0.0
        path_n[:] = 0
        bodies = [(0, scenario.target), *((1 + l, o) for l, o in enumerate(scenario.obstacles))]
        if scenario.reference is not None:
            bodies.append((1 + self.max_obstacles, scenario.reference))
        for j, path in bodies:
            n = path.times.shape[0]
            path_t[j, :n], path_p[j, :n], path_v[j, :n], path_n[j] = path.times, path.positions, path.velocities, n

    def observe(self, mask: np.ndarray) -> None:
        """Fill ``obs`` and ``metrics`` for the worlds in ``mask`` (after a reset)."""
        _call(K.observe_worlds, self.state, self.step_index, mask, self.world, self.path_t, self.path_p,
              self.path_v, self.path_n, self.sim_config, self.cam, self.preview, self.offsets, self.sensor,
              self.noise, self.filt, self.rng, self.obs, self.metrics, self.obstacle_distances,
              np.empty(self.state.shape[1]), np.empty(9), np.empty(K.SCRATCH_SIZE))

    def step(self, during: Callable[[], T] | None = None) -> T | None:
        """Advance the active worlds by one control period using ``self.action``.

        Per block of the lane integrator: the rotor inputs into the block (``kernels.prepare_worlds``),
        the SIMD RK4 (``lane_integrator``), and the state read back with observation, metrics and
        reward (``kernels.finish_worlds``), all in one compiled call per thread that releases the GIL.
        With several threads (``NUMBA_NUM_THREADS``, from ``PARALLEL_MIN_WORLDS`` worlds) the pool's
        threads and this one share the blocks: each claims a few at a time until none is left
        (``kernels.claim_blocks``), so the threads finish together however the machine schedules them.

        ``during``, if given, is called in this thread while the pool's threads step, and its result is
        returned; then this thread joins them on the blocks left. The vector env draws its autoresets there
        (:meth:`draw_episodes`); it must not touch the batch's arrays. The pool's threads have started their
        compiled call (the GIL released) before it is called. (A fixed half of the blocks per thread, as
        before, left one core idle while this thread drew: on the 2-core machine a step of 4096 worlds with 9
        autoresets drawn beside it took 3.6-4.3 ms, more than drawing first and stepping after, 3.4-3.6 ms; now
        2.6-3.2 ms. ``python bench/env_speed.py --overlap``.)
        """
        first_call = not self._step_blocks.overloads
        if first_call or (during is None and self._num_shards == 1):  # the first call compiles, in this thread
            self._step_shard(0, self.num_blocks)
            return None if during is None else during()
        claim = np.zeros(1, dtype=np.int64)
        # a small batch (one shard) with ``during`` still gets a pool thread, which steps while this one draws
        started = [threading.Event() for _ in range(max(self._num_shards - 1, 1))]
        futures = [_thread_pool().submit(self._step_shard, claim, self.num_blocks, event) for event in started]
        try:
            result = None
            if during is not None:  # Python while the pool's threads still need the GIL would stall them
                for event in started:
                    event.wait()
                result = during()
            if claim[0] < self.num_blocks:  # else the pool's threads have claimed every block: no call to make
                self._step_shard(claim, self.num_blocks)
        finally:
            for f in futures:
                f.result()
        return result

    def _step_shard(self, block_lo: int | np.ndarray, block_hi: int, started: threading.Event | None = None) -> None:
        """Step the worlds of blocks ``block_lo:block_hi`` in one compiled call (``step_blocks``), ``started``
        set just before it; ``block_lo`` may be the counter (int64 (1,)) that the step's threads claim blocks
        from, shared with them.

        The kernels get the whole batch arrays and the range: slices would cost a view per array
        per step, and the scratch buffers are this call's own (one call per thread).
        """
        claim = block_lo if isinstance(block_lo, np.ndarray) else np.array([block_lo], dtype=np.int64)
        x, u, body = np.empty(self.state.shape[1]), np.empty(self.action.shape[1]), np.empty(9)
        if started is not None:
            started.set()
        _call(self._step_blocks, claim, block_hi, self.state, self.action, self.step_index, self.active,
              self.plant, self.wind, self.world, self.path_t, self.path_p, self.path_v, self.path_n, self.sim_config,
              self.cam, self.preview, self.weights, self.lanes, self.fext, self.offsets, self.sensor, self.noise,
              self.filt, self.rng, self.obs, self.metrics, self.obstacle_distances, self.terms, self.reward,
              self.termination, x, u, body, np.empty(K.SCRATCH_SIZE))
