"""Invalid configurations fail when built, with a ValueError (ConfigError) naming the field."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from uav_perception_env import (
    BodyPath,
    Camera,
    ConfigError,
    Randomization,
    Realism,
    RewardWeights,
    Scenario,
    SimulationConfig,
    UAVPerceptionEnv,
    UAVPerceptionVectorEnv,
    get_platform,
    get_scenario,
    static,
    waypoints,
)

QUAD = get_platform("quad_x")
FOLLOW = get_scenario("follow")


def _quad(**changes):
    return lambda: QUAD.with_changes(**changes)


def _scenario(**changes):
    return lambda: replace(FOLLOW, **changes)


def _make(**kwargs):
    return lambda: gym.make("UAVPerception/Follow-v0", **kwargs)


INVALID = {
    # Platform
    "three rotors": (_quad(rotor_positions=QUAD.rotor_positions[:3], rotor_axes=QUAD.rotor_axes[:3],
                           spin_directions=QUAD.spin_directions[:3]), r"Platform\.rotor_positions.*K >= 4"),
    "negative mass": (_quad(mass=-1.0), r"Platform\.mass"),
    "zero thrust coefficient": (_quad(thrust_coefficient=0.0), r"Platform\.thrust_coefficient"),
    "negative drag coefficient": (_quad(drag_coefficient=-1e-5), r"Platform\.drag_coefficient"),
    "inertia not positive definite": (_quad(inertia=np.diag([0.015, -0.015, 0.07])),
                                      r"Platform\.inertia.*positive definite"),
    "asymmetric inertia": (_quad(inertia=np.array([[0.015, 0.001, 0.0], [0.0, 0.015, 0.0], [0.0, 0.0, 0.07]])),
                           r"Platform\.inertia.*symmetric"),
    "inertia wrong shape": (_quad(inertia=np.eye(2)), r"Platform\.inertia.*shape"),
    "non-unit rotor axes": (_quad(rotor_axes=np.tile([0.0, 0.0, 1.1], (4, 1))), r"Platform\.rotor_axes.*unit"),
    "rotor axes count mismatch": (_quad(rotor_axes=np.tile([0.0, 0.0, 1.0], (5, 1))), r"Platform\.rotor_axes"),
    "spin direction 0.5": (_quad(spin_directions=[1.0, -1.0, 0.5, -1.0]), r"Platform\.spin_directions"),
    "non-finite rotor position": (_quad(rotor_positions=np.full((4, 3), np.nan)),
                                  r"Platform\.rotor_positions.*finite"),
    "all rotors spin the same way (no yaw balance)": (_quad(spin_directions=[1.0, 1.0, 1.0, 1.0]),
                                                     r"hover.*spin_directions"),
    "too heavy to hover": (_quad(mass=10.0), r"hover rotor rates.*omega_min, omega_max"),
    "omega_max below omega_min": (_quad(omega_max=10.0), r"Platform\.omega_max"),
    "omega_min zero": (_quad(omega_min=0.0), r"Platform\.omega_min"),
    "omega_dot_max not positive": (_quad(omega_dot_max=0.0), r"Platform\.omega_dot_max"),
    "omega_dot_min not negative": (_quad(omega_dot_min=5.0), r"Platform\.omega_dot_min"),
    "max_body_rate zero": (_quad(max_body_rate=0.0), r"Platform\.max_body_rate"),
    "omega_dot_max infinite": (_quad(omega_dot_max=np.inf), r"Platform\.omega_dot_max must be finite"),
    "omega_dot_min infinite": (_quad(omega_dot_min=-np.inf), r"Platform\.omega_dot_min must be finite"),
    "mass a string": (_quad(mass="0.9"), r"Platform\.mass must be a real number \(got '0\.9' of type str\)"),
    # Camera
    "fov of pi": (lambda: Camera(fov_horizontal=np.pi), r"Camera\.fov_horizontal"),
    "negative vertical fov": (lambda: Camera(fov_vertical=-0.1), r"Camera\.fov_vertical"),
    "non-unit camera quaternion": (lambda: Camera(quaternion=(1.0, 0.0, 0.0, 0.1)), r"Camera\.quaternion.*unit"),
    "camera quaternion of 3 entries": (lambda: Camera(quaternion=(1.0, 0.0, 0.0)), r"Camera\.quaternion"),
    "camera offset of 2 entries": (lambda: Camera(offset=(0.1, 0.0)), r"Camera\.offset"),
    # Scenario
    "d_target below d_min": (_scenario(d_target=0.4), r"Scenario\.d_target.*d_min"),
    "d_target equal to d_min": (_scenario(d_target=0.5), r"Scenario\.d_target"),
    "d_min zero": (_scenario(d_min=0.0), r"Scenario\.d_min"),
    "collision distance above d_min": (_scenario(collision_distance=0.6), r"Scenario\.collision_distance"),
    "start outside the arena": (_scenario(start_position=(0.0, 0.0, 20.0)), r"Scenario\.start_position.*arena"),
    "arena low above high": (_scenario(arena_low=(20.0, -15.0, -10.0)), r"Scenario\.arena_low/high"),
    "unknown task": (_scenario(task="orbit"), r"Scenario\.task"),
    "track without reference": (_scenario(task="track"), r"Scenario\.reference"),
    "negative duration": (_scenario(duration=-1.0), r"Scenario\.duration"),
    "target not a BodyPath": (_scenario(target=(4.0, 0.0, 1.0)), r"Scenario\.target"),
    "obstacle not a BodyPath": (_scenario(obstacles=([1.0, 0.0, 0.0],)), r"Scenario\.obstacles\[0\]"),
    "start yaw nan": (_scenario(start_yaw=float("nan")), r"Scenario\.start_yaw"),
    # motion
    "knot times not increasing": (lambda: BodyPath([0.0, 0.0], [[0, 0, 0], [1, 0, 0]], [[0, 0, 0]] * 2),
                                  r"BodyPath\.times.*increasing"),
    "knot positions of the wrong shape": (lambda: BodyPath([0.0, 1.0], [[0, 0, 0]], [[0, 0, 0]] * 2),
                                          r"BodyPath\.positions"),
    "waypoints and times of different lengths": (lambda: waypoints([[0, 0, 0], [1, 0, 0]], [0.0, 1.0, 2.0]),
                                                 r"waypoints"),
    # Randomization
    "obstacle count low above high": (lambda: Randomization(obstacle_count=(3, 1)), r"Randomization\.obstacle_count"),
    "obstacle count not a pair": (lambda: Randomization(obstacle_count=3), r"Randomization\.obstacle_count.*pair"),
    "fractional obstacle count": (lambda: Randomization(obstacle_count=(0.5, 2)), r"Randomization\.obstacle_count"),
    "obstacle count past 32-bit draws": (lambda: Randomization(obstacle_count=(0, 2**31)),
                                         r"Randomization\.obstacle_count.*2147483648"),
    "negative start jitter": (lambda: Randomization(start_jitter=-0.1), r"Randomization\.start_jitter"),
    "zero obstacle speed": (lambda: Randomization(obstacle_speed=(0.0, 1.0)), r"Randomization\.obstacle_speed"),
    "crossing window beyond 1": (lambda: Randomization(crossing_window=(0.5, 1.5)), r"Randomization\.crossing_window"),
    "negative crossing lag": (lambda: Randomization(crossing_lag=-1.0), r"Randomization\.crossing_lag"),
    # Realism
    "mass scale low above high": (lambda: Realism(mass_scale=(1.2, 1.1)), r"Realism\.mass_scale"),
    "zero thrust scale": (lambda: Realism(thrust_scale=(0.0, 1.0)), r"Realism\.thrust_scale"),
    "mass scale not a pair": (lambda: Realism(mass_scale=1.1), r"Realism\.mass_scale"),
    "negative wind": (lambda: Realism(wind_force=-1.0), r"Realism\.wind_force"),
    "nan position noise": (lambda: Realism(position_noise=float("nan")), r"Realism\.position_noise"),
    # RewardWeights
    "negative reward weight": (lambda: RewardWeights(alive=-1.0), r"RewardWeights\.alive"),
    "reward weight a string": (_make(reward_weights={"alive": "1"}),
                               r"RewardWeights\.alive must be a real number \(got '1' of type str\)"),
    # SimulationConfig
    "control period not a multiple of 1/200 s": (lambda: SimulationConfig(control_period=0.012), r"control_period"),
    "control period zero": (lambda: SimulationConfig(control_period=0.0), r"control_period"),
    "unknown action mode": (lambda: SimulationConfig(action_mode="torque"), r"action_mode"),
    "max tilt zero": (lambda: SimulationConfig(max_tilt=0.0), r"max_tilt"),
    "negative preview time": (lambda: SimulationConfig(preview_times=(0.0, -0.5)), r"preview_times"),
    "negative max_obstacles": (lambda: SimulationConfig(max_obstacles=-1), r"max_obstacles"),
    "fractional max_obstacles": (lambda: SimulationConfig(max_obstacles=2.5), r"max_obstacles"),
    "preview_times a scalar": (_make(preview_times=0.5), r"preview_times"),
    "infinite preview time": (lambda: SimulationConfig(preview_times=(0.0, np.inf)), r"preview_times"),
    "preview time a string": (lambda: SimulationConfig(preview_times=(0.0, "0.5")),
                              r"preview_times\[1\] must be a real number"),
    "control period a string": (_make(control_period="0.015"),
                                r"control_period must be a real number \(got '0\.015' of type str\)"),
    "simulation rate a string": (lambda: SimulationConfig(simulation_rate="200"), r"simulation_rate must be a real"),
    "max_obstacles a bool": (_make(max_obstacles=True), r"max_obstacles must be an integer \(got True of type bool\)"),
    "control period longer than the episode": (_make(control_period=10.0),
                                               r"control_period must be <= the scenario's duration 8 s"),
    "vector env control period longer than the episode": (
        lambda: UAVPerceptionVectorEnv(num_envs=2, scenario="follow", control_period=8.5), r"control_period.*duration"),
    # env kwargs, through gym.make
    "unknown env kwarg": (_make(contrl_period=0.015), r"unknown env option.*contrl_period"),
    "unknown platform name": (_make(platform="octo"), r"platform.*quad_x"),
    "unknown scenario name": (lambda: gym.make("UAVPerception/Follow-v0", scenario="chase"), r"scenario.*follow"),
    "bad render mode": (lambda: UAVPerceptionEnv(render_mode="ascii"), r"render_mode"),
    "unknown realism preset": (_make(realism="storm"), r"realism.*robustness"),
    "realism dict with an unknown field": (_make(realism={"mass": 2.0}), r"realism"),
    "camera dict with a bad fov": (_make(camera={"fov_horizontal": 4.0}), r"Camera\.fov_horizontal"),
    "reward weights of the wrong type": (_make(reward_weights=[1.0, 2.0]), r"reward_weights"),
    "env control period not a multiple": (_make(control_period=0.011), r"control_period"),
    "env action mode": (_make(action_mode="thrust"), r"action_mode"),
    "max_obstacles below the scenario's count": (
        lambda: gym.make("UAVPerception/FollowObstacles-v0", max_obstacles=1), r"max_obstacles"),
    "vector env with zero worlds": (lambda: UAVPerceptionVectorEnv(num_envs=0), r"num_envs"),
    "vector env with 2.5 worlds": (lambda: UAVPerceptionVectorEnv(num_envs=2.5),
                                   r"num_envs must be an integer \(got 2\.5 of type float\)"),
    "vector env with 2.5 worlds through make_vec": (
        lambda: gym.make_vec("UAVPerception/Follow-v0", num_envs=2.5, vectorization_mode="vector_entry_point"),
        r"num_envs must be an integer"),
    "vector env max_episode_steps fractional": (lambda: UAVPerceptionVectorEnv(num_envs=1, max_episode_steps=2.5),
                                                r"max_episode_steps must be an integer"),
    "vector env max_episode_steps zero": (lambda: UAVPerceptionVectorEnv(num_envs=1, max_episode_steps=0),
                                          r"max_episode_steps"),
    "platform of the wrong type": (lambda: UAVPerceptionEnv(platform=4), r"platform"),
}


@pytest.mark.parametrize(("build", "match"), list(INVALID.values()), ids=list(INVALID))
def test_invalid_config_is_rejected_with_a_message(build, match):
    with pytest.raises(ValueError, match=match) as excinfo:
        build()
    assert isinstance(excinfo.value, ConfigError)


def test_valid_custom_configs_are_accepted():
    """The validation does not reject what is allowed (a custom scenario, platform and camera)."""
    scenario = Scenario(name="custom", task="track", duration=2.0, start_position=(1.0, 1.0, 1.0),
                        target=static([3.0, 1.0, 1.0]), reference=waypoints([[1, 1, 1], [2, 1, 1]], [0.0, 2.0]),
                        d_min=0.6, d_target=1.2)
    platform = QUAD.with_changes(name="heavy", mass=1.3)
    env = UAVPerceptionEnv(scenario=scenario, platform=platform, camera={"fov_horizontal": 1.0},
                           control_period=0.01, max_obstacles=2)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.observation_layout.max_obstacles == 2
    assert "tracking_error" in info
