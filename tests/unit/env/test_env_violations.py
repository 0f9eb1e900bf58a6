"""Constraint violations in info count only overshoots beyond the documented 1 % tolerance."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401
from uav_perception_env.info import VIOLATION_TOLERANCE, batch_info, world_info


def _info_with_body_rate(rate: float) -> tuple[dict, dict]:
    env = gym.make("UAVPerception/Follow-v0")
    env.reset(seed=0)
    world = env.unwrapped._world
    world.state[0, 10] = rate  # roll rate [rad/s], bound 1 rad/s
    world.observe(np.ones(1, dtype=bool))
    return world_info(world, 0), batch_info(world)


@pytest.mark.parametrize(("rate", "violated"), [(1.0 + 0.5 * VIOLATION_TOLERANCE, False),
                                                (1.0 + 2.0 * VIOLATION_TOLERANCE, True)])
def test_body_rate_violation_has_a_tolerance(rate, violated):
    single, batch = _info_with_body_rate(rate)
    assert single["constraint_violations"]["body_rate"] is violated
    assert bool(batch["constraint_violations"]["body_rate"][0]) is violated


def test_obstacle_violation_below_99_percent_of_d_min():
    env = gym.make("UAVPerception/Follow-v0")
    env.reset(seed=0)
    world = env.unwrapped._world
    target = env.unwrapped.episode_scenario.target.state(0.0)[0]
    d_min = env.unwrapped.episode_scenario.d_min
    for fraction, violated in ((0.995, False), (0.98, True)):
        world.state[0, 0:3] = target - np.array([fraction * d_min, 0.0, 0.0])
        world.observe(np.ones(1, dtype=bool))
        assert world_info(world, 0)["constraint_violations"]["obstacle"] is violated
        assert bool(batch_info(world)["constraint_violations"]["obstacle"][0]) is violated
