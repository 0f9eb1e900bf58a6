"""Camera-limited sensing of the target (uav_perception_env.sensing): measurement model, Kalman filter,
latency, dropout, determinism, and the ideal mode left as it was."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from envtest_utils import hover_action

import uav_perception_env
from uav_perception_env import UAVPerceptionEnv, UAVPerceptionVectorEnv
from uav_perception_env.errors import ConfigError
from uav_perception_env.motion import constant_velocity
from uav_perception_env.scenarios import Scenario
from uav_perception_env.sensing import Sensing

PERIOD = 0.015


def scenario(target_position, target_velocity=(0.0, 0.0, 0.0), duration=5.0, start_yaw=0.0) -> Scenario:
    """The UAV hovers at (0, 0, 1) facing +x (the camera looks along the body x axis); the target flies
    at constant velocity."""
    return Scenario(name="sensing_test", task="follow", duration=duration, start_position=(0.0, 0.0, 1.0),
                    target=constant_velocity(target_position, target_velocity), start_yaw=start_yaw)


def hover_vector(num_envs: int, scn: Scenario, sensing, steps: int, seed: int = 0):
    """Observations (steps + 1, B, n) and infos of a hovering vector env (reset first)."""
    vec = UAVPerceptionVectorEnv(num_envs=num_envs, scenario=scn, sensing=sensing)
    action = np.tile(hover_action(vec.platform), (num_envs, 1))
    obs, info = vec.reset(seed=seed)
    observations, infos = [obs], [info]
    for _ in range(steps):
        obs, _, terminated, truncated, info = vec.step(action)
        assert not (terminated.any() or truncated.any())
        observations.append(obs)
        infos.append(info)
    return vec.observation_layout, np.array(observations), infos


def test_sensing_argument_resolves_and_validates():
    assert UAVPerceptionEnv(sensing="ideal").sim_config.sensing is None
    assert UAVPerceptionEnv(sensing="camera").sim_config.sensing == Sensing()
    assert UAVPerceptionEnv(sensing={"latency": 2}).sim_config.sensing == Sensing(latency=2)
    with pytest.raises(ConfigError, match="sensing must be one of"):
        UAVPerceptionEnv(sensing="lidar")
    for field, value, message in [("max_range", 0.0, "> 0"), ("dropout", 1.0, r"\[0, 1\)"),
                                  ("latency", 1.5, "an int"), ("latency", 21, "an int"),
                                  ("bearing_std", -0.1, ">= 0"), ("range_std", float("nan"), ">= 0"),
                                  ("process_noise", "1", "> 0")]:
        with pytest.raises(ConfigError, match=rf"Sensing\.{field} must be .*{message}"):
            Sensing(**{field: value})
    with pytest.raises(ConfigError, match="sensing: "):
        UAVPerceptionEnv(sensing={"range": 3.0})


def test_camera_layout_adds_the_sensing_fields_and_bounds():
    ideal = gym.make("UAVPerception/FollowObstacles-v0").unwrapped
    camera = gym.make("UAVPerception/FollowObstacles-v0", sensing="camera").unwrapped
    names_ideal, names_camera = list(ideal.observation_layout.fields), list(camera.observation_layout.fields)
    assert names_camera == [n for n in uav_perception_env.observation.FIELD_NAMES]
    assert names_ideal == [n for n in names_camera if n not in ("target_visible", "target_time_since_seen")]
    assert camera.observation_layout.size == ideal.observation_layout.size + 2
    sl = camera.observation_layout.slices
    space = camera.observation_space
    assert space.low[sl["target_visible"]] == 0.0 and space.high[sl["target_visible"]] == 1.0
    assert space.low[sl["target_time_since_seen"]] == 0.0
    offsets = camera.observation_layout.offsets()
    for i, name in enumerate(uav_perception_env.observation.FIELD_NAMES):
        assert offsets[i] == sl[name].start
    assert ideal.observation_layout.offsets()[list(sl).index("target_visible")] == -1


@pytest.mark.parametrize("env_id", ["UAVPerception/FollowRandom-v0", "UAVPerception/TrackTrajectoryRandom-v0"])
def test_camera_observations_stay_in_the_space_and_flags_are_binary(env_id):
    env = gym.make(env_id, sensing="camera")
    layout = env.unwrapped.observation_layout
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(60):
        assert env.observation_space.contains(obs)
        fields = layout.unpack(obs)
        assert fields["target_visible"][0] in (0.0, 1.0)
        obs, _, terminated, truncated, info = env.step(rng.uniform(-0.2, 0.2, 4).astype(np.float32))
        assert info["target_visible"] == bool(layout.unpack(obs)["target_visible"][0])
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()


def test_no_measurement_outside_the_fov_or_range():
    """A target crossing the image at 4 m/s: measured exactly while it is inside the FoV and the range."""
    scn = scenario((3.0, -6.0, 1.0), (0.0, 4.0, 0.0), duration=3.0)
    sensing = Sensing(max_range=4.0, dropout=0.0, latency=0)
    _, _, infos = hover_vector(4, scn, sensing, steps=190)
    seen = inside = 0
    for info in infos[1:]:
        visible, in_fov, distance = info["target_visible"], info["target_in_fov"], info["target_distance"]
        # the range counts from the camera, 0.1 m ahead of the CoM
        assert not np.any(visible & ~in_fov)
        assert not np.any(visible & (distance > 4.0 + 0.11))
        clearly_inside = in_fov & (distance < 4.0 - 0.11)
        assert np.all(visible[clearly_inside])
        seen += int(visible.sum())
        inside += int(clearly_inside.sum())
    assert inside > 100 and seen >= inside
    assert seen < 4 * 190 / 2  # most of the crossing is outside the FoV or the range


@pytest.mark.parametrize("distance", [3.0, 12.0])
def test_measurement_error_matches_the_model_and_grows_with_distance(distance):
    """At reset the estimate is one measurement: E|e|^2 = d^2 (2 sigma_b^2 + sigma_r^2)."""
    sensing = Sensing()
    vec = UAVPerceptionVectorEnv(num_envs=512, scenario=scenario((distance, 0.0, 1.0)), sensing=sensing)
    _, info = vec.reset(seed=11)
    err = info["target_estimate_error"]
    expected = distance * np.sqrt(2 * sensing.bearing_std ** 2 + sensing.range_std ** 2)
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(expected, rel=0.1)
    # the error is mostly along the line of sight (range error 5 % against bearing 1 %)
    fields = vec.observation_layout.unpack(vec.reset(seed=11)[0])
    along = fields["target_rel_position"][:, 0] - distance
    assert np.std(along) == pytest.approx(distance * sensing.range_std, rel=0.15)


def test_estimate_error_grows_with_distance_while_tracking():
    errors = []
    for distance in (3.0, 12.0):
        _, _, infos = hover_vector(64, scenario((distance, 0.0, 1.0)), "camera", steps=40)
        errors.append(np.mean([info["target_estimate_error"] for info in infos[20:]]))
    assert errors[1] > 2.5 * errors[0]
    assert errors[0] < 3.0 * np.sqrt(2 * 0.01 ** 2 + 0.05 ** 2)  # filtering does not make it worse


def test_filter_predicts_through_a_gap():
    """The target leaves the range at 2 m/s: the constant-velocity estimate follows it for 1 s unseen."""
    scn = scenario((5.0, 0.0, 1.0), (2.0, 0.0, 0.0), duration=3.0)
    layout, obs, infos = hover_vector(16, scn, Sensing(max_range=7.0), steps=140)
    visible = np.array([info["target_visible"] for info in infos])
    fields = layout.unpack(obs)
    exit_step = int(np.ceil((7.0 + 0.1 - 5.0) / 2.0 / PERIOD)) + 2  # the camera is 0.1 m ahead; latency 1
    assert not visible[exit_step:].any()
    since = fields["target_time_since_seen"][exit_step:, :, 0]
    np.testing.assert_allclose(np.diff(since, axis=0), PERIOD, atol=1e-6)
    assert np.all(since[-1] > 0.9)
    error = infos[-1]["target_estimate_error"]
    assert np.mean(error) < 0.4  # holding the last estimate would be off by 2 m
    np.testing.assert_allclose(fields["target_velocity"][-1].mean(axis=0), [2.0, 0.0, 0.0], atol=0.3)


def test_latency_delays_the_measurements():
    """With latency L the first measurement after the acquisition reaches the filter at step L + 1."""
    latency = 3
    sensing = Sensing(latency=latency, dropout=0.0)
    layout, obs, infos = hover_vector(2, scenario((3.0, 0.0, 1.0), (0.5, 0.0, 0.0)), sensing, steps=8)
    visible = np.array([info["target_visible"][0] for info in infos])
    assert visible.tolist() == [True, False, False, False, True, True, True, True, True]
    fields = layout.unpack(obs[:, 0])
    since = fields["target_time_since_seen"][:, 0]
    np.testing.assert_allclose(since[:5], [0.0, 4 * PERIOD, 5 * PERIOD, 6 * PERIOD, 3 * PERIOD], atol=1e-6)
    # without updates the estimate only predicts (from velocity 0 at the acquisition): it stays put
    world_pos = fields["target_rel_position"] + fields["position"]
    np.testing.assert_allclose(world_pos[1:latency + 1], world_pos[:1].repeat(latency, 0), atol=1e-5)
    assert np.linalg.norm(world_pos[latency + 1] - world_pos[latency]) > 1e-4


def test_latency_zero_measures_every_step_without_dropout():
    _, _, infos = hover_vector(4, scenario((3.0, 0.0, 1.0)), Sensing(latency=0, dropout=0.0), steps=20)
    assert all(info["target_visible"].all() for info in infos)


def test_dropout_rate():
    _, _, infos = hover_vector(64, scenario((3.0, 0.0, 1.0)), Sensing(dropout=0.3, latency=0), steps=100)
    visible = np.array([info["target_visible"] for info in infos[1:]])
    assert visible.mean() == pytest.approx(0.7, abs=0.02)


@pytest.mark.parametrize("env_id", ["UAVPerception/FollowObstaclesRandom-v0", "UAVPerception/Follow-v0"])
def test_camera_vector_env_equals_single_envs(env_id):
    """World i of a vector env reset with seed s equals a single env with seed s + i, step for step."""
    num_envs, seed = 3, 5
    vec = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", sensing="camera")
    singles = [gym.make(env_id, sensing="camera") for _ in range(num_envs)]
    obs, info = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        single_obs, single_info = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], single_obs)
        assert info["target_estimate_error"][i] == single_info["target_estimate_error"]
    rng = np.random.default_rng(1)
    for _ in range(80):
        actions = rng.uniform(-0.15, 0.15, vec.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, info = vec.step(actions)
        assert not (terminated.any() or truncated.any())
        for i, env in enumerate(singles):
            single_obs, single_reward, *_, single_info = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], single_obs)
            assert reward[i] == single_reward
            assert info["target_visible"][i] == single_info["target_visible"]
            assert info["target_estimate_error"][i] == single_info["target_estimate_error"]
    vec.close()


def test_same_seed_same_camera_rollout_other_seed_other_noise():
    def run(seed):
        env = gym.make("UAVPerception/FollowRandom-v0", sensing="camera")
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(30):
            out.append(env.step(hover_action(env.unwrapped.platform).astype(np.float32))[0])
        return np.array(out)

    np.testing.assert_array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))


@pytest.mark.parametrize("env_id", ["UAVPerception/FollowObstacles-v0", "UAVPerception/FollowObstaclesRandom-v0"])
def test_ideal_sensing_is_the_default_and_exact(env_id):
    default, ideal = gym.make(env_id), gym.make(env_id, sensing="ideal")
    assert default.unwrapped.observation_layout == ideal.unwrapped.observation_layout
    assert "target_visible" not in default.unwrapped.observation_layout.fields
    layout = default.unwrapped.observation_layout
    obs_a, _ = default.reset(seed=2)
    obs_b, _ = ideal.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(40):
        action = rng.uniform(-0.2, 0.2, 4).astype(np.float32)
        obs_a, _, term, trunc, info = default.step(action)
        obs_b, *_ = ideal.step(action)
        np.testing.assert_array_equal(obs_a, obs_b)
        assert info["target_visible"] is True and info["target_estimate_error"] == 0.0
        if "Random" not in env_id:  # noise-free: the exact relative position
            t = info["time"]
            true_rel = default.unwrapped.episode_scenario.target.state(t)[0] - default.unwrapped.state[0:3]
            np.testing.assert_allclose(layout.unpack(obs_a)["target_rel_position"], true_rel, atol=1e-5)
        if term or trunc:
            break


def test_nmpc_on_a_camera_env_refuses_known_target_prediction():
    from controllers.policy import NMPCConfig, NMPCPolicy

    env = gym.make("UAVPerception/Follow-v0", sensing="camera")
    with pytest.raises(ConfigError, match="prediction"):
        NMPCPolicy.from_env(env, NMPCConfig(prediction="known"))


def test_kernel_normal_draws_are_standard_normal():
    """The kernels' ziggurat normals (rng.gaussian) against N(0, 1): moments, tail mass, KS test."""
    import numba
    from scipy import stats

    from uav_perception_env.rng import ZIGGURAT_R, gaussian

    @numba.njit
    def draw(state, out):
        for i in range(out.shape[0]):
            out[i] = gaussian(state, i % state.shape[0])

    out = np.empty(400_000)
    draw(np.array([1, 2], dtype=np.uint64), out)
    assert abs(out.mean()) < 0.01 and out.std() == pytest.approx(1.0, abs=0.01)
    assert abs(stats.kurtosis(out)) < 0.05
    assert np.mean(np.abs(out) > ZIGGURAT_R) == pytest.approx(2 * stats.norm.sf(ZIGGURAT_R), rel=0.25)
    assert stats.kstest(out, "norm").pvalue > 1e-3
    assert np.corrcoef(out[0::2], out[1::2])[0, 1] == pytest.approx(0.0, abs=0.01)  # the two worlds' streams


@pytest.mark.parametrize("env_id", ["UAVPerception/FollowObstacles-v0", "UAVPerception/TrackTrajectory-v0"])
def test_kernels_write_every_field_at_the_layout_offsets(env_id):
    """The camera layout shifts every field after ``target_camera`` by two entries; the kernels follow it:
    with a noise-free, always-on sensor every field equals the ideal env's (the target up to the filter)."""
    perfect = Sensing(bearing_std=0.0, range_std=0.0, dropout=0.0, latency=0, max_range=1e3)
    ideal, camera = gym.make(env_id), gym.make(env_id, sensing=perfect)
    lay_i, lay_c = ideal.unwrapped.observation_layout, camera.unwrapped.observation_layout
    obs_i, _ = ideal.reset(seed=0)
    obs_c, _ = camera.reset(seed=0)
    rng = np.random.default_rng(2)
    for _ in range(30):
        f_i, f_c = lay_i.unpack(obs_i), lay_c.unpack(obs_c)
        for name, value in f_i.items():
            if name.startswith("target_"):
                np.testing.assert_allclose(f_c[name], value, atol=2e-3, err_msg=name)
            else:
                np.testing.assert_array_equal(f_c[name], value, err_msg=name)
        assert f_c["target_visible"][0] == 1.0
        assert f_c["target_time_since_seen"][0] == 0.0
        action = rng.uniform(-0.1, 0.1, 4).astype(np.float32)
        obs_i, *_ = ideal.step(action)
        obs_c, *_ = camera.step(action)
