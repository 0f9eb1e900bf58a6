"""Helpers shared by the env tests (actions from rotor rates, rollouts)."""

from __future__ import annotations

import numpy as np

from uav_perception_env import Platform


def rate_action(platform: Platform, omega: np.ndarray | float) -> np.ndarray:
    """The rate-mode action that commands rotor rates ``omega`` [Hz] (inverse of kernels._rotor_input)."""
    omega = np.broadcast_to(np.asarray(omega, dtype=np.float64), (platform.num_rotors,))
    return 2.0 * (omega - platform.omega_min) / (platform.omega_max - platform.omega_min) - 1.0


def hover_action(platform: Platform) -> np.ndarray:
    """Rate-mode action holding every rotor at the platform's hover rate."""
    return rate_action(platform, platform.hover_omega)
