"""A multirotor flying its own path: a geometric position autopilot on the same plant.

Used to generate the motion of another UAV (target or obstacle) that really flies
(eq. 4.6-4.7 integrated with RK4, with its own rotor limits), rather than a kinematic curve.
The autopilot is the classic cascade: PD on position to a desired force, thrust along the
body z-axis, PD on attitude (vee of the rotation error) to a torque, and a least-squares
allocation through [F_c; M_c] to rotor rates within bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import rk4_step_numpy
from .errors import require
from .geometry import rotate
from .motion import BodyPath
from .platform import Platform
from .state import GAMMA_START, hover_state


@dataclass(frozen=True)
class AutopilotGains:
    """Gains of the cascade (position [1/s^2, 1/s], attitude [1/s^2, 1/s] scaled by J)."""

    position: float = 4.0
    velocity: float = 3.0
    attitude: float = 40.0
    body_rate: float = 10.0

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "attitude", "body_rate"):
            value = getattr(self, name)
            require(np.isfinite(value) and value > 0, f"AutopilotGains.{name}", "finite and > 0", value)


def _rotation(q: np.ndarray) -> np.ndarray:
    return np.column_stack([rotate(*q, *e) for e in np.eye(3)])


def autopilot_gamma(platform: Platform, x: np.ndarray, p_ref: np.ndarray, v_ref: np.ndarray, a_ref: np.ndarray,
                    yaw_ref: float, gains: AutopilotGains) -> np.ndarray:
    """Squared rotor rates gamma that track (p_ref, v_ref, a_ref, yaw_ref) from state x."""
    p, v, w = x[0:3], x[7:10], x[10:13]
    rot = _rotation(x[3:7])
    force = platform.mass * (a_ref + gains.position * (p_ref - p) + gains.velocity * (v_ref - v)
                             + np.array([0.0, 0.0, platform.gravity]))
    z_des = force / max(np.linalg.norm(force), 1e-9)
    x_c = np.array([np.cos(yaw_ref), np.sin(yaw_ref), 0.0])
    y_des = np.cross(z_des, x_c)
    y_des /= max(np.linalg.norm(y_des), 1e-9)
    rot_des = np.column_stack([np.cross(y_des, z_des), y_des, z_des])
    err = 0.5 * (rot_des.T @ rot - rot.T @ rot_des)
    e_rot = np.array([err[2, 1], err[0, 2], err[1, 0]])
    torque = platform.inertia @ (-gains.attitude * e_rot - gains.body_rate * w) + np.cross(w, platform.inertia @ w)
    thrust_body = rot.T @ force
    if not platform.is_fully_actuated:
        thrust_body = np.array([0.0, 0.0, force @ rot[:, 2]])
    wrench = np.concatenate([thrust_body, torque])
    gamma, *_ = np.linalg.lstsq(platform.allocation_matrix, wrench, rcond=None)
    return np.clip(gamma, platform.omega_min**2, platform.omega_max**2)


def multirotor_flight(platform: Platform, path: BodyPath, duration: float, *, yaw: float = 0.0,
                      gains: AutopilotGains | None = None, dt: float = 0.005, knot_interval: float = 0.1) -> BodyPath:
    """Fly ``platform`` along ``path`` with the autopilot and return its actual trajectory.

    The vehicle starts hovering at the path's start; rotor accelerations are limited by the
    platform's bounds. The result is a :class:`BodyPath` with knots every ``knot_interval``
    seconds holding the simulated position and velocity (Hermite interpolation between them
    is accurate to millimetres for these smooth flights).
    """
    require(duration > 0, "multirotor_flight.duration", "> 0 s", duration)
    require(0 < dt <= knot_interval, "multirotor_flight.dt", f"in (0, knot_interval = {knot_interval}] s", dt)
    steps_per_knot = int(round(knot_interval / dt))
    require(abs(steps_per_knot * dt - knot_interval) < 1e-9, "multirotor_flight.knot_interval",
            f"a multiple of dt = {dt} s", knot_interval)
    gains = gains or AutopilotGains()
    k = platform.num_rotors
    start = path.state(0.0)[0]
    x = hover_state(platform, start, yaw)
    num_knots = int(np.ceil(duration / knot_interval)) + 1
    times = np.arange(num_knots) * knot_interval
    positions = np.empty((num_knots, 3))
    velocities = np.empty((num_knots, 3))
    omega_dot_lo, omega_dot_hi = platform.omega_dot_min, platform.omega_dot_max
    for j in range(num_knots):
        positions[j], velocities[j] = x[0:3], x[7:10]
        if j == num_knots - 1:
            break
        for s in range(steps_per_knot):
            t = times[j] + s * dt
            p_ref, v_ref, a_ref = (arr.reshape(3) for arr in path.state(t))
            gamma_des = autopilot_gamma(platform, x, p_ref, v_ref, a_ref, yaw, gains)
            gamma = x[GAMMA_START:GAMMA_START + k]
            omega = np.sqrt(gamma)
            u = np.clip((gamma_des - gamma) / dt, 2 * omega * omega_dot_lo, 2 * omega * omega_dot_hi)
            x = rk4_step_numpy(platform, x, u, dt)
    return BodyPath(times, positions, velocities)
