"""Scalar quaternion and rotation formulas (section 3.1.3).

Written as plain arithmetic on indexable inputs so that the same source compiles with
``numba.njit`` for the simulator and builds CasADi SX expressions for the NMPC.
Quaternions are (w, x, y, z), Hamilton product, and map body to world.
"""

from __future__ import annotations

from ._numba_cache import inlined


@inlined
def rotate(qw, qx, qy, qz, vx, vy, vz):
    """R(q) v (eq. 3.6-3.7): a body vector expressed in the world frame."""
    r00 = qw * qw + qx * qx - qy * qy - qz * qz
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = qw * qw - qx * qx + qy * qy - qz * qz
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = qw * qw - qx * qx - qy * qy + qz * qz
    return (
        r00 * vx + r01 * vy + r02 * vz,
        r10 * vx + r11 * vy + r12 * vz,
        r20 * vx + r21 * vy + r22 * vz,
    )


@inlined
def rotate_inverse(qw, qx, qy, qz, vx, vy, vz):
    """R(q)^T v: a world vector expressed in the body frame."""
    return rotate(qw, -qx, -qy, -qz, vx, vy, vz)


@inlined
def quat_derivative(qw, qx, qy, qz, wx, wy, wz):
    """q_dot = 1/2 q o (0, omega) with omega in the body frame (eq. 4.6)."""
    return (
        0.5 * (-qx * wx - qy * wy - qz * wz),
        0.5 * (qw * wx + qy * wz - qz * wy),
        0.5 * (qw * wy + qz * wx - qx * wz),
        0.5 * (qw * wz + qx * wy - qy * wx),
    )


@inlined
def matvec3(m, vx, vy, vz):
    """m @ (vx, vy, vz) for a 3x3 numeric matrix ``m``."""
    return (
        m[0, 0] * vx + m[0, 1] * vy + m[0, 2] * vz,
        m[1, 0] * vx + m[1, 1] * vy + m[1, 2] * vz,
        m[2, 0] * vx + m[2, 1] * vy + m[2, 2] * vz,
    )
