"""Phase schedule of the runtime parameters: per-stage phases, the constant schedule is the base NMPC, bad input."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401  (registers the ids)
from controllers import NMPCConfig, NMPCPolicy
from controllers.schedule import (
    NAMED_SCHEDULES,
    SEARCH_ENV,
    SEARCHED,
    PhaseSchedule,
    ScheduledNMPCPolicy,
    searched_schedule,
    vector_names,
)
from controllers.weights import RUNTIME_WEIGHTS, follower_view
from training.agents import NAMED_POLICIES, make_policy
from training.evaluate import nmpc_base_of
from uav_perception_env.errors import ConfigError

RESULTS = Path(__file__).resolve().parents[3] / "results" / "schedule_search"

CONFIG = NMPCConfig(disturbance_observer=True)


def _episode(policy, env, steps, seed=100, check=None):
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    actions = []
    for k in range(steps):
        action, _ = policy.predict(obs)
        if check is not None:
            check(k, policy)
        actions.append(action)
        obs, *_ = env.step(action)
    return np.array(actions)


def test_vector_zero_is_the_base_and_the_dict_round_trips():
    base = follower_view()
    assert PhaseSchedule.from_vector(np.zeros(len(vector_names())), base) == PhaseSchedule.constant(base)
    x = np.array([0.5, -1.0, 0.2, 0.3, -0.1, 0.4, 0.0, -0.2])
    schedule = PhaseSchedule.from_vector(x, base)
    assert schedule.approach.target_distance == pytest.approx(base.target_distance * np.exp(0.5))
    assert schedule.approach.centering == pytest.approx(base.centering * np.exp(-1.0))
    assert schedule.follow.velocity == pytest.approx(base.velocity)
    assert (schedule.approach_offset, schedule.follow_offset) == (0.3, -0.2)
    assert schedule.approach.fov_horizontal == base.fov_horizontal  # not searched
    assert PhaseSchedule.from_dict(schedule.to_dict(), base) == schedule


def test_constant_schedule_flies_like_the_base_policy():
    env = gym.make("UAVPerception/FollowRandom-v0")
    scheduled = ScheduledNMPCPolicy.from_env(env, CONFIG, weights=follower_view())
    base = NMPCPolicy.from_env(env, CONFIG, weights=follower_view())
    np.testing.assert_array_equal(_episode(scheduled, env, 25), _episode(base, env, 25))


def test_each_stage_takes_the_phase_of_its_time():
    env = gym.make("UAVPerception/FollowRandom-v0")
    base = follower_view()
    schedule = PhaseSchedule(base.with_changes(centering=5.0), base.with_changes(centering=80.0),
                             approach_offset=0.5, follow_offset=0.2, switch_time=0.3)
    policy = ScheduledNMPCPolicy.from_env(env, CONFIG, weights=base)
    policy.set_schedule(schedule)
    n, period = policy.ocp.options.horizon, policy.config.control_period
    col = RUNTIME_WEIGHTS.index("centering")
    d_target = policy.scenario.d_target

    def check(k, p):
        approach = k * period + np.arange(n + 1) * period < 0.3
        np.testing.assert_array_equal(p.solver.cost_parameters[:, col], np.where(approach, 5.0, 80.0))
        distance = p.last_info["parameters"][:, p.ocp.params.target_distance]
        np.testing.assert_allclose(distance, d_target + np.where(approach, 0.5, 0.2), rtol=0, atol=1e-15)

    _episode(policy, env, 22, check=check)
    assert policy.solver.cost_parameters[0, col] == 80.0
    _episode(policy, env, 1, check=check)  # a new episode starts in the approach phase again


@pytest.mark.parametrize(("make", "match"), [
    (lambda b: PhaseSchedule(b, b, switch_time=0.0), "switch_time"),
    (lambda b: PhaseSchedule(b, b, approach_offset=np.nan), "approach_offset"),
    (lambda b: PhaseSchedule(b, "follower"), "PhaseSchedule.follow"),
    (lambda b: PhaseSchedule.from_vector(np.zeros(5), b), "8 finite values"),
])
def test_bad_schedules_name_the_field(make, match):
    with pytest.raises(ConfigError, match=match):
        make(follower_view())


def test_schedule_with_other_compiled_weights_or_a_non_positive_distance_is_refused():
    env = gym.make("UAVPerception/FollowRandom-v0")
    policy = ScheduledNMPCPolicy.from_env(env, CONFIG, weights=follower_view())
    other = follower_view().with_changes(position=1.0)
    with pytest.raises(ConfigError, match="position is compiled"):
        policy.set_schedule(PhaseSchedule(other, other))
    policy.set_schedule(PhaseSchedule(follower_view(), follower_view(), approach_offset=-5.0))
    obs, info = env.reset(seed=100)
    policy.reset(info)
    with pytest.raises(ConfigError, match="target_distance"):
        policy.predict(obs)


@pytest.mark.parametrize("env_id", sorted(SEARCHED))
def test_each_searched_schedule_is_its_envs_committed_search_result(env_id):
    best = json.loads((RESULTS / env_id.split("/")[-1] / "best.json").read_text())
    assert best["env_id"] == env_id and best["base_policy"] == "nmpc_offset_free_view"
    assert min(best["seeds"]) >= 100 and max(best["seeds"]) <= 199
    assert searched_schedule(env_id) == PhaseSchedule.from_dict(best["schedule"], follower_view())
    assert NAMED_SCHEDULES["nmpc_schedule"] is searched_schedule


def test_searched_schedules_cover_both_random_follow_envs_and_default_to_the_first():
    assert set(SEARCHED) == {"UAVPerception/FollowRandom-v0", "UAVPerception/FollowObstaclesRandom-v0"}
    assert searched_schedule() == searched_schedule(SEARCH_ENV) == searched_schedule("UAVPerception/FollowRandom-v0")
    assert searched_schedule("UAVPerception/FollowRandom-v0") != searched_schedule(
        "UAVPerception/FollowObstaclesRandom-v0")


@pytest.mark.parametrize("env_id", sorted(SEARCHED))
def test_nmpc_schedule_is_a_named_policy_with_its_envs_schedule(env_id):
    env = gym.make(env_id)
    policy = make_policy("nmpc_schedule", env)
    assert "nmpc_schedule" in NAMED_POLICIES and nmpc_base_of("nmpc_schedule") == "nmpc_schedule"
    assert isinstance(policy, ScheduledNMPCPolicy) and policy.config.disturbance_observer
    assert policy.schedule == searched_schedule(env_id)


def test_nmpc_schedule_on_an_env_without_a_searched_schedule_is_refused():
    with pytest.raises(ConfigError, match="no searched schedule for env 'UAVPerception/Follow-v0'"):
        make_policy("nmpc_schedule", gym.make("UAVPerception/Follow-v0"))
