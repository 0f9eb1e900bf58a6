"""The NMPC's model: eq. 4.6-4.7 as CasADi expressions, built from the simulator's source.

The symbolic right-hand side is obtained by calling
:func:`uav_perception_env.dynamics.multirotor_rhs` with CasADi SX symbols, so the plant and
the controller integrate one model (docs/design.md, "One model, written once"). The shooting
intervals use ERK4 on the NMPC's own grid (``dt = 0.015 s``), finer-than-predicted plant
integration stays in the env.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from uav_perception_env.dynamics import multirotor_rhs
from uav_perception_env.platform import Platform
from uav_perception_env.state import RATE, state_size

MODEL_ERROR_SIZE = 7
"""Entries of the model's error terms: thrust factor error theta (1), world acceleration d_v (3), body angular
acceleration d_w (3); see :func:`continuous_dynamics`."""
THRUST_ERROR = 0
WIND_ACCELERATION = slice(1, 4)
ANGULAR_ACCELERATION = slice(4, 7)


def continuous_dynamics(platform: Platform, x: ca.SX, u: ca.SX, model_error: ca.SX | None = None) -> ca.SX:
    """x_dot = F(x, u) (eq. 4.6-4.7) for SX vectors ``x`` (n_x) and ``u`` (K).

    ``model_error`` = (theta, d_v, d_w) (``MODEL_ERROR_SIZE`` entries; ``None``: zero, the nominal
    model of the thesis) is the offset-free NMPC's model of the mismatch
    (:class:`~controllers.disturbance.ModelErrorObserver`): the rotor force F_c gamma is scaled by
    1 + theta (mass and thrust-coefficient error), d_v is a world-frame acceleration added through
    the plant's external-force input (f_ext = m d_v, the input the env drives with wind), and d_w a
    body angular acceleration added to omega_dot.
    """
    nx = state_size(platform.num_rotors)
    out: list = [None] * nx
    force_matrix = np.asarray(platform.force_matrix)
    if model_error is None:
        force, angular = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    else:
        force_matrix = ca.SX(force_matrix) * (1.0 + model_error[THRUST_ERROR])
        wind, angular_acceleration = model_error[WIND_ACCELERATION], model_error[ANGULAR_ACCELERATION]
        force = tuple(platform.mass * wind[i] for i in range(3))
        angular = tuple(angular_acceleration[i] for i in range(3))
    multirotor_rhs(out, [x[i] for i in range(nx)], [u[k] for k in range(platform.num_rotors)], platform.mass,
                   platform.gravity, np.asarray(platform.inertia), np.asarray(platform.inertia_inv),
                   force_matrix, np.asarray(platform.torque_matrix), force)
    for i in range(3):
        out[RATE.start + i] = out[RATE.start + i] + angular[i]
    return ca.vertcat(*[ca.SX(o) if not isinstance(o, ca.SX) else o for o in out])


def dynamics_function(platform: Platform) -> ca.Function:
    """CasADi Function ``f(x, u) -> x_dot``."""
    x = ca.SX.sym("x", state_size(platform.num_rotors))
    u = ca.SX.sym("u", platform.num_rotors)
    return ca.Function("f", [x, u], [continuous_dynamics(platform, x, u)], ["x", "u"], ["xdot"])


def erk4(platform: Platform, x: ca.SX, u: ca.SX, dt: float, steps: int = 1,
         model_error: ca.SX | None = None) -> ca.SX:
    """ERK4 discretisation x_{i+1} = F_d(x_i, u_i) with u held over ``dt`` (eq. 3.15).

    ``model_error``: the error terms of :func:`continuous_dynamics`, held over the interval.

    No quaternion renormalisation inside the prediction (it would add a non-smooth-looking
    division); the RTI re-embeds the measured, unit quaternion at every step.
    """
    h = dt / steps
    xk = x
    for _ in range(steps):
        k1 = continuous_dynamics(platform, xk, u, model_error)
        k2 = continuous_dynamics(platform, xk + 0.5 * h * k1, u, model_error)
        k3 = continuous_dynamics(platform, xk + 0.5 * h * k2, u, model_error)
        k4 = continuous_dynamics(platform, xk + h * k3, u, model_error)
        xk = xk + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return xk


def discrete_dynamics_function(platform: Platform, dt: float, steps: int = 1) -> ca.Function:
    """CasADi Function ``F(x, u) -> x_next`` (ERK4, ``steps`` substeps of ``dt / steps``)."""
    x = ca.SX.sym("x", state_size(platform.num_rotors))
    u = ca.SX.sym("u", platform.num_rotors)
    return ca.Function("F", [x, u], [erk4(platform, x, u, dt, steps)], ["x", "u"], ["x_next"])
