"""A numpy/numba-batched vector env: B worlds stepped by one compiled kernel call."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .camera import Camera
from .config import resolve
from .errors import ConfigError, require, require_number
from .info import batch_info
from .platform import Platform
from .realism import Realism
from .rewards import RewardWeights
from .scenarios import Scenario
from .simulator import WorldBatch
from .spaces import action_space, observation_space


class UAVPerceptionVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~uav_perception_env.env.UAVPerceptionEnv` in one batch.

    World ``i`` reset with ``seed=s`` equals a single env reset with ``seed=s + i``, step for
    step (like ``SyncVectorEnv``). Autoreset is Gymnasium's next-step mode: the step after an
    episode ends returns that world's reset observation, reward 0 and no termination. ``info``
    is the single env's, stacked as ``SyncVectorEnv`` stacks it (schema in
    :mod:`~uav_perception_env.info`), so this env, ``"sync"`` and ``"async"`` agree step for step.
    Built by ``gymnasium.make_vec(id, num_envs, vectorization_mode="vector_entry_point")``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, scenario: str | Scenario = "follow", platform: str | Platform = "quad_x",
                 camera: Camera | dict | None = None, realism: Realism | dict | str | None = None,
                 reward_weights: RewardWeights | dict | None = None, render_mode: str | None = None,
                 max_episode_steps: int | None = None, **sim_options: Any) -> None:
        require_number(num_envs, "num_envs", integer=True)
        if max_episode_steps is not None:
            require_number(max_episode_steps, "max_episode_steps", integer=True)
            require(max_episode_steps >= 1, "max_episode_steps", ">= 1 or None", max_episode_steps)
        if render_mode is not None:
            raise ConfigError(f"render_mode must be None for the vector env (got {render_mode!r}); "
                              "render a single UAVPerceptionEnv instead")
        self.max_episode_steps = max_episode_steps
        self.scenario, self.platform, self.camera, self.realism, self.sim_config = resolve(
            scenario, platform, camera, realism, reward_weights, **sim_options)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self._world = WorldBatch(self.platform, self.camera, self.scenario, self.realism, self.sim_config, num_envs)
        self.observation_layout = self._world.layout
        self.single_action_space = action_space(self.platform)
        self.single_observation_space = observation_space(self.observation_layout, self.platform, self.scenario)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._rngs = [seeding.np_random()[0] for _ in range(num_envs)]
        self._autoreset = np.zeros(num_envs, dtype=np.bool_)
        self._all = np.ones(num_envs, dtype=np.bool_)
        self._needs_reset = True

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, numbers.Integral):
            seed = int(seed)
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            if len(seed) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds (got {len(seed)})")
            seeds = list(seed)
        # Like Env.reset: a None seed continues that world's generator instead of drawing a fresh one.
        self._rngs = [rng if s is None else seeding.np_random(s)[0] for rng, s in zip(self._rngs, seeds, strict=True)]
        world = self._world
        world.reset_worlds(np.arange(self.num_envs), self._rngs)
        world.observe(self._all)
        self._autoreset[:] = False
        self._needs_reset = False
        return world.obs.copy(), batch_info(world, self._all)

    def step(self, actions: np.ndarray):
        if self._needs_reset:
            raise RuntimeError("UAVPerceptionVectorEnv.step called before reset()")
        world = self._world
        shape = np.shape(actions)
        if shape != (self.num_envs, self.platform.num_rotors):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.platform.num_rotors}) (got {shape})")
        world.action[:] = actions  # cast to float64 in place; a rejected action is never stepped
        if not np.isfinite(world.action).all():
            raise ValueError("actions must be finite (got NaN or inf)")
        resetting = self._autoreset
        np.logical_not(resetting, out=world.active)
        if resetting.any():
            ended = np.flatnonzero(resetting)
            # all together, each from its own generator, drawn while the compiled step runs (it leaves them alone)
            world.start_episodes(world.step(during=lambda: world.draw_episodes(ended, [self._rngs[b] for b in ended])))
            world.observe(resetting)
            world.reward[resetting] = 0.0
            world.termination[resetting] = 0
        else:
            world.step()
        terminated = world.termination != 0
        truncated = (world.step_index >= world.max_steps) & ~terminated
        if self.max_episode_steps is not None:
            # gym.make's TimeLimit truncates at its limit even on a terminal step; so do we.
            truncated |= world.step_index >= self.max_episode_steps
        self._autoreset = terminated | truncated
        world.active[:] = True
        return (world.obs.copy(), world.reward.copy(), terminated, truncated, batch_info(world, resetting))

    @property
    def states(self) -> np.ndarray:
        """True plant states (B, n_x) (a copy; for analysis)."""
        return self._world.state.copy()
