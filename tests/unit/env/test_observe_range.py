"""The step and the reset share one compiled observation (``kernels.observe_range``): observing a stepped
state again through the reset kernel reproduces what the step wrote, for every world of a batch that
spans several blocks of the lane integrator."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from envtest_utils import hover_action

from uav_perception_env.kernels import M_ACCEL_SAT, M_CLIPPED, M_EFFORT, M_RATE_SAT
from uav_perception_env.lane_integrator import LANES

NUM_ENVS = 2 * LANES + 3  # two full blocks and a partial one
INPUT_METRICS = [M_CLIPPED, M_RATE_SAT, M_ACCEL_SAT, M_EFFORT]  # the rotor inputs' counts: the step's alone


def test_reset_kernel_reobserves_the_stepped_state_exactly():
    env = gym.make_vec("UAVPerception/FollowObstacles-v0", num_envs=NUM_ENVS, vectorization_mode="vector_entry_point")
    try:
        world = env.unwrapped._world
        env.reset(seed=3)
        rng = np.random.default_rng(0)
        hover = hover_action(env.unwrapped.platform)
        for _ in range(5):  # off the hover point, so that every world's observation differs
            env.step(np.clip(hover + 0.2 * rng.standard_normal((NUM_ENVS, hover.size)), -1.0, 1.0).astype(np.float32))
        stepped_obs, stepped_metrics = world.obs.copy(), world.metrics.copy()
        stepped_distances = world.obstacle_distances.copy()
        assert len({row.tobytes() for row in stepped_obs}) == NUM_ENVS
        world.obs[:] = np.nan
        observed = np.setdiff1d(np.arange(world.metrics.shape[0]), INPUT_METRICS)
        world.metrics[observed] = np.nan
        world.obstacle_distances[:] = np.nan
        world.observe(np.ones(NUM_ENVS, dtype=bool))
        np.testing.assert_array_equal(world.obs, stepped_obs)
        np.testing.assert_array_equal(world.metrics, stepped_metrics)
        np.testing.assert_array_equal(world.obstacle_distances, stepped_distances)
    finally:
        env.close()
