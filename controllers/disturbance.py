"""What the nominal model does not explain: a low-pass estimate of the model mismatch.

Under mass, inertia and thrust mismatch and wind the plant accelerates differently from
the NMPC's model (eq. 4.6, nominal platform, no wind). The estimate serves twice: the residual
agent can only correct what it can see, so its observation carries it
(:class:`training.residual.ResidualObservation`), and the offset-free NMPC
(``NMPCConfig.disturbance_observer``) predicts with it, split by :class:`ModelErrorObserver`
into a thrust factor, a wind and an angular acceleration
(:func:`controllers.model.continuous_dynamics`). :class:`DisturbanceObserver` estimates:

    d_k = LPF[ (v_k - v_{k-1}) / T - (a(x_k) + a(x_{k-1})) / 2 ]            (6,)

with v = (velocity, body rates), a(x) = the nominal model's (v_dot, omega_dot) at the observed
state (``dynamics.multirotor_rhs``, the one model) and T the control period: the
trapezoidal rule makes the difference vanish for a plant that equals the model. The first
three entries are a world-frame acceleration [m/s^2] (e.g. -1.5 m/s^2 on z for a 15 % heavier
vehicle), the last three a body angular acceleration [rad/s^2]. A first-order low-pass with
time constant ``tau`` tames the differentiated observation noise: for the robustness
preset's 0.02 m/s velocity noise and tau = 0.25 s the estimate's noise is 0.08 m/s^2 (std,
measured while hovering; ``tests/unit/controllers/test_disturbance.py``).
"""

from __future__ import annotations

import numpy as np

from uav_perception_env.dynamics import rhs_numpy
from uav_perception_env.observation import ObservationLayout
from uav_perception_env.platform import Platform
from uav_perception_env.state import RATE, VEL

from .model import ANGULAR_ACCELERATION, MODEL_ERROR_SIZE, THRUST_ERROR, WIND_ACCELERATION

DISTURBANCE_SIZE = 6
MIN_THRUST_FRACTION = 0.3
""":class:`ModelErrorObserver` holds its thrust-error estimate while the model's vertical thrust
acceleration is below this fraction of g (near free fall the ratio is ill-conditioned)."""


class DisturbanceObserver:
    """Low-pass filtered residual of the nominal model's accelerations (see the module docstring).

    Args:
        platform: the nominal platform (the controller's model, not the perturbed plant).
        layout: the env's observation layout (where the own state sits).
        period: control period T [s].
        time_constant: low-pass time constant tau [s], > 0.
    """

    size = DISTURBANCE_SIZE

    def __init__(self, platform: Platform, layout: ObservationLayout, period: float,
                 time_constant: float = 0.25) -> None:
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be > 0 s (got {period!r})")
        if not (np.isfinite(time_constant) and time_constant > 0):
            raise ValueError(f"disturbance time_constant must be > 0 s (got {time_constant!r})")
        self.platform, self.layout, self.period = platform, layout, float(period)
        self.alpha = self.period / (time_constant + self.period)
        self._zero_u = np.zeros(platform.num_rotors)
        self.estimate = np.zeros(self.size)
        self._rates = np.zeros(DISTURBANCE_SIZE)
        self._accel = np.zeros(DISTURBANCE_SIZE)

    def _measure(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = self.layout.own_state(obs)
        rows = slice(VEL.start, RATE.stop)  # (velocity, body rates)
        return x[rows], rhs_numpy(self.platform, x, self._zero_u)[rows]

    def reset(self, obs: np.ndarray) -> np.ndarray:
        """Start an episode at observation ``obs``; the estimate starts at zero."""
        self._rates, self._accel = self._measure(obs)
        self.estimate = np.zeros(self.size)
        return self.estimate.copy()

    def _residual(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The unfiltered residual over the last period and the model's mean acceleration over it."""
        rates, accel = self._measure(obs)
        mean_accel = 0.5 * (accel + self._accel)
        residual = (rates - self._rates) / self.period - mean_accel
        self._rates, self._accel = rates, accel
        return residual, mean_accel

    def update(self, obs: np.ndarray) -> np.ndarray:
        """Fold in the next observation (one control period later); returns the estimate."""
        residual, _ = self._residual(obs)
        self.estimate = self.estimate + self.alpha * (residual - self.estimate)
        return self.estimate.copy()


class ModelErrorObserver(DisturbanceObserver):
    """The offset-free NMPC's model error: a thrust factor, a world acceleration, an angular one.

    Mass and thrust-coefficient mismatch scale the rotors' acceleration, R F_c gamma / m, by a
    factor; wind adds a force. The residual r of :class:`DisturbanceObserver` is split
    accordingly, before the low-pass:

        theta = r_z / a_T,z,        d_v = r - theta a_T,        d_w = r_omega

    with a_T the model's thrust acceleration (world frame, the mean over the period), so that
    the model's (1 + theta) R F_c gamma / m + d_v (:func:`controllers.model.continuous_dynamics`)
    scales with the thrust the NMPC plans instead of holding today's offset over the horizon. A
    vertical wind force is read as a thrust error. The estimate is ``(theta, d_v, d_w)``
    (``MODEL_ERROR_SIZE`` entries); theta is held while a_T,z < ``MIN_THRUST_FRACTION`` g.
    """

    size = MODEL_ERROR_SIZE

    def __init__(self, platform: Platform, layout: ObservationLayout, period: float,
                 time_constant: float = 0.25) -> None:
        super().__init__(platform, layout, period, time_constant)
        self._gravity = np.array([0.0, 0.0, platform.gravity])

    def update(self, obs: np.ndarray) -> np.ndarray:
        """Fold in the next observation (one control period later); returns ``(theta, d_v, d_w)``."""
        residual, mean_accel = self._residual(obs)
        thrust = mean_accel[:3] + self._gravity
        raw = np.empty(self.size)
        if thrust[2] >= MIN_THRUST_FRACTION * self.platform.gravity:
            raw[THRUST_ERROR] = residual[2] / thrust[2]
        else:
            raw[THRUST_ERROR] = self.estimate[THRUST_ERROR]
        raw[WIND_ACCELERATION] = residual[:3] - raw[THRUST_ERROR] * thrust
        raw[ANGULAR_ACCELERATION] = residual[3:]
        self.estimate = self.estimate + self.alpha * (raw - self.estimate)
        return self.estimate.copy()
