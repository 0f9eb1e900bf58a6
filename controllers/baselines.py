"""A simple non-predictive baseline: geometric position + attitude control that points the camera.

:class:`GeometricBaseline` decides from the observation alone (through the env's
:class:`~uav_perception_env.observation.ObservationLayout`), without any prediction of the
target or the obstacles, so that the benchmark shows what the NMPC's horizon buys.

Each decision:

1. Desired position. Follow tasks: on the line of sight, ``d_target`` short of the target
   (horizontal), at the target's height; track tasks: the reference point now.
   Desired velocity: the target's (follow) or the reference's (track).
2. Desired acceleration ``a = kp (p_d - p) + kd (v_d - v) + ki int(p_d - p)`` plus a
   repulsion from every obstacle (and the target) closer than ``d_min + margin``, clipped.
3. Geometric attitude control on SO(3) (Lee, Leok and McClamroch, 2010): thrust direction
   along ``m (a + g e3)``, yaw so that the camera's optical axis points at the target.
4. The body wrench ``(F_B, tau_B)`` is allocated to squared rotor rates with the
   pseudo-inverse of ``[F_c; M_c]`` (any platform, K >= 4), clipped to the rotor bounds and
   mapped to the env's normalised rate command (``action_mode="rate"``) or to a normalised
   rotor acceleration (``action_mode="acceleration"``).

All gains are fields of :class:`GeometricGains` (a frozen dataclass).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from uav_perception_env.camera import Camera
from uav_perception_env.errors import ConfigError, require
from uav_perception_env.observation import ObservationLayout
from uav_perception_env.platform import Platform
from uav_perception_env.scenarios import Scenario
from uav_perception_env.simulator import ACTION_MODES, CONTROL_PERIOD
from uav_perception_env.spaces import acceleration_action, rate_action


@dataclass(frozen=True)
class GeometricGains:
    """Gains and limits of :class:`GeometricBaseline`.

    Attributes:
        kp, kd, ki: position, velocity and integral gains [1/s^2, 1/s, 1/s^3] (horizontal, vertical).
        integral_limit: bound on each axis of the position-error integral [m s].
        max_acceleration: bound on the horizontal commanded acceleration [m/s^2].
        max_vertical_acceleration: bound on the vertical one [m/s^2].
        k_attitude, k_rate: attitude and body-rate gains per body axis, as natural frequency
            [rad/s] and damping ratio (torque = J (-wn^2 e_R - 2 zeta wn e_omega)).
        attitude_damping: damping ratio zeta.
        obstacle_margin: repulsion acts closer than d_min + margin [m].
        obstacle_gain: repulsive acceleration per metre of penetration [m/s^2 / m].
        closing_gain: extra repulsion per m/s of closing speed inside the margin [1/s] (reacts
            to the current relative velocity only: no prediction).
    """

    kp: tuple[float, float] = (2.0, 3.0)
    kd: tuple[float, float] = (2.6, 3.0)
    ki: tuple[float, float] = (0.3, 1.0)
    integral_limit: float = 2.0
    max_acceleration: float = 4.0
    max_vertical_acceleration: float = 4.0
    k_attitude: tuple[float, float, float] = (7.0, 7.0, 2.5)
    attitude_damping: float = 0.9
    obstacle_margin: float = 1.5
    obstacle_gain: float = 8.0
    closing_gain: float = 6.0

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "ki"):
            value = getattr(self, name)
            require(len(value) == 2 and all(np.isfinite(v) and v >= 0 for v in value), f"GeometricGains.{name}",
                    "a (horizontal, vertical) pair of finite values >= 0", value)
        require(len(self.k_attitude) == 3 and all(np.isfinite(v) and v > 0 for v in self.k_attitude),
                "GeometricGains.k_attitude", "three finite values > 0 rad/s", self.k_attitude)
        for name in ("integral_limit", "max_acceleration", "max_vertical_acceleration", "attitude_damping",
                     "obstacle_margin", "obstacle_gain", "closing_gain"):
            value = getattr(self, name)
            require(np.isfinite(value) and value >= 0, f"GeometricGains.{name}", "finite and >= 0", value)


ALLOCATION_PRIORITY = np.array([1.0, 10.0, 10.0, 0.1])  # thrust, roll, pitch, yaw torque (recovery allocation)


def _rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _vee(m: np.ndarray) -> np.ndarray:
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


class GeometricBaseline:
    """Non-predictive geometric controller that keeps the camera on the target.

    Implements the base-policy protocol of :mod:`training`: ``reset(info)`` at the start of an
    episode and ``predict(obs) -> (action, None)`` at every step.

    Args:
        platform: the nominal platform (its mass, inertia and allocation are the model).
        camera: the camera, whose optical axis is turned toward the target.
        layout: the observation layout of the env.
        scenario: the env's scenario (d_min, d_target; replaced by the episode's at reset).
        control_period: env control period [s] (integral and rate-command ramp).
        action_mode: ``"rate"`` or ``"acceleration"``, as the env.
        gains: :class:`GeometricGains`.
    """

    def __init__(self, platform: Platform, camera: Camera, layout: ObservationLayout, scenario: Scenario,
                 control_period: float = CONTROL_PERIOD, action_mode: str = "rate",
                 gains: GeometricGains | None = None) -> None:
        require(action_mode in ACTION_MODES, "action_mode", f"one of {ACTION_MODES}", action_mode)
        require(control_period > 0, "control_period", "> 0 s", control_period)
        if layout.num_rotors != platform.num_rotors:
            raise ConfigError(f"layout.num_rotors ({layout.num_rotors}) must equal platform.num_rotors "
                              f"({platform.num_rotors})")
        self.platform, self.camera, self.layout = platform, camera, layout
        self.control_period = float(control_period)
        self.action_mode = action_mode
        self.gains = gains or GeometricGains()
        self._allocation_pinv = np.linalg.pinv(platform.allocation_matrix)
        axis = camera.optical_axis_body
        self._camera_yaw_offset = float(np.arctan2(axis[1], axis[0])) if np.hypot(axis[0], axis[1]) > 1e-6 else 0.0
        wn = np.asarray(self.gains.k_attitude, dtype=float)
        self._k_r = wn**2
        self._k_w = 2.0 * self.gains.attitude_damping * wn
        self._scenario = scenario
        self._integral = np.zeros(3)
        self.last_info: dict = {}

    @classmethod
    def from_env(cls, env, gains: GeometricGains | None = None) -> GeometricBaseline:
        """Build from a (possibly wrapped) env's nominal model, camera, layout and scenario."""
        base = env.unwrapped
        return cls(base.platform, base.camera, base.observation_layout, base.scenario,
                   control_period=base.sim_config.control_period, action_mode=base.sim_config.action_mode,
                   gains=gains)

    def reset(self, info: dict | None = None) -> None:
        """Start an episode; ``info["scenario"]`` (the reset info) sets d_min and d_target."""
        self._integral[:] = 0.0
        if info is not None and isinstance(info.get("scenario"), Scenario):
            self._scenario = info["scenario"]
        self.last_info = {}

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        """Rotor-level action in [-1, 1]^K for one observation; returns ``(action, None)``."""
        o = self.layout.unpack(np.asarray(obs, dtype=np.float64))
        g = self.gains
        v = o["velocity"]
        r_tgt = o["target_rel_position"]
        sc = self._scenario
        if o["has_reference"][0] > 0.5:
            e_p = o["reference_rel_positions"][0].copy()
            v_d = o["reference_velocity"].copy()
        else:
            horizontal = np.array([r_tgt[0], r_tgt[1], 0.0])
            dist_h = float(np.linalg.norm(horizontal))
            e_p = r_tgt.copy()
            if dist_h > 1e-6:
                e_p -= sc.d_target * horizontal / dist_h
            v_d = o["target_velocity"].copy()
        self._integral = np.clip(self._integral + e_p * self.control_period, -g.integral_limit, g.integral_limit)
        kp = np.array([g.kp[0], g.kp[0], g.kp[1]])
        kd = np.array([g.kd[0], g.kd[0], g.kd[1]])
        ki = np.array([g.ki[0], g.ki[0], g.ki[1]])
        acc = kp * e_p + kd * (v_d - v) + ki * self._integral
        acc += self._repulsion(o, r_tgt, v, sc)
        acc = self._clip_acceleration(acc)
        yaw = float(np.arctan2(r_tgt[1], r_tgt[0])) - self._camera_yaw_offset
        action, thrust = self._attitude_action(o, acc, yaw)
        self.last_info = {"position_error": float(np.linalg.norm(e_p)), "thrust": thrust}
        return action, None

    def brake(self, obs: np.ndarray) -> np.ndarray:
        """Level and brake: the attitude control of :meth:`predict` on a = -kd v (clipped), yaw held.

        A recovery action from any finite attitude and speed (no target, no obstacle): it turns the
        thrust against the velocity and gravity, the yaw kept where it is.
        """
        o = self.layout.unpack(np.asarray(obs, dtype=np.float64))
        g = self.gains
        kd = np.array([g.kd[0], g.kd[0], g.kd[1]])
        acc = -kd * o["velocity"]
        acc = self._clip_acceleration(acc)
        heading = _rotation(o["quaternion"])[:, 0]
        yaw = float(np.arctan2(heading[1], heading[0])) if np.hypot(heading[0], heading[1]) > 1e-6 else 0.0
        return self._attitude_action(o, acc, yaw, reachable=True)[0]

    def _clip_acceleration(self, acc: np.ndarray) -> np.ndarray:
        """Horizontal norm to ``max_acceleration``, vertical to ``max_vertical_acceleration``."""
        g = self.gains
        acc = acc.copy()
        h = np.linalg.norm(acc[:2])
        if h > g.max_acceleration:
            acc[:2] *= g.max_acceleration / h
        acc[2] = np.clip(acc[2], -g.max_vertical_acceleration, g.max_vertical_acceleration)
        return acc

    def _attitude_action(self, o: dict, acc: np.ndarray, yaw: float,
                         reachable: bool = False) -> tuple[np.ndarray, float]:
        """Steps 3-4: geometric attitude control towards m (a + g e3) with body x-axis heading ``yaw``, then
        allocation to the env's normalised action; returns (action, collective thrust [N]).

        ``reachable``: allocate within the rotor rates reachable in one control period (the Omega_dot
        bounds) by bounded least squares, roll and pitch torque first (:meth:`_reachable_allocation`),
        instead of the pseudo-inverse clipped to the Omega bounds.
        """
        pf = self.platform
        force_world = pf.mass * (acc + np.array([0.0, 0.0, pf.gravity]))
        force_world[2] = max(force_world[2], 0.2 * pf.mass * pf.gravity)
        rot = _rotation(o["quaternion"])
        b3 = force_world / np.linalg.norm(force_world)
        b1c = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        b2 = np.cross(b3, b1c)
        b2 /= np.linalg.norm(b2)
        rot_d = np.column_stack([np.cross(b2, b3), b2, b3])
        e_r = 0.5 * _vee(rot_d.T @ rot - rot.T @ rot_d)
        w = o["body_rates"]
        torque = pf.inertia @ (-self._k_r * e_r - self._k_w * w) + np.cross(w, pf.inertia @ w)
        thrust = float(force_world @ rot[:, 2])
        wrench = np.concatenate([[0.0, 0.0, thrust], torque])
        if reachable:
            gamma = self._reachable_allocation(wrench, o["rotor_rates"])
        else:
            gamma = np.clip(self._allocation_pinv @ wrench, pf.omega_min**2, pf.omega_max**2)
        omega_cmd = np.sqrt(gamma)
        if self.action_mode == "rate":
            action = rate_action(pf, omega_cmd)
        else:
            action = acceleration_action(pf, (omega_cmd - o["rotor_rates"]) / self.control_period)
        return np.clip(action, -1.0, 1.0).astype(np.float32), thrust

    def _reachable_allocation(self, wrench: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """gamma in the box reachable within one period, minimising the prioritised wrench error.

        Rows (thrust, tau_x, tau_y, tau_z) of [F_c; M_c], each scaled to unit norm, weighted by
        ``ALLOCATION_PRIORITY``: with rotors far from the hover mix (e.g. after a hard yaw), the
        pseudo-inverse's command is reached only after the rotors' slew, and the roll and pitch
        torque of the transit tips the vehicle over; this keeps the torque that levels it first.
        """
        pf = self.platform
        omega = np.clip(np.asarray(omega, dtype=float), pf.omega_min, pf.omega_max)
        lo = np.clip(omega + pf.omega_dot_min * self.control_period, pf.omega_min, pf.omega_max) ** 2
        hi = np.clip(omega + pf.omega_dot_max * self.control_period, pf.omega_min, pf.omega_max) ** 2
        rows = pf.allocation_matrix[2:]
        scale = ALLOCATION_PRIORITY / np.linalg.norm(rows, axis=1)
        res = lsq_linear(scale[:, None] * rows, scale * wrench[2:], bounds=(lo, hi))
        return np.clip(res.x, lo, hi)

    def _repulsion(self, o: dict, r_tgt: np.ndarray, v: np.ndarray, sc: Scenario) -> np.ndarray:
        g = self.gains
        radius = sc.d_min + g.obstacle_margin
        # The target is an obstacle too, but its repulsion must vanish at the desired distance.
        bodies = [(r_tgt, o["target_velocity"], min(radius, sc.d_target), False)]
        bodies += [(r, vo, radius, True) for r, vo, m in zip(o["obstacle_rel_positions"], o["obstacle_velocities"],
                                                             o["obstacle_mask"], strict=True) if m > 0.5]
        acc = np.zeros(3)
        for r, v_obs, rad, damp in bodies:
            d = float(np.linalg.norm(r))
            if 1e-6 < d < rad:
                u = r / d
                push = g.obstacle_gain * (rad - d)
                if damp:
                    closing = float(u @ (v - v_obs))  # > 0 when the gap shrinks
                    push += g.closing_gain * max(closing, 0.0) * (rad - d) / rad * rad / max(d, 1e-3)
                acc -= push * u
        return acc
