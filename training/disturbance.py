"""What the nominal model does not explain: a low-pass estimate of the model mismatch.

Under mass, inertia and thrust mismatch and wind the plant accelerates differently from
the NMPC's model (eq. 4.6, nominal platform, no wind). The residual agent can only correct
what it can see, so its observation carries this estimate:

    d_k = LPF[ (v_k - v_{k-1}) / T - (a(x_k) + a(x_{k-1})) / 2 ]            (6,)

with v = (velocity, body rates), a(x) = the nominal model's (v_dot, omega_dot) at the observed
state (``dynamics.multirotor_rhs``, the one model) and T the control period: the
trapezoidal rule makes the difference vanish for a plant that equals the model. The first
three entries are a world-frame acceleration [m/s^2] (e.g. -1.5 m/s^2 on z for a 15 % heavier
vehicle), the last three a body angular acceleration [rad/s^2]. A first-order low-pass with
time constant ``tau`` tames the differentiated observation noise: for the robustness
preset's 0.02 m/s velocity noise and tau = 0.25 s the estimate's noise is 0.08 m/s^2 (std,
measured while hovering; ``tests/unit/training/test_training_disturbance.py``).
"""

from __future__ import annotations

import numpy as np

from uav_perception_env.dynamics import rhs_numpy
from uav_perception_env.observation import ObservationLayout
from uav_perception_env.platform import Platform

DISTURBANCE_SIZE = 6


class DisturbanceObserver:
    """Low-pass filtered residual of the nominal model's accelerations (see the module docstring).

    Args:
        platform: the nominal platform (the controller's model, not the perturbed plant).
        layout: the env's observation layout (where the own state sits).
        period: control period T [s].
        time_constant: low-pass time constant tau [s], > 0.
    """

    def __init__(self, platform: Platform, layout: ObservationLayout, period: float,
                 time_constant: float = 0.25) -> None:
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be > 0 s (got {period!r})")
        if not (np.isfinite(time_constant) and time_constant > 0):
            raise ValueError(f"disturbance time_constant must be > 0 s (got {time_constant!r})")
        self.platform, self.layout, self.period = platform, layout, float(period)
        self.alpha = self.period / (time_constant + self.period)
        self._zero_u = np.zeros(platform.num_rotors)
        self.estimate = np.zeros(DISTURBANCE_SIZE)
        self._rates = np.zeros(DISTURBANCE_SIZE)
        self._accel = np.zeros(DISTURBANCE_SIZE)

    def _measure(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = self.layout.own_state(obs)
        return x[7:13], rhs_numpy(self.platform, x, self._zero_u)[7:13]

    def reset(self, obs: np.ndarray) -> np.ndarray:
        """Start an episode at observation ``obs``; the estimate starts at zero."""
        self._rates, self._accel = self._measure(obs)
        self.estimate = np.zeros(DISTURBANCE_SIZE)
        return self.estimate.copy()

    def update(self, obs: np.ndarray) -> np.ndarray:
        """Fold in the next observation (one control period later); returns the estimate."""
        rates, accel = self._measure(obs)
        residual = (rates - self._rates) / self.period - 0.5 * (accel + self._accel)
        self.estimate = self.estimate + self.alpha * (residual - self.estimate)
        self._rates, self._accel = rates, accel
        return self.estimate.copy()
