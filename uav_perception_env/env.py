"""The Gymnasium env: a thin adapter over a one-world :class:`WorldBatch`."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .camera import Camera
from .config import resolve
from .errors import ConfigError
from .info import world_info
from .observation import markdown_table
from .platform import Platform
from .realism import Realism
from .rewards import RewardWeights
from .scenarios import Scenario
from .simulator import CONTROL_PERIOD, WorldBatch
from .spaces import action_space, observation_space


class UAVPerceptionEnv(gym.Env):
    """Multirotor control at rotor level with a target to keep in the camera's view.

    ## Description
    A generic multirotor (any K >= 4 rotors, coplanar or tilted) flies among moving
    obstacles while an onboard pinhole camera must keep a target UAV in its field of view,
    as in the thesis "A perception-aware NMPC for collision avoidance and control of a
    multi-rotor UAV with visual localization constraints" (chapters 4-5). The plant is
    eq. 4.6-4.7 integrated with RK4 at 200 Hz; each action is held for one control period
    (0.015 s by default, the NMPC's step). The task, target motion, obstacles and reference
    are a :class:`~uav_perception_env.scenarios.Scenario`.

    ## Action Space
    ``Box(-1, 1, (K,), float32)``, one entry per rotor:

    - ``action_mode="rate"`` (default): commanded rotor rate
      Omega_cmd = Omega_min + (a + 1) / 2 (Omega_max - Omega_min) Hz; the rotor's squared rate
      ramps to it over the control period, limited to |Omega_dot| <= 180 Hz/s.
    - ``action_mode="acceleration"``: Omega_dot = a * 180 Hz/s (0 holds the rates), the
      NMPC's native input gamma_dot = 2 Omega Omega_dot.

    Out-of-range entries are clipped and counted in ``info["saturations"]``; the motor's
    rate and acceleration limits are applied by the plant over the whole control period (in both
    modes |Omega_dot| <= 180 Hz/s holds at every instant of it) and counted there too. An action
    of the wrong shape or with NaN/inf raises ``ValueError``.

    ## Observation Space
    A float32 vector; :class:`~uav_perception_env.observation.ObservationLayout`
    (``env.unwrapped.observation_layout``) names the slices:

    {observation_table}

    Bounds (``observation_space``): positions within the arena plus 10 m, relative positions within
    its diameter, speeds 100 m/s, body rates 100 rad/s, rotor rates [Omega_min, Omega_max], flags
    [0, 1], times [0, 1e4 s]. The realism's observation noise perturbs the own position and velocity,
    the target (ideal sensing), obstacle and reference fields; padding stays zero.

    ## Sensing
    ``sensing="ideal"`` (default): the target's exact relative position and velocity every step.
    ``sensing="camera"`` (or a :class:`~uav_perception_env.sensing.Sensing`): the target is measured
    only inside the camera FoV and within 15 m, with bearing and distance-proportional range noise,
    dropout and latency; a constant-velocity Kalman filter's estimate fills the target fields, and
    ``target_visible``, ``target_time_since_seen`` follow ``target_camera`` (see docs/sensing.md).
    ``info["target_visible"]`` and ``info["target_estimate_error"]`` (|p_tgt - p_hat|, m) are in every
    mode (ideal: True and 0); ``info["target_distance"]`` is always the true distance.

    ## Rewards
    The sum of named terms (:class:`~uav_perception_env.rewards.RewardWeights`): tracking,
    target_distance, target_in_view, centering, obstacle_proximity, control_effort, alive,
    termination. ``info["reward_terms"]`` gives each, and they sum to the reward.

    ## Starting State
    Hovering, level, at the scenario's start, facing the target (unless the scenario fixes
    a yaw), rotors at the hover rate of the episode's plant (``info["plant"].hover_omega``: under
    ``realism`` the perturbed mass and thrust coefficient's, so the vehicle starts with zero net
    thrust; wind then acts from the first step). Randomized scenarios draw start, target path and
    obstacles from ``np_random``; ``realism`` draws mass, inertia, thrust and wind.

    ## Episode End
    Terminated on collision (distance to the target or an obstacle below the scenario's
    collision distance), crash (tilt beyond ``max_tilt``), leaving the arena or a non-finite
    state, with ``info["termination_reason"]``. Truncated at the scenario's duration.

    ## Arguments
    ``scenario`` (name or Scenario), ``platform`` (``"quad_x"``, ``"quad_plus"``, ``"hexa"``,
    ``"tilted_hexa"`` or a Platform), ``camera`` (Camera or dict), ``realism`` (Realism,
    dict, ``"none"`` or ``"robustness"``), ``reward_weights`` (RewardWeights or dict),
    ``action_mode``, ``control_period``, ``simulation_rate``, ``max_tilt``,
    ``preview_times``, ``max_obstacles``, ``sensing`` (``"ideal"``, ``"camera"``, a Sensing or
    dict), ``render_mode`` (``"human"`` or ``"rgb_array"``).

    ## Info
    Fixed-shape entries, the same keys in every episode of an id (obstacle slots padded to
    ``max_obstacles``, with ``obstacle_mask``); schema in :mod:`~uav_perception_env.info` and
    ``docs/envs.md``. Vector envs stack it as ``SyncVectorEnv`` does.

    ## Version History
    - v0: initial release.
    - v0, revised (issue 11): ``info["obstacle_distances"]`` padded to ``max_obstacles`` with inf
      and ``info["obstacle_mask"]`` added (every vector mode works on the randomized ids);
      acceleration mode holds the rotor-acceleration bound to the end of the control period
      (a = -1 at low rates was 17 % past it, uncounted); under ``realism`` the rotors start at the
      perturbed plant's hover rate instead of the nominal one (before: a net thrust of
      (thrust scale / mass scale - 1) times the weight, within -22 % .. +29 % under ``"robustness"``).
    - v0, revised (issue 11): ``sensing`` added (``"ideal"`` unchanged); the realism's
      observation noise is drawn in the compiled step from a per-world stream seeded at reset
      (same distribution, a different stream than before, so the Random ids' noisy observations
      differ from earlier runs with the same seed; the scenario, plant and wind draws are the same).
    """

    __doc__ = __doc__.replace("{observation_table}", markdown_table().replace("\n", "\n    "))
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 1.0 / CONTROL_PERIOD}  # per instance: its period

    def __init__(self, scenario: str | Scenario = "follow", platform: str | Platform = "quad_x",
                 camera: Camera | dict | None = None, realism: Realism | dict | str | None = None,
                 reward_weights: RewardWeights | dict | None = None, render_mode: str | None = None,
                 **sim_options: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None or one of {self.metadata['render_modes']} "
                              f"(got {render_mode!r})")
        self.scenario, self.platform, self.camera, self.realism, self.sim_config = resolve(
            scenario, platform, camera, realism, reward_weights, **sim_options)
        self.render_mode = render_mode
        # one frame per control step: RecordVideo then plays an episode in real time
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.sim_config.control_period}
        self._world = WorldBatch(self.platform, self.camera, self.scenario, self.realism, self.sim_config, 1)
        self.observation_layout = self._world.layout
        self.action_space = action_space(self.platform)
        self.observation_space = observation_space(self.observation_layout, self.platform, self.scenario)
        self._num_rotors = self.platform.num_rotors
        self._renderer = None
        self._needs_reset = True

    # -- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        world = self._world
        world.reset_world(0, self.np_random)
        world.observe(world.active)
        self._needs_reset = False
        info = world_info(world, 0, reset=True)
        if self._renderer is not None:
            self._renderer.reset()
        if self.render_mode is not None:
            self._record()
        if self.render_mode == "human":
            self.render()
        return world.obs[0].copy(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._needs_reset:
            raise RuntimeError("UAVPerceptionEnv.step called before reset() or after the episode ended")
        world = self._world
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self._num_rotors,):
            raise ValueError(f"action must have shape ({self._num_rotors},) for platform "
                             f"{self.platform.name!r} (got {a.shape})")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite (got {a.tolist()})")
        world.action[0] = a
        world.step()
        terminated = bool(world.termination[0] != 0)
        truncated = bool(world.step_index[0] >= world.max_steps[0]) and not terminated
        self._needs_reset = terminated or truncated
        info = world_info(world, 0)
        if self.render_mode is not None:
            self._record()
        if self.render_mode == "human":
            self.render()
        return world.obs[0].copy(), float(world.reward[0]), terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        return self._ensure_renderer().draw(self.render_mode)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- helpers ---------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The plant's true state x = (p, q, v, omega, gamma) (a copy; for analysis, not for policies)."""
        return self._world.state[0].copy()

    @property
    def episode_scenario(self) -> Scenario:
        """The layout drawn at the last reset."""
        return self._world.episode_scenarios[0]

    def _ensure_renderer(self):
        if self._renderer is None:
            from .render import TrajectoryRenderer

            self._renderer = TrajectoryRenderer(self.camera, self.sim_config.control_period)
        return self._renderer

    def _record(self) -> None:
        world = self._world
        scenario = world.episode_scenarios[0]
        t = world.step_index[0] * self.sim_config.control_period
        target = scenario.target.state(t)[0]
        obstacles = np.array([o.state(t)[0] for o in scenario.obstacles]).reshape(-1, 3)
        reference = None if scenario.reference is None else scenario.reference.state(t)[0]
        self._ensure_renderer().record(world.state[0].copy(), target, obstacles, reference)
