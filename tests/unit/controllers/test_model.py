"""The NMPC's model is the simulator's model (docs/design.md, "One model, written once")."""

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


@pytest.mark.parametrize("name", ["quad_x", "tilted_hexa"])
def test_model_error_terms_scale_the_rotor_force_and_add_accelerations(name):
    """continuous_dynamics(x, u, (theta, d_v, d_w)) = the plant's rhs with F_c (1 + theta), f_ext = m d_v, + d_w."""
    import casadi as ca

    from controllers.model import MODEL_ERROR_SIZE, continuous_dynamics
    from uav_perception_env.dynamics import multirotor_rhs

    platform = get_platform(name)
    nx, k = 13 + platform.num_rotors, platform.num_rotors
    x, u, e = ca.SX.sym("x", nx), ca.SX.sym("u", k), ca.SX.sym("e", MODEL_ERROR_SIZE)
    f = ca.Function("f", [x, u, e], [continuous_dynamics(platform, x, u, e)])
    rng = np.random.default_rng(5)
    for xi, ui in zip(*_random_states(platform, rng, 20), strict=True):
        theta, d_v, d_w = rng.uniform(-0.2, 0.2), rng.normal(size=3), rng.normal(size=3)
        expected = np.empty(nx)
        multirotor_rhs(expected, xi, ui, platform.mass, platform.gravity, platform.inertia, platform.inertia_inv,
                       platform.force_matrix * (1.0 + theta), platform.torque_matrix, platform.mass * d_v)
        expected[10:13] += d_w
        got = np.asarray(f(xi, ui, np.r_[theta, d_v, d_w])).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-10)
        np.testing.assert_allclose(np.asarray(f(xi, ui, np.zeros(MODEL_ERROR_SIZE))).ravel(),
                                   rhs_numpy(platform, xi, ui), rtol=1e-13, atol=1e-10)
