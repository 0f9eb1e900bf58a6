"""Reward terms, termination reasons, truncation and the info metrics."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from envtest_utils import hover_action

import uav_perception_env
from uav_perception_env import RewardWeights, UAVPerceptionEnv, get_scenario, static
from uav_perception_env.geometry import rotate
from uav_perception_env.rewards import REWARD_TERMS

ENV_IDS = sorted(uav_perception_env.ENV_IDS)
NOMINAL_IDS = [env_id for env_id in ENV_IDS if "Random" not in env_id]


def random_rollout(env, seed: int, num_steps: int, scale: float = 1.0):
    """Yield (obs, reward, terminated, truncated, info) over a random-action rollout with resets.

    Resets yield reward None.
    """
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    yield obs, None, False, False, info
    for _ in range(num_steps):
        out = env.step(rng.uniform(-scale, scale, env.action_space.shape).astype(np.float32))
        yield out
        if out[2] or out[3]:
            obs, info = env.reset()
            yield obs, None, False, False, info


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reward_is_the_sum_of_its_terms_on_every_step(env_id):
    env = gym.make(env_id)
    ends = 0
    for _, reward, terminated, _, info in random_rollout(env, seed=2, num_steps=150):
        assert set(info["reward_terms"]) == set(REWARD_TERMS)
        if reward is None:
            continue
        assert reward == sum(info["reward_terms"].values())
        assert all(np.isfinite(v) for v in info["reward_terms"].values())
        if terminated:
            ends += 1
            assert info["reward_terms"]["termination"] == -RewardWeights().termination
            assert info["reward_terms"]["alive"] == 0.0
        else:
            assert info["reward_terms"]["termination"] == 0.0
            assert info["reward_terms"]["alive"] == RewardWeights().alive
    assert ends >= 1
    env.close()


def test_reward_weights_scale_their_terms():
    base = UAVPerceptionEnv(scenario="track_trajectory")
    heavy = UAVPerceptionEnv(scenario="track_trajectory", reward_weights={"tracking": 3.0, "alive": 0.0})
    base.reset(seed=0)
    heavy.reset(seed=0)
    action = np.array([0.2, 0.1, 0.2, 0.1])
    for _ in range(20):
        _, _, _, _, info_base = base.step(action)
        _, reward, _, _, info_heavy = heavy.step(action)
    assert info_base["reward_terms"]["tracking"] < 0
    assert info_heavy["reward_terms"]["tracking"] == pytest.approx(3.0 * info_base["reward_terms"]["tracking"])
    assert info_heavy["reward_terms"]["alive"] == 0.0
    assert reward == pytest.approx(sum(info_heavy["reward_terms"].values()), abs=1e-12)


def test_follow_reward_terms_at_the_start():
    """Hovering 4 m from a centred target: no tracking term, distance term -w |4 - d*|, in view."""
    env = UAVPerceptionEnv(scenario="follow")
    env.reset(seed=0)
    _, reward, _, _, info = env.step(hover_action(env.platform))
    w = RewardWeights()
    terms = info["reward_terms"]
    assert terms["tracking"] == 0.0
    assert terms["target_distance"] == pytest.approx(-w.target_distance * abs(info["target_distance"] - 1.0))
    assert terms["target_in_view"] == w.target_in_view
    assert terms["centering"] == pytest.approx(0.0, abs=1e-9)
    assert terms["obstacle_proximity"] == 0.0
    assert terms["control_effort"] == pytest.approx(0.0, abs=1e-12)
    assert reward == pytest.approx(w.alive + w.target_in_view - w.target_distance * 3.0, abs=1e-6)


def test_obstacle_at_the_start_is_a_collision():
    scenario = replace(get_scenario("follow"), obstacles=(static([0.0, 0.0, 1.0]),))
    env = UAVPerceptionEnv(scenario=scenario)
    _, info = env.reset(seed=0)
    assert info["obstacle_distances"].tolist() == [0.0]
    _, reward, terminated, truncated, info = env.step(hover_action(env.platform))
    assert terminated and not truncated
    assert info["termination_reason"] == "collision"
    assert info["constraint_violations"]["obstacle"]
    assert info["reward_terms"]["obstacle_proximity"] == pytest.approx(-RewardWeights().obstacle_proximity, rel=1e-6)
    assert reward == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)


def test_flying_into_the_target_is_a_collision():
    scenario = replace(get_scenario("follow"), target=static([0.1, 0.0, 1.0]))
    env = gym.make("UAVPerception/Follow-v0", scenario=scenario)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(hover_action(env.unwrapped.platform).astype(np.float32))
    assert terminated and info["termination_reason"] == "collision"


def test_obstacle_crossing_the_hover_point_ends_the_episode_in_a_collision():
    scenario = replace(get_scenario("follow"), obstacles=(uav_perception_env.constant_velocity([3.0, 0.0, 1.0],
                                                                                             [-1.0, 0.0, 0.0]),))
    env = UAVPerceptionEnv(scenario=scenario)
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(hover_action(env.platform))
        steps += 1
        if terminated or truncated:
            break
    assert info["termination_reason"] == "collision"
    # the obstacle reaches 0.25 m (the collision distance) after 2.75 s
    assert steps * 0.015 == pytest.approx(2.75, abs=0.016)
    assert info["obstacle_distances"][0] < scenario.collision_distance


def test_tilting_past_max_tilt_is_a_crash():
    env = UAVPerceptionEnv(scenario="follow_obstacles", max_tilt=0.2)
    env.reset(seed=0)
    omega = env.platform.hover_omega
    roll = 2.0 * (omega + np.array([1.0, -1.0, -1.0, 1.0]) - 16.0) / 94.0 - 1.0  # left rotors up: roll right
    for _ in range(200):
        _, _, terminated, truncated, info = env.step(roll)
        if terminated or truncated:
            break
    assert terminated and info["termination_reason"] == "crash"
    x = env.state
    tilt = np.arccos(1.0 - 2.0 * (x[4] ** 2 + x[5] ** 2))
    assert tilt > 0.2
    # a pure roll about body x: the nose stays level, the left side (body +y) goes up
    assert rotate(*x[3:7], 1.0, 0.0, 0.0)[2] == pytest.approx(0.0, abs=1e-9)
    assert rotate(*x[3:7], 0.0, 1.0, 0.0)[2] > np.sin(0.2) - 1e-9


def test_truncation_at_the_scenario_duration():
    env = gym.make("UAVPerception/Follow-v0")
    env.reset(seed=0)
    action = hover_action(env.unwrapped.platform).astype(np.float32)
    expected_steps = int(round(8.0 / 0.015))
    for step in range(1, expected_steps + 1):
        _, _, terminated, truncated, info = env.step(action)
        assert not terminated
        assert truncated == (step == expected_steps)
    assert info["termination_reason"] == ""
    assert info["time"] == pytest.approx(8.0, abs=0.015)


def test_the_env_truncates_by_itself_without_time_limit():
    """Constructed directly (no TimeLimit wrapper), the env still ends at the scenario's duration."""
    scenario = replace(get_scenario("follow"), duration=0.3)
    env = UAVPerceptionEnv(scenario=scenario, control_period=0.03)
    env.reset(seed=0)
    flags = [env.step(hover_action(env.platform))[3] for _ in range(10)]
    assert flags == [False] * 9 + [True]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(hover_action(env.platform))


@pytest.mark.parametrize("env_id", NOMINAL_IDS)
def test_info_metrics_are_consistent_with_the_observation(env_id):
    env = gym.make(env_id)
    layout = env.unwrapped.observation_layout
    for obs, _, _, _, info in random_rollout(env, seed=4, num_steps=80, scale=0.4):
        fields = layout.unpack(obs)
        scenario = env.unwrapped.episode_scenario
        assert info["target_distance"] == pytest.approx(np.linalg.norm(fields["target_rel_position"]), rel=1e-6)
        mask = fields["obstacle_mask"]
        assert mask.sum() == len(scenario.obstacles)
        np.testing.assert_array_equal(info["obstacle_mask"], mask > 0.5)
        distances = info["obstacle_distances"][info["obstacle_mask"]]
        assert distances.shape == (len(scenario.obstacles),)
        np.testing.assert_allclose(distances, np.linalg.norm(fields["obstacle_rel_positions"][mask > 0.5], axis=1),
                                   rtol=1e-6)
        if len(distances):
            assert info["min_obstacle_distance"] == pytest.approx(distances.min())
        else:
            assert info["min_obstacle_distance"] == np.inf
        assert isinstance(info["target_in_fov"], bool)
        assert -1.0 <= info["cos_beta_tgt"] <= 1.0
        assert info["constraint_violations"]["fov"] == (not info["target_in_fov"])
        if scenario.task == "track":
            assert fields["has_reference"][0] == 1.0
            assert info["tracking_error"] == pytest.approx(np.linalg.norm(fields["reference_rel_positions"][0]),
                                                           rel=1e-6)
        else:
            assert "tracking_error" not in info
            assert fields["has_reference"][0] == 0.0
            np.testing.assert_array_equal(fields["reference_rel_positions"], 0.0)
        assert fields["time"][0] == pytest.approx(info["time"], abs=1e-6)
    env.close()


@pytest.mark.parametrize("env_id", [i for i in ENV_IDS if "Random" in i])
def test_randomized_obstacle_count_matches_the_info(env_id):
    env = gym.make(env_id)
    layout = env.unwrapped.observation_layout
    counts = set()
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        n = len(env.unwrapped.episode_scenario.obstacles)
        counts.add(n)
        assert info["obstacle_distances"].shape == (layout.max_obstacles,)  # fixed shape, padded with inf
        assert info["obstacle_mask"].sum() == layout.unpack(obs)["obstacle_mask"].sum() == n
        assert n <= layout.max_obstacles
        obs, _, _, _, info = env.step(env.action_space.sample())
        assert np.isfinite(info["obstacle_distances"]).sum() == info["obstacle_mask"].sum() == n
    assert len(counts) >= 2  # the count really varies
    env.close()


def test_observation_noise_on_random_ids():
    """The robustness preset perturbs the observed positions by ~1 cm, not the info metrics."""
    env = gym.make("UAVPerception/FollowRandom-v0")
    layout = env.unwrapped.observation_layout
    errors = []
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        fields = layout.unpack(obs)
        errors.append(fields["position"] - env.unwrapped.state[0:3])
        # the info metric is the true distance; the observation is noisy
        true_rel = env.unwrapped.episode_scenario.target.state(0.0)[0] - env.unwrapped.state[0:3]
        assert info["target_distance"] == pytest.approx(np.linalg.norm(true_rel), rel=1e-12)
    errors = np.concatenate(errors)
    assert 0.003 < np.std(errors) < 0.03


@pytest.mark.parametrize("env_id", ["UAVPerception/FollowObstaclesRandom-v0", "UAVPerception/FollowRandom-v0"])
def test_padding_stays_zero_under_observation_noise(env_id):
    """Absent obstacles (mask 0) and a missing reference are zeros in the observation, noise or not."""
    env = gym.make(env_id)
    layout = env.unwrapped.observation_layout
    padded = 0
    for obs, _, _, _, _ in random_rollout(env, seed=0, num_steps=60, scale=0.3):
        fields = layout.unpack(obs)
        absent = fields["obstacle_mask"] < 0.5
        padded += int(absent.sum())
        np.testing.assert_array_equal(fields["obstacle_rel_positions"][absent], 0.0)
        np.testing.assert_array_equal(fields["obstacle_velocities"][absent], 0.0)
        assert np.all(fields["obstacle_mask"] == np.round(fields["obstacle_mask"]))
        assert fields["has_reference"][0] == 0.0
        np.testing.assert_array_equal(fields["reference_rel_positions"], 0.0)
        assert np.any(fields["target_rel_position"] != np.float32(0.0))
    assert padded > 0
    env.close()


@pytest.mark.parametrize("env_id", NOMINAL_IDS)
def test_each_named_observation_field_holds_its_quantity(env_id):
    """After 30 steps of a noise-free episode every named slice equals the quantity it names, computed
    from the plant state and the scenario's paths (world-frame differences, rotor rates sqrt(gamma))."""
    env = gym.make(env_id).unwrapped
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(hover_action(env.platform))
    f = env.observation_layout.unpack(obs.astype(float))
    x, scenario = env.state, env.episode_scenario
    t = 30 * env.sim_config.control_period
    tol = {"atol": 1e-4, "rtol": 1e-5}  # float32 observation
    np.testing.assert_allclose(f["position"], x[:3], **tol)
    np.testing.assert_allclose(f["quaternion"], x[3:7], **tol)
    np.testing.assert_allclose(f["velocity"], x[7:10], **tol)
    np.testing.assert_allclose(f["body_rates"], x[10:13], **tol)
    np.testing.assert_allclose(f["rotor_rates"], np.sqrt(x[13:]), **tol)
    target_p, target_v = scenario.target.state(t)[:2]
    np.testing.assert_allclose(f["target_rel_position"], target_p - x[:3], **tol)
    np.testing.assert_allclose(f["target_velocity"], target_v, **tol)
    present = len(scenario.obstacles)
    np.testing.assert_array_equal(f["obstacle_mask"][:present], 1.0)
    np.testing.assert_array_equal(f["obstacle_mask"][present:], 0.0)
    for j, obstacle in enumerate(scenario.obstacles):
        p, v = obstacle.state(t)[:2]
        np.testing.assert_allclose(f["obstacle_rel_positions"][j], p - x[:3], **tol)
        np.testing.assert_allclose(f["obstacle_velocities"][j], v, **tol)
    assert f["has_reference"][0] == float(scenario.reference is not None)
    if scenario.reference is not None:
        np.testing.assert_allclose(f["reference_rel_positions"][0], scenario.reference.state(t)[0] - x[:3], **tol)
    assert f["time"][0] == pytest.approx(t)
    env.close()


def test_own_state_from_the_observation_is_the_plant_state():
    """ObservationLayout.own_state recovers x = (p, q, v, omega, Omega^2) from a noise-free observation."""
    vec = gym.make_vec("UAVPerception/TrackTrajectory-v0", num_envs=1, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(40):
        obs, *_ = vec.step(rng.uniform(-0.3, 0.3, (1, 4)).astype(np.float32))
    x = vec.unwrapped.observation_layout.own_state(obs[0])
    np.testing.assert_allclose(x, vec.unwrapped.states[0], rtol=1e-6, atol=1e-6)  # obs is float32
