"""The plant: hover, free fall, torque and yaw signs, full actuation, quaternion norm, presets."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from envtest_utils import hover_action, rate_action

from uav_perception_env import PRESETS, Camera, Realism, SimulationConfig, UAVPerceptionEnv, get_platform, get_scenario
from uav_perception_env.dynamics import rhs_numpy, rk4_step_numpy
from uav_perception_env.platform import GRAVITY
from uav_perception_env.simulator import WorldBatch
from uav_perception_env.state import GAMMA_START, POS, QUAT, RATE, VEL, hover_state

PRESET_NAMES = sorted(PRESETS)


def test_thesis_quad_matches_table_5_1():
    quad = get_platform("quad_x")
    assert quad.mass == 1.042 and quad.thrust_coefficient == 5.95e-4 and quad.drag_coefficient == 1e-5
    np.testing.assert_array_equal(quad.inertia, np.diag([0.015, 0.015, 0.070]))
    np.testing.assert_allclose(np.linalg.norm(quad.rotor_positions[:, :2], axis=1), 0.23, rtol=1e-12)
    np.testing.assert_array_equal(quad.spin_directions, [1, -1, 1, -1])
    assert (quad.omega_min, quad.omega_max, quad.omega_dot_min, quad.omega_dot_max) == (16, 110, -180, 180)


def test_thesis_quad_hover_rate_is_analytic():
    quad = get_platform("quad_x")
    omega_hover = np.sqrt(quad.mass * GRAVITY / (4 * quad.thrust_coefficient))
    assert omega_hover == pytest.approx(65.5, abs=0.05)
    np.testing.assert_allclose(quad.hover_omega, omega_hover, rtol=1e-12)


def test_thesis_quad_hovers_in_place_for_10_seconds():
    env = gym.make("UAVPerception/FollowObstacles-v0")  # 12 s episode, the UAV starts at rest at the origin
    obs, _ = env.reset(seed=0)
    quad = env.unwrapped.platform
    omega_hover = np.sqrt(quad.mass * GRAVITY / (4 * quad.thrust_coefficient))
    action = rate_action(quad, omega_hover).astype(np.float32)
    start = env.unwrapped.state
    layout = env.unwrapped.observation_layout
    num_steps = int(round(10.0 / env.unwrapped.sim_config.control_period))
    for _ in range(num_steps):
        obs, _, terminated, truncated, info = env.step(action)
        assert not terminated and not truncated
    end = env.unwrapped.state
    assert info["time"] == pytest.approx(10.0, abs=0.01)
    assert np.linalg.norm(end[POS] - start[POS]) < 1e-3
    assert np.linalg.norm(end[VEL]) < 1e-3
    np.testing.assert_allclose(end[QUAT], start[QUAT], atol=1e-9)
    np.testing.assert_allclose(layout.unpack(obs)["rotor_rates"], omega_hover, rtol=1e-6)
    assert info["saturations"] == {"action_clipped": 0, "rotor_rate": 0, "rotor_acceleration": 0}


def _min_rate_world(platform_name: str = "quad_x", z0: float = 5.0) -> WorldBatch:
    platform = get_platform(platform_name)
    scenario = replace(get_scenario("follow"), start_position=(0.0, 0.0, z0))
    world = WorldBatch(platform, Camera(), scenario, Realism(), SimulationConfig(), 1)
    world.reset_world(0, np.random.default_rng(0))
    world.state[0, GAMMA_START:] = platform.omega_min**2
    world.action[0] = -1.0  # rate mode: command Omega_min, which the rotors already spin at
    return world


def test_free_fall_at_minimum_rotor_rate_matches_the_analytic_motion():
    world = _min_rate_world()
    quad = world.platform
    accel = 4 * quad.thrust_coefficient * quad.omega_min**2 / quad.mass - GRAVITY
    assert accel < -9.0
    z0 = world.state[0, 2]
    period = world.config.control_period
    for n in range(1, 41):
        world.step()
        t = n * period
        assert world.state[0, 2] == pytest.approx(z0 + 0.5 * accel * t**2, abs=1e-9)
        assert world.state[0, 9] == pytest.approx(accel * t, abs=1e-9)
        np.testing.assert_array_equal(world.state[0, :2], 0.0)
        np.testing.assert_allclose(world.state[0, GAMMA_START:], quad.omega_min**2, rtol=1e-12)


def test_env_falls_out_of_the_arena_at_minimum_rotor_rate():
    """Through the env: rotors spin down at the acceleration limit, then free fall to the arena floor."""
    env = gym.make("UAVPerception/Follow-v0")
    env.reset(seed=0)
    quad = env.unwrapped.platform
    layout = env.unwrapped.observation_layout
    action = -np.ones(4, dtype=np.float32)
    accel = 4 * quad.thrust_coefficient * quad.omega_min**2 / quad.mass - GRAVITY
    steps, phase_start = 0, None
    while True:
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        state = env.unwrapped.state
        if phase_start is None and np.all(layout.unpack(obs)["rotor_rates"] == np.float32(quad.omega_min)):
            phase_start = (steps, state[2], state[9])
        elif phase_start is not None and not terminated:
            n0, z0, vz0 = phase_start
            t = (steps - n0) * env.unwrapped.sim_config.control_period
            assert state[2] == pytest.approx(z0 + vz0 * t + 0.5 * accel * t**2, abs=1e-9)
        if terminated or truncated:
            break
    assert phase_start is not None and phase_start[0] <= 20  # (65.5 - 16) / 180 s = 18.3 steps
    assert terminated and not truncated
    assert info["termination_reason"] == "out_of_arena"
    assert state[2] < env.unwrapped.scenario.arena_low[2]
    assert reward == sum(info["reward_terms"].values())
    assert info["reward_terms"]["termination"] == -env.unwrapped.sim_config.reward_weights.termination


@pytest.mark.parametrize("rotor", range(4))
def test_quad_x_torque_and_yaw_signs_per_rotor(rotor):
    """Raising one rotor rolls, pitches and yaws the body as its position and spin direction imply."""
    quad = get_platform("quad_x")
    x = hover_state(quad, np.zeros(3))
    x_dot_hover = rhs_numpy(quad, x, np.zeros(4))
    np.testing.assert_allclose(x_dot_hover[RATE], 0.0, atol=1e-12)
    np.testing.assert_allclose(x_dot_hover[VEL], 0.0, atol=1e-12)
    x[GAMMA_START + rotor] += 100.0
    omega_dot = rhs_numpy(quad, x, np.zeros(4))[RATE]
    px, py, _ = quad.rotor_positions[rotor]
    sigma = quad.spin_directions[rotor]
    # thrust along +z at (px, py): torque p x f = (py f, -px f, 0); drag on a CCW rotor (sigma=+1) yaws CW
    assert np.sign(omega_dot[0]) == np.sign(py)
    assert np.sign(omega_dot[1]) == -np.sign(px)
    assert np.sign(omega_dot[2]) == -sigma
    expected = np.array([py * quad.thrust_coefficient, -px * quad.thrust_coefficient,
                         -sigma * quad.drag_coefficient]) * 100.0 / np.diag(quad.inertia)
    np.testing.assert_allclose(omega_dot, expected, rtol=1e-12)
    # the extra thrust also accelerates the level vehicle straight up
    v_dot = rhs_numpy(quad, x, np.zeros(4))[VEL]
    np.testing.assert_allclose(v_dot, [0.0, 0.0, quad.thrust_coefficient * 100.0 / quad.mass], atol=1e-12)


def test_quad_x_rotor_layout():
    """Rotor 1 front-left CCW, then clockwise around: front-right CW, rear-right CCW, rear-left CW."""
    quad = get_platform("quad_x")
    signs = np.sign(quad.rotor_positions[:, :2])
    np.testing.assert_array_equal(signs, [[1, 1], [1, -1], [-1, -1], [-1, 1]])


def test_yaw_from_spin_directions_only():
    """Speeding up the CCW pair and slowing the CW pair yaws the quad clockwise without roll or pitch."""
    quad = get_platform("quad_x")
    x = hover_state(quad, np.zeros(3))
    x[GAMMA_START:] += 50.0 * quad.spin_directions
    omega_dot = rhs_numpy(quad, x, np.zeros(4))[RATE]
    np.testing.assert_allclose(omega_dot[:2], 0.0, atol=1e-12)
    assert omega_dot[2] < 0


def test_tilted_hexa_is_fully_actuated_and_pushes_sideways_at_level_attitude():
    hexa = get_platform("tilted_hexa")
    allocation = hexa.allocation_matrix
    assert np.linalg.matrix_rank(allocation) == 6 and hexa.is_fully_actuated
    lateral = 0.1 * hexa.mass * GRAVITY
    for direction in ([1.0, 0.0], [0.0, 1.0], [-np.sqrt(0.5), np.sqrt(0.5)]):
        wrench = np.array([lateral * direction[0], lateral * direction[1], hexa.mass * GRAVITY, 0.0, 0.0, 0.0])
        gamma = np.linalg.solve(allocation, wrench)
        assert np.all(gamma >= hexa.omega_min**2) and np.all(gamma <= hexa.omega_max**2)
        x = hover_state(hexa, np.zeros(3))
        x[GAMMA_START:] = gamma
        x_dot = rhs_numpy(hexa, x, np.zeros(6))
        np.testing.assert_allclose(x_dot[VEL], [lateral * direction[0] / hexa.mass,
                                                lateral * direction[1] / hexa.mass, 0.0], atol=1e-9)
        np.testing.assert_allclose(x_dot[RATE], 0.0, atol=1e-9)


@pytest.mark.parametrize("name", ["quad_x", "quad_plus", "hexa"])
def test_coplanar_platforms_are_under_actuated(name):
    platform = get_platform(name)
    assert np.linalg.matrix_rank(platform.allocation_matrix) == 4
    assert not platform.is_fully_actuated


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_every_preset_hovers(name):
    platform = get_platform(name)
    gamma = platform.hover_gamma
    assert np.all(gamma >= platform.omega_min**2) and np.all(gamma <= platform.omega_max**2)
    np.testing.assert_allclose(platform.force_matrix @ gamma, [0.0, 0.0, platform.mass * GRAVITY], atol=1e-9)
    np.testing.assert_allclose(platform.torque_matrix @ gamma, 0.0, atol=1e-9)
    # and the plant at that rate stays at rest
    x = hover_state(platform, np.array([1.0, -2.0, 3.0]), yaw=0.7)
    x_dot = rhs_numpy(platform, x, np.zeros(platform.num_rotors))
    np.testing.assert_allclose(x_dot, 0.0, atol=1e-9)


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_every_preset_hovers_in_the_env(name):
    env = UAVPerceptionEnv(scenario="follow_obstacles", platform=name)
    env.reset(seed=0)
    start = env.state
    action = hover_action(env.platform)
    for _ in range(200):  # 3 s
        _, _, terminated, truncated, _ = env.step(action)
        assert not terminated and not truncated
    assert np.linalg.norm(env.state[POS] - start[POS]) < 1e-4


def test_quaternion_norm_after_1e5_plant_steps():
    """A spinning, tumbling vehicle over 10^5 RK4 steps keeps a unit quaternion (renormalised each step)."""
    quad = get_platform("quad_x")
    scenario = replace(get_scenario("follow"), duration=1e4)
    config = SimulationConfig(control_period=0.5)  # 100 plant steps per kernel call
    world = WorldBatch(quad, Camera(), scenario, Realism(), config, 1)
    world.reset_world(0, np.random.default_rng(0))
    world.state[0, RATE] = [0.8, -0.5, 1.3]
    world.action[0] = hover_action(quad)
    inertia = quad.inertia
    energy0 = world.state[0, RATE] @ inertia @ world.state[0, RATE]
    num_calls = 100_000 // config.substeps
    worst = 0.0
    for _ in range(num_calls):
        world.step()
        worst = max(worst, abs(np.linalg.norm(world.state[0, QUAT]) - 1.0))
    assert num_calls * config.substeps == 100_000
    assert worst <= 1e-9
    rates = world.state[0, RATE]
    assert np.all(np.abs(rates) > 1e-3)  # still spinning: the test exercised the attitude
    # hover rotors give zero torque: the rotational energy of the torque-free body is conserved
    assert rates @ inertia @ rates == pytest.approx(energy0, rel=1e-6)


def test_numpy_rk4_reference_matches_the_kernel():
    """rk4_step_numpy (the uncompiled reference) and the compiled kernel integrate identically."""
    quad = get_platform("quad_x")
    world = WorldBatch(quad, Camera(), get_scenario("follow"), Realism(), SimulationConfig(), 1)
    world.reset_world(0, np.random.default_rng(0))
    world.state[0, RATE] = [0.2, -0.1, 0.3]
    x = world.state[0].copy()
    world.action[0] = rate_action(quad, quad.hover_omega + np.array([0.5, -0.5, 0.2, 0.0]))
    period = world.config.control_period
    world.step()
    target = (quad.hover_omega + np.array([0.5, -0.5, 0.2, 0.0])) ** 2
    u = (target - x[GAMMA_START:]) / period
    for _ in range(world.config.substeps):
        x = rk4_step_numpy(quad, x, u, period / world.config.substeps)
    np.testing.assert_allclose(world.state[0], x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(world.state[0, GAMMA_START:], target, rtol=1e-12)
