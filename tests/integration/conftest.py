"""Integration setup: the tests that run a script in a subprocess get the simulator's kernels compiled
(or loaded) here first, in the shared numba cache, so that their subprocess's timeout measures the
script rather than a cold compile (several minutes on a busy 2-core machine)."""

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401  (registers the ids)


@pytest.fixture(scope="session")
def compiled_kernels() -> None:
    """Reset and step a single env and a vector env once: both kernels compiled into the numba cache."""
    env = gym.make("UAVPerception/FollowObstacles-v0")
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    env.close()
    vec = gym.make_vec("UAVPerception/FollowObstacles-v0", num_envs=2, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    vec.step(np.zeros(vec.action_space.shape, dtype=np.float32))
    vec.close()
