"""Pinhole camera geometry (section 4.3): centring, FoV edges, behind the camera, the env's field."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from uav_perception_env import Camera, UAVPerceptionEnv, get_scenario, static
from uav_perception_env.camera import cos_beta_numeric, fov_linear_residuals, in_field_of_view, point_in_camera
from uav_perception_env.geometry import rotate
from uav_perception_env.state import yaw_quaternion

CAMERA = Camera()
TAN_H, TAN_V = CAMERA.tan_half_fov
LEVEL = (1.0, 0.0, 0.0, 0.0)


def camera_point(target, position=(0.0, 0.0, 0.0), quaternion=LEVEL, camera: Camera = CAMERA):
    return np.array(point_in_camera(*position, *quaternion, *target, camera.quaternion, camera.offset))


def visible(c, camera: Camera = CAMERA) -> bool:
    tan_h, tan_v = camera.tan_half_fov
    return bool(in_field_of_view(*c, tan_h, tan_v))


def test_thesis_camera_parameters():
    np.testing.assert_array_equal(CAMERA.offset, [0.1, 0.0, 0.0])
    np.testing.assert_array_equal(CAMERA.quaternion, [0.5, -0.5, 0.5, -0.5])
    assert CAMERA.fov_horizontal == CAMERA.fov_vertical == pytest.approx(np.pi / 2)


def test_camera_axes_in_the_body_frame():
    """Optical axis (z) along body +x, image x to the right (body -y), image y down (body -z)."""
    q = CAMERA.quaternion
    np.testing.assert_allclose(rotate(*q, 0.0, 0.0, 1.0), [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(rotate(*q, 1.0, 0.0, 0.0), [0.0, -1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(rotate(*q, 0.0, 1.0, 0.0), [0.0, 0.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(CAMERA.optical_axis_body, [1.0, 0.0, 0.0], atol=1e-15)


def test_target_straight_ahead_is_centred():
    c = camera_point((5.0, 0.0, 0.0))
    np.testing.assert_allclose(c, [0.0, 0.0, 4.9], atol=1e-12)  # 0.1 m of the distance is the camera offset
    assert cos_beta_numeric(*c) == pytest.approx(1.0, abs=1e-12)
    assert visible(c)
    residuals = fov_linear_residuals(*c, TAN_H, TAN_V)
    assert all(r < 0 for r in residuals)


def test_target_behind_is_out_of_view():
    c = camera_point((-5.0, 0.0, 0.0))
    assert c[2] < 0
    assert cos_beta_numeric(*c) == pytest.approx(-1.0, abs=1e-12)
    assert not visible(c)


def test_target_right_of_and_below_the_image_centre():
    right = camera_point((5.0, -1.0, 0.0))  # body -y is image right
    below = camera_point((5.0, 0.0, -1.0))  # body -z is image down
    assert right[0] > 0 and right[1] == pytest.approx(0.0, abs=1e-12)
    assert below[1] > 0 and below[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("axis", ["horizontal", "vertical"])
def test_fov_edge_at_45_degrees(axis, side):
    """FoV pi/2: a target 44 deg off the optical axis (seen from the camera) is in view, at 46 deg out."""
    for angle, expected in ((44.0, True), (46.0, False)):
        a = np.deg2rad(angle)
        lateral = side * 5.0 * np.sin(a)
        offset_body = np.array([0.1 + 5.0 * np.cos(a), lateral, 0.0] if axis == "horizontal"
                               else [0.1 + 5.0 * np.cos(a), 0.0, lateral])
        c = camera_point(offset_body)
        assert visible(c) is expected, (axis, side, angle)
        assert cos_beta_numeric(*c) == pytest.approx(np.cos(a), abs=1e-12)
        worst = max(fov_linear_residuals(*c, TAN_H, TAN_V))
        assert bool(worst <= 0) is expected


def test_camera_follows_the_vehicle_pose():
    """The same target relative to a translated, yawed vehicle lands on the same camera point."""
    yaw = 2.1
    q = yaw_quaternion(yaw)
    position = np.array([3.0, -1.0, 2.0])
    target_body = np.array([4.0, 0.5, -0.3])
    target_world = position + np.array(rotate(*q, *target_body))
    np.testing.assert_allclose(camera_point(target_world, position, q), camera_point(target_body), atol=1e-12)


def test_narrow_camera_rejects_what_the_wide_one_sees():
    narrow = Camera(fov_horizontal=np.deg2rad(40.0), fov_vertical=np.deg2rad(30.0))
    a = np.deg2rad(25.0)
    target = (0.1 + 5.0 * np.cos(a), 5.0 * np.sin(a), 0.0)
    assert visible(camera_point(target))
    assert not visible(camera_point(target, camera=narrow), camera=narrow)


def test_env_target_camera_field_matches_point_in_camera():
    env = UAVPerceptionEnv(scenario="follow")
    obs, info = env.reset(seed=0)
    layout = env.observation_layout
    rng = np.random.default_rng(0)
    for _ in range(40):
        x = env.state
        t = info["time"]
        target = env.episode_scenario.target.state(t)[0]
        expected = np.array(point_in_camera(*x[0:3], *x[3:7], *target, env.camera.quaternion, env.camera.offset))
        fields = layout.unpack(obs)
        np.testing.assert_allclose(fields["target_camera"], expected, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(fields["target_rel_position"], target - x[0:3], rtol=1e-6, atol=1e-6)
        assert info["cos_beta_tgt"] == pytest.approx(cos_beta_numeric(*expected), abs=1e-12)
        assert info["target_in_fov"] == visible(expected)
        obs, _, terminated, truncated, info = env.step(rng.uniform(-0.3, 0.3, 4))
        if terminated or truncated:
            break


def test_env_reports_the_target_out_of_view_when_it_is_behind():
    scenario = replace(get_scenario("follow"), target=static([-4.0, 0.0, 1.0]), start_yaw=0.0)
    env = UAVPerceptionEnv(scenario=scenario)
    _, info = env.reset(seed=0)
    assert not info["target_in_fov"]
    assert info["cos_beta_tgt"] == pytest.approx(-1.0, abs=1e-9)
    assert info["constraint_violations"]["fov"]
    # facing the target (start_yaw None) puts it back at the image centre
    env = UAVPerceptionEnv(scenario=replace(scenario, start_yaw=None))
    obs, info = env.reset(seed=0)
    assert info["target_in_fov"] and info["cos_beta_tgt"] == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(env.observation_layout.unpack(obs)["target_camera"], [0.0, 0.0, 3.9], atol=1e-5)
