"""Faults of the NMPC policy: non-finite observations, a state far outside the envelope, batch-of-one input."""

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401
from controllers import FallbackRung, NMPCPolicy
from controllers.plan_check import Envelope, PlanCheck, cos_tilt
from uav_perception_env.lane_integrator import LANES
from uav_perception_env.scenarios import get_scenario
from uav_perception_env.state import RATE, VEL


@pytest.fixture(scope="module")
def follow():
    env = gym.make("UAVPerception/Follow-v0")
    policy = NMPCPolicy.from_env(env, horizon=20)
    yield env, policy
    env.close()


def _start(env, policy, steps=3, seed=0):
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    for _ in range(steps):
        action, _ = policy.predict(obs)
        obs, *_ = env.step(action)
    return obs


@pytest.mark.parametrize("field", [None, "rotor_rates"])
def test_nan_observation_gives_a_finite_action_and_reports_it(follow, field):
    env, policy = follow
    obs = _start(env, policy)
    bad = obs.copy()
    sl = policy.layout.slices[field] if field else slice(None)
    bad[sl] = np.nan
    action, state = policy.predict(bad)
    info = policy.last_info
    assert state is None and action.shape == (policy.layout.num_rotors,)
    assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1)
    assert info["qp_status"].value == "non_finite" and not info["accepted"]
    assert info["fallback_rung"] is FallbackRung.SHIFTED  # a plan was left: its next input
    assert "non-finite observation" in info["fault"] and (field or "position") in info["fault"]
    obs, _, terminated, _, _ = env.step(action)  # the env takes it
    assert not terminated
    # the next finite observation is solved as usual
    policy.predict(obs)
    assert policy.last_info["fallback_rung"] is FallbackRung.NONE and policy.last_info["fault"] == ""


def test_nan_observation_before_any_plan_hovers(follow):
    env, policy = follow
    obs, info = env.reset(seed=1)
    policy.reset(info)
    action, _ = policy.predict(np.full_like(obs, np.nan))
    assert policy.last_info["fallback_rung"] is FallbackRung.HOVER
    assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1)
    # hover from the hover rates: the rate command of the hover rotor rate
    pf = policy.platform
    np.testing.assert_allclose(action, 2 * (np.sqrt(pf.hover_gamma) - pf.omega_min) / (pf.omega_max - pf.omega_min) - 1,
                               atol=1e-6)


def test_batch_of_one_observation_gives_the_same_action(follow):
    env, policy = follow
    obs = _start(env, policy, steps=2)
    policy.solver.initialize(policy.layout.own_state(obs))
    single, _ = policy.predict(obs)
    policy.solver.initialize(policy.layout.own_state(obs))
    batch, state = policy.predict(obs[None, :])
    assert state is None and batch.shape == (1, single.size)
    np.testing.assert_allclose(batch[0], single, atol=1e-6)
    with pytest.raises(ValueError, match=r"\(1, obs_dim\)"):
        policy.predict(np.stack([obs, obs]))


def test_evaluate_policy_runs_the_nmpc():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("UAVPerception/Follow-v0", max_episode_steps=15))  # SB3 reads the episodes from it
    policy = NMPCPolicy.from_env(env, horizon=20)
    mean, std = evaluate_policy(policy, env, n_eval_episodes=2)
    assert np.isfinite(mean) and std >= 0
    assert policy.last_info["fallback_rung"] is FallbackRung.NONE
    env.close()


def test_envelope_flags_speed_rate_and_tilt(follow):
    _, policy = follow
    pf = policy.platform
    env_ = Envelope(speed_factor=1.0, body_rate_factor=1.0, max_tilt=np.radians(30))
    x = np.zeros(13 + pf.num_rotors)
    x[3] = 1.0
    assert env_.violation(pf, x) == ""
    x[VEL.start] = 1.01 * pf.max_speed
    assert env_.violation(pf, x).startswith("speed")
    x[VEL.start] = 0.0
    x[3], x[4] = np.cos(np.radians(20)), np.sin(np.radians(20))  # roll 40 degrees
    assert np.degrees(np.arccos(cos_tilt(x))) == pytest.approx(40.0)
    assert env_.violation(pf, x).startswith("tilt")


@pytest.mark.parametrize("roll_deg, inside", [(39.9, True), (40.1, False)])
def test_envelope_tilt_limit_on_both_sides_and_on_a_plan(follow, roll_deg, inside):
    _, policy = follow
    pf = policy.platform
    env_ = Envelope(speed_factor=1.0, body_rate_factor=1.0, max_tilt=np.radians(40))
    plan = np.zeros((6, 13 + pf.num_rotors))
    plan[:, 3] = 1.0
    plan[4, 3], plan[4, 4] = np.cos(np.radians(roll_deg / 2)), np.sin(np.radians(roll_deg / 2))
    assert (env_.violation(pf, plan) == "") is inside
    plan[2, RATE.start + 1] = -1.01 * pf.max_body_rate  # a rate violation is reported before the tilt
    assert env_.violation(pf, plan).startswith("body rate")
    plan[1, 0] = np.nan
    assert env_.violation(pf, plan) == "non-finite state"


def _set_velocity(env, velocity):
    """Fault injection: the plant's velocity set to ``velocity`` (the simulator's state and its lane copy)."""
    world = env.unwrapped._world
    x = world.state[0].copy()
    x[VEL] = velocity
    world.state[0] = x
    block, j = divmod(0, LANES)
    world._lanes3[block, :world.lane_layout.nx, j] = x
    world.observe(world.active)
    return world.obs[0].copy()


@pytest.mark.slow
def test_recover_rung_brakes_from_20_m_per_s():
    """|v| = 20 m/s: the QPs stop at the iteration cap; the recover rung levels and brakes (tilt < 60 deg), then
    the NMPC takes over (about 50 m from the target, where chasing it may trip the plan's tilt check again)."""
    base = get_scenario("follow")
    wide = replace(base, arena_low=(-200.0, -200.0, -50.0), arena_high=(200.0, 200.0, 50.0))
    env = gym.make("UAVPerception/Follow-v0", scenario=wide)
    policy = NMPCPolicy.from_env(env)
    obs = _start(env, policy, steps=3)
    away = -policy.layout.unpack(obs.astype(float))["target_rel_position"]
    away[2] = 0.0
    obs = _set_velocity(env, 20.0 * away / np.linalg.norm(away))  # away from the target: no collision course
    rungs, tilts, speeds = [], [], []
    for _ in range(500):
        action, _ = policy.predict(obs)
        rungs.append(policy.last_info["fallback_rung"])
        obs, _, terminated, truncated, info = env.step(action)
        assert not terminated, info.get("termination_reason")
        x = env.unwrapped.state
        tilts.append(np.degrees(np.arccos(cos_tilt(x))))
        speeds.append(np.linalg.norm(x[VEL]))
        if truncated:
            break
    assert rungs[0] is FallbackRung.RECOVER
    assert max(tilts) < 60.0
    recovered = PlanCheck().recovered.speed_factor * policy.platform.max_speed
    back = rungs.index(FallbackRung.NONE)  # the NMPC flies again ...
    assert speeds[back] <= recovered * np.sqrt(3)
    assert all(r is FallbackRung.RECOVER for r in rungs[:back])  # level and brake until then, no crash
    env.close()
