"""Closed-loop outcomes of the NMPC on the thesis scenarios (issue 3, chapter 5)."""

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401
from controllers import NMPCConfig, NMPCPolicy
from controllers.plan_check import ArenaCheck, PlanCheck
from controllers.rollout import run_episode
from controllers.weights import FOLLOWER_TERMINAL_VELOCITY, follower


def _episode(env_id, ocp_overrides=None, **env_kwargs):
    env = gym.make(env_id, **env_kwargs)
    policy = NMPCPolicy.from_env(env, **(ocp_overrides or {}))
    rec = run_episode(env, policy, seed=0)
    env.close()
    return rec


def _assert_safe(rec, d_min):
    m = rec.metrics()
    assert not rec.terminated, rec.termination_reason
    assert rec.truncated
    assert m["min_obstacle_distance"] >= 0.95 * d_min
    assert m["min_target_distance"] >= 0.95 * d_min
    assert m["target_in_view_fraction"] >= 0.95
    return m


@pytest.mark.slow
@pytest.mark.parametrize("platform", ["quad_x", "tilted_hexa"])
def test_follow_obstacles(platform):
    rec = _episode("UAVPerception/FollowObstacles-v0", platform=platform)
    _assert_safe(rec, rec.scenario.d_min)


@pytest.mark.slow
def test_track_trajectory_ends_at_goal():
    rec = _episode("UAVPerception/TrackTrajectory-v0")
    _assert_safe(rec, rec.scenario.d_min)
    assert np.linalg.norm(np.asarray(rec.positions[-1]) - np.array([4.0, 2.0, 0.0])) <= 0.1


@pytest.mark.slow
def test_follow_regains_target_after_rapid_turn():
    rec = _episode("UAVPerception/Follow-v0")
    in_fov = np.asarray(rec.in_fov)
    assert not rec.terminated and rec.truncated
    lost = np.flatnonzero(in_fov < 0.5)
    # the rapid turn of fig. 5.1-5.3 may break the FoV constraint for a while ...
    if lost.size:
        # ... but the target comes back and stays in view for the rest of the episode
        assert lost[-1] < 0.6 * in_fov.size
        assert np.all(in_fov[lost[-1] + 1:] > 0.5)
    assert in_fov[-int(2.0 / rec.dt):].mean() == 1.0


def _max_tilt_deg(rec):
    q = np.asarray(rec.quaternions)  # (w, x, y, z)
    return float(np.degrees(np.arccos(np.clip(1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1, 1))).max())


@pytest.mark.slow
def test_tilt_limit_holds_the_follower_below_it():
    """``OCPOptions.max_tilt``: the thesis follower's rapid turn tilts the quad 38 degrees; a 25-degree
    soft limit holds it there, and it still follows the target through the episode."""
    free = _episode("UAVPerception/Follow-v0")
    limited = _episode("UAVPerception/Follow-v0", ocp_overrides={"max_tilt": float(np.radians(25))})
    assert _max_tilt_deg(free) > 35
    assert _max_tilt_deg(limited) < 25.5
    assert not limited.terminated and limited.truncated
    assert limited.metrics()["target_in_view_fraction"] >= 0.9


def _closest_approach(env_id, seed, steps, disturbance_observer, weights=None):
    """Closest distance to the target over the first ``steps`` steps, and the termination reason ('' if none)."""
    env = gym.make(env_id)
    kw = {} if weights is None else {"weights": weights}
    policy = NMPCPolicy.from_env(env, NMPCConfig(disturbance_observer=disturbance_observer), **kw)
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    closest, reason = np.inf, ""
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        closest = min(closest, float(info["target_distance"]))
        if terminated or truncated:
            reason = info.get("termination_reason", "")
            break
    env.close()
    return closest, reason


@pytest.mark.slow
def test_terminal_velocity_weight_keeps_the_head_on_target_off():
    """FollowRandom-v0 seed 273 (docs/nmpc.md, "Terminal velocity weight"): the follower closes on the target at
    3.3 m/s while the target starts towards it; with the thesis's W_N the plan ends at d_min still closing and the
    UAV hits the target at step 114; with the terminal w_v (``FOLLOWER_TERMINAL_VELOCITY``) both NMPCs stay off it."""
    env_id, seed, steps = "UAVPerception/FollowRandom-v0", 273, 160
    terminal = follower().with_changes(terminal_velocity=FOLLOWER_TERMINAL_VELOCITY)
    d_min = 0.5
    thesis_wn, reason = _closest_approach(env_id, seed, steps, True, follower())
    assert reason == "collision" and thesis_wn < 0.25
    for offset_free in (False, True):
        closest, reason = _closest_approach(env_id, seed, steps, offset_free, terminal)
        assert reason == "" and closest > 0.8 * d_min, (offset_free, closest, reason)


@pytest.mark.slow
def test_arena_check_keeps_the_runaway_plan_in_the_arena():
    """FollowObstaclesRandom-v0 seed 269, thesis NMPC and W_N (docs/nmpc.md, "Arena exits"): the plan, regaining the
    target at the body-rate limit, runs at 4-5 m/s away from it and leaves the arena in its own prediction from
    step 710, the UAV at step 766, every QP ``solved``; with the arena check (``PlanCheck.arena``) the ladder brakes
    before the wall and the episode runs to its end."""
    env = gym.make("UAVPerception/FollowObstaclesRandom-v0")
    outcomes = {}
    for arena in (None, ArenaCheck()):
        policy = NMPCPolicy.from_env(env, NMPCConfig(plan_check=replace(PlanCheck(), arena=arena)))
        rec = run_episode(env, policy, seed=269)
        p, lo, hi = np.array(rec.positions), np.array(rec.scenario.arena_low), np.array(rec.scenario.arena_high)
        inside = float(np.min(np.r_[p - lo, hi - p]))  # the closest the UAV came to a wall [m]
        outcomes[arena is None] = (rec.termination_reason, len(rec.positions), inside)
    env.close()
    assert outcomes[True][:2] == ("out_of_arena", 766), outcomes
    assert outcomes[False][0] == "" and outcomes[False][1] == 800 and outcomes[False][2] > 3.0, outcomes
