"""The wind the kernel applies (issue 11, section 2): gusts advanced by a phasor rotation per substep equal the
sum of sinusoids of realism.Realism's model, mean + sum_j a_j sin(2 pi f_j t + phi_j), to round-off over an
episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from uav_perception_env import kernels as K
from uav_perception_env.lane_integrator import LANES


def closed_form(wind: np.ndarray, t: float) -> np.ndarray:
    g = K.NUM_GUSTS
    amplitude, frequency, phase = (wind[row:row + g] for row in (K.WIND_AMP, K.WIND_FREQ, K.WIND_PHASE))
    return wind[0] + np.sum(amplitude * np.sin(2.0 * np.pi * frequency * t + phase), axis=0)


@pytest.mark.parametrize("seed", [0, 1])
def test_gusts_equal_the_sum_of_sinusoids(seed):
    env = gym.make("UAVPerception/FollowObstacles-v0", realism={"wind_force": 1.0, "gust_force": 1.5,
                                                                "gust_frequency": (0.5, 2.0)})
    env.reset(seed=seed)
    world = env.unwrapped._world
    wind = world.wind[0].copy()
    assert np.all(wind[K.WIND_AMP:K.WIND_AMP + K.NUM_GUSTS] > 0) and world.plant[0, K.P_HAS_WIND] == 1.0
    period, substeps = world.config.control_period, world.config.substeps
    pf = world.platform
    hover = 2.0 * (pf.hover_omega - pf.omega_min) / (pf.omega_max - pf.omega_min) - 1.0
    worst, steps = 0.0, 0
    for k in range(world._max_steps):
        _, _, terminated, truncated, _ = env.step(hover)
        for s in range(substeps):
            applied = world.fext[(s * 3 + np.arange(3)) * LANES]  # world 0: block 0, lane 0
            worst = max(worst, float(np.max(np.abs(applied - closed_form(wind, k * period + s * period / substeps)))))
        steps += 1
        if terminated or truncated:
            break
    assert steps > 100  # seconds of flight, thousands of rotations of each phasor
    assert worst < 1e-12  # N, on gusts of up to 0.5 N each
