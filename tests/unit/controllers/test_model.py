"""The NMPC's model is the simulator's model (DESIGN.md, one model)."""

import numpy as np
import pytest

from controllers.model import discrete_dynamics_function, dynamics_function
from uav_perception_env.dynamics import rhs_numpy, rk4_step_numpy
from uav_perception_env.presets import PRESETS, get_platform


def _random_states(platform, rng, count):
    k = platform.num_rotors
    xs = rng.normal(size=(count, 13 + k))
    xs[:, 3:7] /= np.linalg.norm(xs[:, 3:7], axis=1, keepdims=True)
    xs[:, 13:] = rng.uniform(platform.omega_min**2, platform.omega_max**2, (count, k))
    us = rng.normal(scale=5e3, size=(count, k))
    return xs, us


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_continuous_dynamics_equal_simulator(name):
    platform = get_platform(name)
    f = dynamics_function(platform)
    rng = np.random.default_rng(3)
    for x, u in zip(*_random_states(platform, rng, 50), strict=True):
        expected = rhs_numpy(platform, x, u)
        got = np.asarray(f(x, u)).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-10)


@pytest.mark.parametrize("name", ["quad_x", "tilted_hexa"])
def test_erk4_matches_reference_step(name):
    platform = get_platform(name)
    F = discrete_dynamics_function(platform, 0.015)
    rng = np.random.default_rng(4)
    for x, u in zip(*_random_states(platform, rng, 20), strict=True):
        ref = rk4_step_numpy(platform, x, u, 0.015)
        got = np.asarray(F(x, u)).ravel()
        # the reference renormalises q; before that the two are the same ERK4 step
        got[3:7] /= np.linalg.norm(got[3:7])
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-9)
