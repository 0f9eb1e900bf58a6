"""The arena check (``PlanCheck.arena``): the stopping point of a state against the arena, and the ladder it drives."""

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401
from controllers import FallbackRung, NMPCConfig, NMPCPolicy
from controllers.plan_check import ArenaCheck, PlanCheck
from uav_perception_env.errors import ConfigError
from uav_perception_env.state import VEL

LOW, HIGH = np.array([-15.0, -15.0, -10.0]), np.array([15.0, 15.0, 10.0])


def _state(p, v):
    x = np.zeros(17)
    x[:3], x[3], x[VEL] = p, 1.0, v
    return x


@pytest.mark.parametrize("axis, sign, bound", [(0, 1, 15.0), (0, -1, 15.0), (1, 1, 15.0), (2, -1, 10.0)])
def test_stopping_point_on_each_axis_and_side(axis, sign, bound):
    check = ArenaCheck(deceleration=2.0, margin=0.5)
    p, v = np.zeros(3), np.zeros(3)
    p[axis] = sign * (bound - 3.0)
    # stopping distance v^2 / (2 a_b): 4 m/s -> 4 m (past the wall), 2 m/s -> 1 m (inside, 1.5 m from the margin)
    v[axis] = sign * 4.0
    expected = f"stopping point {'xyz'[axis]} = {sign * (bound + 1):.2f} m"
    assert check.violation(LOW, HIGH, _state(p, v)).startswith(expected)
    v[axis] = sign * 2.0
    assert check.violation(LOW, HIGH, _state(p, v)) == ""
    v[axis] = -sign * 4.0  # away from that wall
    assert check.violation(LOW, HIGH, _state(p, v)) == ""


def test_margin_and_the_first_node_of_a_plan():
    check = ArenaCheck(deceleration=2.0, margin=1.0)
    plan = np.stack([_state([13.5, 0, 0], [0, 0, 0]), _state([13.0, 0, 0], [2.0, 0, 0]),
                     _state([0, -14.2, 0], [0, 0, 0])])
    assert check.violation(LOW, HIGH, plan[:1]) == "" and ArenaCheck(margin=2.0).violation(LOW, HIGH, plan[:1])
    # node 1 stops at 13 + 1 = 14 = 15 - margin: on the edge, inside; node 2 stands 0.8 m from the wall: outside
    assert check.violation(LOW, HIGH, plan) == "stopping point y = -14.20 m outside the arena (node 2)"
    plan[1, VEL.start] = 2.1
    assert check.violation(LOW, HIGH, plan) == "stopping point x = 14.10 m outside the arena (node 1)"
    plan[0, 1] = np.nan
    assert check.violation(LOW, HIGH, plan) == "non-finite state"


@pytest.mark.parametrize("kw", [{"deceleration": 0.0}, {"deceleration": -1.0}, {"deceleration": np.inf},
                                {"margin": -0.1}, {"margin": np.nan}])
def test_bad_parameters_are_refused(kw):
    with pytest.raises(ConfigError, match="ArenaCheck." + next(iter(kw))):
        ArenaCheck(**kw)


def test_plan_check_takes_only_an_arena_check():
    with pytest.raises(ConfigError, match="PlanCheck.arena"):
        PlanCheck(arena=2.0)


def test_a_uav_that_cannot_stop_in_the_arena_flies_the_recover_rung():
    """The NMPC near the wall of FollowObstaclesRandom-v0, flying at it: without the check the ladder lets the
    NMPC fly; with it the measured state's stopping point is outside, and the policy brakes (``recover``)."""
    env = gym.make("UAVPerception/FollowObstaclesRandom-v0")
    obs, info = env.reset(seed=0)
    lay = env.unwrapped.observation_layout
    obs = obs.copy()
    obs[lay.slices["position"]] = [13.0, 0.0, 0.0]
    obs[lay.slices["velocity"]] = [3.0, 0.0, 0.0]  # stops 2.25 m further at 2 m/s^2: 15.25 m, the wall is at 15
    verdicts = {}
    for arena in (None, ArenaCheck()):
        policy = NMPCPolicy.from_env(env, NMPCConfig(plan_check=replace(PlanCheck(), arena=arena)), horizon=20)
        policy.reset(info)
        action, _ = policy.predict(obs)
        assert np.all(np.isfinite(action))
        verdicts[arena is None] = (policy.last_info["plan_check"], policy.last_info["fallback_rung"])
    env.close()
    assert "stopping point" not in verdicts[True][0]
    assert verdicts[False][0].startswith("stopping point x") and verdicts[False][1] is FallbackRung.RECOVER
