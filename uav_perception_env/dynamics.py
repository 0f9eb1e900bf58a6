"""Multirotor dynamics, eq. 4.6-4.7, written once.

:func:`multirotor_rhs` is plain scalar arithmetic over indexable inputs. The simulator
compiles it with numba (:mod:`uav_perception_env.kernels`); the NMPC calls it with CasADi
SX symbols (``controllers.model``). A test holds the two equal on random states.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from .geometry import matvec3, quat_derivative, rotate
from .platform import Platform
from .state import GAMMA_START, state_size


@register_jitable(inline="always")
def multirotor_rhs(out, x, u, mass, gravity, inertia, inertia_inv, force_matrix, torque_matrix,
                   external_force):
    """Write x_dot = F(x, u) into ``out`` (eq. 4.6 and gamma_dot = u, eq. 4.7).

    Args:
        out: writable sequence of length n_x = 13 + K (numpy array or Python list).
        x: state (p, q, v, omega, gamma), see :mod:`uav_perception_env.state`.
        u: gamma_dot [Hz^2/s], length K.
        mass, gravity: m [kg], g [m/s^2].
        inertia, inertia_inv: J and J^{-1}, (3, 3) arrays.
        force_matrix, torque_matrix: F_c and M_c, (3, K) arrays (eq. 4.4-4.5).
        external_force: world-frame disturbance force [N], length 3 (wind; zero nominal).
    """
    num_rotors = force_matrix.shape[1]
    qw = x[3]
    qx = x[4]
    qy = x[5]
    qz = x[6]
    wx = x[10]
    wy = x[11]
    wz = x[12]
    fx = 0.0
    fy = 0.0
    fz = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for k in range(num_rotors):
        g_k = x[GAMMA_START + k]
        fx = fx + force_matrix[0, k] * g_k
        fy = fy + force_matrix[1, k] * g_k
        fz = fz + force_matrix[2, k] * g_k
        tx = tx + torque_matrix[0, k] * g_k
        ty = ty + torque_matrix[1, k] * g_k
        tz = tz + torque_matrix[2, k] * g_k
    ax, ay, az = rotate(qw, qx, qy, qz, fx, fy, fz)
    dqw, dqx, dqy, dqz = quat_derivative(qw, qx, qy, qz, wx, wy, wz)
    jx, jy, jz = matvec3(inertia, wx, wy, wz)
    # J^{-1} (-omega x J omega + M_c gamma)
    mx = tx - (wy * jz - wz * jy)
    my = ty - (wz * jx - wx * jz)
    mz = tz - (wx * jy - wy * jx)
    dwx, dwy, dwz = matvec3(inertia_inv, mx, my, mz)
    out[0] = x[7]
    out[1] = x[8]
    out[2] = x[9]
    out[3] = dqw
    out[4] = dqx
    out[5] = dqy
    out[6] = dqz
    out[7] = (ax + external_force[0]) / mass
    out[8] = (ay + external_force[1]) / mass
    out[9] = (az + external_force[2]) / mass - gravity
    out[10] = dwx
    out[11] = dwy
    out[12] = dwz
    for k in range(num_rotors):
        out[GAMMA_START + k] = u[k]


def rhs_numpy(platform: Platform, x: np.ndarray, u: np.ndarray,
              external_force: np.ndarray | None = None) -> np.ndarray:
    """x_dot for one state with numpy inputs (reference implementation, uncompiled)."""
    out = np.empty(state_size(platform.num_rotors))
    f_ext = np.zeros(3) if external_force is None else np.asarray(external_force, dtype=float)
    multirotor_rhs(out, np.asarray(x, dtype=float), np.asarray(u, dtype=float), platform.mass,
                   platform.gravity, platform.inertia, platform.inertia_inv, platform.force_matrix,
                   platform.torque_matrix, f_ext)
    return out


def rk4_step_numpy(platform: Platform, x: np.ndarray, u: np.ndarray, dt: float,
                   external_force: np.ndarray | None = None) -> np.ndarray:
    """One ERK4 step of length ``dt`` with ``u`` held, then quaternion renormalisation."""
    k1 = rhs_numpy(platform, x, u, external_force)
    k2 = rhs_numpy(platform, x + 0.5 * dt * k1, u, external_force)
    k3 = rhs_numpy(platform, x + 0.5 * dt * k2, u, external_force)
    k4 = rhs_numpy(platform, x + dt * k3, u, external_force)
    x_next = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    x_next[3:7] /= np.linalg.norm(x_next[3:7])
    return x_next
