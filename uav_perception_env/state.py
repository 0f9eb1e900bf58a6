"""The canonical state vector x = (p, q, v, omega, gamma) shared by simulator and NMPC.

=========  =====  ======================================  =========
field      size   meaning                                 unit
=========  =====  ======================================  =========
p          3      CoM position in the world frame W        m
q          4      attitude quaternion (w, x, y, z), B->W   -
v          3      CoM velocity in W                        m/s
omega      3      body rates in B                          rad/s
gamma      K      squared rotor rates Omega_k^2            Hz^2
=========  =====  ======================================  =========
"""

from __future__ import annotations

import numpy as np

from .platform import Platform

POS = slice(0, 3)
QUAT = slice(3, 7)
VEL = slice(7, 10)
RATE = slice(10, 13)
GAMMA_START = 13


def state_size(num_rotors: int) -> int:
    """n_x = 13 + K."""
    return GAMMA_START + num_rotors


def gamma_slice(num_rotors: int) -> slice:
    """Slice of gamma = Omega^2 in the state vector."""
    return slice(GAMMA_START, GAMMA_START + num_rotors)


def yaw_quaternion(yaw: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by ``yaw`` about world z."""
    return np.array([np.cos(yaw / 2.0), 0.0, 0.0, np.sin(yaw / 2.0)])


def hover_state(platform: Platform, position: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """State at rest, level, at ``position`` and ``yaw``, with the rotors at hover rate."""
    x = np.zeros(state_size(platform.num_rotors))
    x[POS] = position
    x[QUAT] = yaw_quaternion(yaw)
    x[gamma_slice(platform.num_rotors)] = platform.hover_gamma
    return x
