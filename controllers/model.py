"""The NMPC's model: eq. 4.6-4.7 as CasADi expressions, built from the simulator's source.

The symbolic right-hand side is obtained by calling
:func:`uav_perception_env.dynamics.multirotor_rhs` with CasADi SX symbols, so the plant and
the controller integrate one model (DESIGN.md, "One model, written once"). The shooting
intervals use ERK4 on the NMPC's own grid (``dt = 0.015 s``), finer-than-predicted plant
integration stays in the env.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from uav_perception_env.dynamics import multirotor_rhs
from uav_perception_env.platform import Platform
from uav_perception_env.state import state_size


def continuous_dynamics(platform: Platform, x: ca.SX, u: ca.SX) -> ca.SX:
    """x_dot = F(x, u) (eq. 4.6-4.7) for SX vectors ``x`` (n_x) and ``u`` (K), nominal (no wind)."""
    nx = state_size(platform.num_rotors)
    out: list = [None] * nx
    multirotor_rhs(out, [x[i] for i in range(nx)], [u[k] for k in range(platform.num_rotors)], platform.mass,
                   platform.gravity, np.asarray(platform.inertia), np.asarray(platform.inertia_inv),
                   np.asarray(platform.force_matrix), np.asarray(platform.torque_matrix), (0.0, 0.0, 0.0))
    return ca.vertcat(*[ca.SX(o) if not isinstance(o, ca.SX) else o for o in out])


def dynamics_function(platform: Platform) -> ca.Function:
    """CasADi Function ``f(x, u) -> x_dot``."""
    x = ca.SX.sym("x", state_size(platform.num_rotors))
    u = ca.SX.sym("u", platform.num_rotors)
    return ca.Function("f", [x, u], [continuous_dynamics(platform, x, u)], ["x", "u"], ["xdot"])


def erk4(platform: Platform, x: ca.SX, u: ca.SX, dt: float, steps: int = 1) -> ca.SX:
    """ERK4 discretisation x_{i+1} = F_d(x_i, u_i) with u held over ``dt`` (eq. 3.15).

    No quaternion renormalisation inside the prediction (it would add a non-smooth-looking
    division); the RTI re-embeds the measured, unit quaternion at every step.
    """
    h = dt / steps
    xk = x
    for _ in range(steps):
        k1 = continuous_dynamics(platform, xk, u)
        k2 = continuous_dynamics(platform, xk + 0.5 * h * k1, u)
        k3 = continuous_dynamics(platform, xk + 0.5 * h * k2, u)
        k4 = continuous_dynamics(platform, xk + h * k3, u)
        xk = xk + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return xk


def discrete_dynamics_function(platform: Platform, dt: float, steps: int = 1) -> ca.Function:
    """CasADi Function ``F(x, u) -> x_next`` (ERK4, ``steps`` substeps of ``dt / steps``)."""
    x = ca.SX.sym("x", state_size(platform.num_rotors))
    u = ca.SX.sym("u", platform.num_rotors)
    return ca.Function("F", [x, u], [erk4(platform, x, u, dt, steps)], ["x", "u"], ["x_next"])
