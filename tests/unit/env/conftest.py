"""Fixtures of the env tests: the kernels compiled once per session."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from uav_perception_env import UAVPerceptionEnv


@pytest.fixture(scope="session", autouse=True)
def compiled_env_kernels():
    """Compile the numba kernels before any test runs.

    numba emits pedantic compiler warnings while it compiles (``NumbaIRAssumptionWarning``);
    the tests that turn warnings into errors must judge the env, not the compiler.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = UAVPerceptionEnv()
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        env.close()
