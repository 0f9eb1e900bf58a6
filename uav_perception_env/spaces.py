"""Gymnasium spaces of the envs, built from the observation layout and the platform."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .observation import ObservationLayout
from .platform import Platform
from .scenarios import Scenario


def action_space(platform: Platform) -> spaces.Box:
    """Box(-1, 1, (K,), float32): one normalised command per rotor."""
    k = platform.num_rotors
    return spaces.Box(-np.ones(k, np.float32), np.ones(k, np.float32), dtype=np.float32)


def rate_action(platform: Platform, omega: np.ndarray) -> np.ndarray:
    """Rate-mode action for rotor-rate commands ``omega`` [Hz]: 2 (omega - omega_min) / (omega_max - omega_min) - 1.

    Not clipped: a command outside [omega_min, omega_max] maps outside [-1, 1].
    """
    return 2.0 * (np.asarray(omega, dtype=float) - platform.omega_min) / (platform.omega_max - platform.omega_min) - 1.0


def acceleration_action(platform: Platform, omega_dot: np.ndarray) -> np.ndarray:
    """Acceleration-mode action for rotor accelerations ``omega_dot`` [Hz/s]: omega_dot / omega_dot_max where
    >= 0, else -omega_dot / omega_dot_min (the inverse of the plant's mapping). Not clipped."""
    omega_dot = np.asarray(omega_dot, dtype=float)
    return np.where(omega_dot >= 0, omega_dot / platform.omega_dot_max, -omega_dot / platform.omega_dot_min)


def rate_command(platform: Platform, action: np.ndarray) -> np.ndarray:
    """The rotor-rate command [Hz] of a rate-mode action, the inverse of :func:`rate_action`."""
    span = platform.omega_max - platform.omega_min
    return platform.omega_min + 0.5 * (np.asarray(action, dtype=float) + 1.0) * span


MAX_OBSERVED_SPEED = 100.0  # m/s, far beyond anything the plant reaches before it terminates
MAX_OBSERVED_BODY_RATE = 100.0  # rad/s
MAX_OBSERVED_TIME = 1e4  # s


def observation_space(layout: ObservationLayout, platform: Platform, scenario: Scenario) -> spaces.Box:
    """Box with physical bounds per field, by each field's ``FieldSpec.bounds`` kind: positions within the
    arena (plus margin), relative positions within its diameter, speeds, body rates, the quaternion,
    rotor rates, flags, times."""
    lo, hi = np.asarray(scenario.arena_low, float), np.asarray(scenario.arena_high, float)
    margin = 10.0
    extent = float(np.max(np.abs(np.concatenate([lo, hi])))) + margin
    span = 2.0 * extent * np.sqrt(3.0)
    bounds = {"position": (-extent, extent), "relative": (-span, span),
              "speed": (-MAX_OBSERVED_SPEED, MAX_OBSERVED_SPEED),
              "body_rate": (-MAX_OBSERVED_BODY_RATE, MAX_OBSERVED_BODY_RATE), "unit": (-1.0, 1.0),
              "rotor": (platform.omega_min, platform.omega_max), "flag": (0.0, 1.0), "time": (0.0, MAX_OBSERVED_TIME)}
    low = np.empty(layout.size, dtype=np.float32)
    high = np.empty(layout.size, dtype=np.float32)
    for spec, sl in zip(layout.specs, layout.slices.values(), strict=True):
        low[sl], high[sl] = bounds[spec.bounds]
    return spaces.Box(low, high, dtype=np.float32)
