"""The batched reset (issue 11, section 2): every world drawn together equals, bit for bit, the same world
drawn alone by the scalar code the batched path replaced (kept here as the reference), redraws included."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from uav_perception_env import scenarios
from uav_perception_env.motion import BodyPath
from uav_perception_env.platform import hover_gammas
from uav_perception_env.presets import quad_x, tilted_hexa
from uav_perception_env.realism import NUM_GUSTS, ROBUSTNESS
from uav_perception_env.scenarios import MAX_OBSTACLE_DRAWS, SCENARIOS
from uav_perception_env.simulator import plant_column, plant_columns, scaled_plant_columns

NAMES = ("follow_random", "follow_obstacles_random", "track_trajectory_random")


def scalar_layout(base, rng):
    """``Randomization.apply`` before the batched path: one draw after the other."""
    r = base.randomization
    start = np.asarray(base.start_position, float).copy()
    start[:2] += rng.uniform(-r.start_jitter, r.start_jitter, 2)
    jitter = np.zeros((base.target.num_knots, 3))
    jitter[:, :2] = rng.uniform(-r.target_jitter, r.target_jitter, (base.target.num_knots, 2))
    target = BodyPath(base.target.times, base.target.positions + jitter, base.target.velocities)
    guide = base.reference if base.task == "track" else target
    lag = 0.0 if base.task == "track" else r.crossing_lag
    obstacles, attempts = [], 0
    for _ in range(int(rng.integers(r.obstacle_count[0], r.obstacle_count[1] + 1))):
        for _attempt in range(MAX_OBSTACLE_DRAWS):
            attempts += 1
            t_cross = rng.uniform(*r.crossing_window) * base.duration
            point = guide.state(max(t_cross - lag, 0.0))[0]
            heading = rng.uniform(0, 2 * np.pi)
            speed = rng.uniform(*r.obstacle_speed)
            velocity = speed * np.array([np.cos(heading), np.sin(heading), 0.0])
            position = point - velocity * t_cross
            if np.linalg.norm(position - start) > 2.0 * base.d_min:
                break
        obstacles.append((position, velocity))
    rel = target.state(0.0)[0] - start
    return start, target.positions, obstacles, float(np.arctan2(rel[1], rel[0])), attempts


def scalar_plant_and_wind(realism, platform, rng):
    """``Realism.sample_platform`` and ``sample_wind`` before the batched path."""
    plant = platform.with_changes(mass=platform.mass * rng.uniform(*realism.mass_scale),
                                  inertia=platform.inertia * rng.uniform(*realism.inertia_scale),
                                  thrust_coefficient=platform.thrust_coefficient * rng.uniform(*realism.thrust_scale))
    wind = np.zeros((1 + 3 * NUM_GUSTS, 3))
    heading = rng.uniform(0, 2 * np.pi)
    wind[0, :2] = rng.uniform(0, realism.wind_force) * np.array([np.cos(heading), np.sin(heading)])
    wind[1:1 + NUM_GUSTS] = realism.gust_force / NUM_GUSTS * rng.uniform(0.5, 1.0, (NUM_GUSTS, 3))
    wind[1 + NUM_GUSTS:1 + 2 * NUM_GUSTS] = rng.uniform(*realism.gust_frequency, (NUM_GUSTS, 3))
    wind[1 + 2 * NUM_GUSTS:] = rng.uniform(0, 2 * np.pi, (NUM_GUSTS, 3))
    return plant, wind


def crowded(name):
    """A layout whose obstacles often start too close (d_min 4 m): many redraws, some past the drawn stream."""
    base = SCENARIOS[name]()
    return dataclasses.replace(base, d_min=4.0, d_target=4.5, collision_distance=0.25)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(("is_crowded", "realism"), [(False, True), (True, True), (True, False)],
                         ids=["registered", "crowded", "crowded-layout-only"])
def test_batched_draw_equals_the_scalar_draws(name, is_crowded, realism):
    base = crowded(name) if is_crowded else SCENARIOS[name]()
    trailing = ROBUSTNESS.plant_draws + ROBUSTNESS.wind_draws if realism else 0
    seeds = range(40)
    rngs = [np.random.default_rng(s) for s in seeds]
    layouts, draws = base.randomization.draw(base, rngs, trailing)
    if realism:
        plants = ROBUSTNESS.plants(quad_x(), draws[:, :ROBUSTNESS.plant_draws])
        winds = ROBUSTNESS.winds(draws[:, ROBUSTNESS.plant_draws:])
    redraws = past_stream = 0
    for w, seed in enumerate(seeds):
        rng = np.random.default_rng(seed)
        start, target, obstacles, yaw, attempts = scalar_layout(base, rng)
        redraws += attempts - len(obstacles)
        past_stream += attempts > len(obstacles) + trailing // 3
        if realism:
            plant, wind = scalar_plant_and_wind(ROBUSTNESS, quad_x(), rng)
            for field in ("mass", "thrust_coefficient", "inertia", "inertia_inv", "force_matrix", "torque_matrix",
                          "hover_gamma"):
                np.testing.assert_array_equal(getattr(plants[w], field), getattr(plant, field), err_msg=field)
            np.testing.assert_array_equal(winds[w], wind)
        np.testing.assert_array_equal(layouts.start[w], start)
        np.testing.assert_array_equal(layouts.target[w], target)
        assert layouts.yaw[w] == yaw and layouts.obstacle_counts[w] == len(obstacles)
        for l, (position, velocity) in enumerate(obstacles):
            np.testing.assert_array_equal(layouts.obstacle_positions[w, l], position)
            np.testing.assert_array_equal(layouts.obstacle_velocities[w, l], velocity)
        assert rngs[w].random() == rng.random()  # the same stream consumed
    if is_crowded:  # redraws; without trailing draws, beyond the doubles drawn up front (then drawn on)
        assert redraws > 0 and (past_stream > 0 or realism)


@pytest.mark.parametrize("name", NAMES)
def test_draws_near_the_distance_bound_are_decided_as_the_scalar_draw(name, monkeypatch):
    """A candidate obstacle whose start distance lies near 2 d_min is decided by np.linalg.norm, as the scalar draw
    decides it (``_UNDECIDED``): with the band widened to every candidate, the draws still equal the scalar ones."""
    monkeypatch.setattr(scenarios, "_NEAR", 10.0)
    base = crowded(name)
    rngs = [np.random.default_rng(s) for s in range(30)]
    layouts, _ = base.randomization.draw(base, rngs, 5)
    for w in range(30):
        rng = np.random.default_rng(w)
        start, target, obstacles, yaw, _ = scalar_layout(base, rng)
        assert layouts.obstacle_counts[w] == len(obstacles) and layouts.yaw[w] == yaw
        for l, (position, velocity) in enumerate(obstacles):
            np.testing.assert_array_equal(layouts.obstacle_positions[w, l], position)
            np.testing.assert_array_equal(layouts.obstacle_velocities[w, l], velocity)
        rng.random(5)
        assert rngs[w].random() == rng.random()


@pytest.mark.parametrize("env_id", ["UAVPerception/FollowObstaclesRandom-v0", "UAVPerception/TrackTrajectoryRandom-v0"])
def test_worlds_reset_together_equal_worlds_reset_alone(env_id):
    together = gym.make_vec(env_id, num_envs=20, vectorization_mode="vector_entry_point", sensing="camera")
    alone = gym.make_vec(env_id, num_envs=20, vectorization_mode="vector_entry_point", sensing="camera")
    together.reset(seed=4)
    alone.reset(seed=4)
    a, b = together.unwrapped, alone.unwrapped
    worlds = np.array([1, 2, 7, 8, 9, 19])
    for _ in range(3):
        a._world.reset_worlds(worlds, [a._rngs[i] for i in worlds])
        for i in worlds:
            b._world.reset_world(int(i), b._rngs[i])
    for name in ("state", "path_t", "path_p", "path_v", "path_n", "plant", "wind", "rng", "lanes", "fext"):
        np.testing.assert_array_equal(getattr(a._world, name), getattr(b._world, name), err_msg=name)
    together.close()
    alone.close()


@pytest.mark.parametrize("platform", [quad_x(), tilted_hexa()], ids=lambda p: p.name)
def test_hover_gammas_equal_lstsq_bit_for_bit(platform):
    factors = np.random.default_rng(2).uniform(0.8, 1.2, (30, 3))
    plants = platform.scaled_many(factors)
    allocation = np.array([p.allocation_matrix for p in plants])
    weight = np.array([p.mass * p.gravity for p in plants])
    gamma = hover_gammas(allocation, weight, platform.omega_min, platform.omega_max)
    for w, p in enumerate(plants):
        wrench = np.array([0.0, 0.0, weight[w], 0.0, 0.0, 0.0])
        np.testing.assert_array_equal(gamma[w], np.linalg.lstsq(p.allocation_matrix, wrench, rcond=None)[0])
        np.testing.assert_array_equal(p.hover_gamma, gamma[w])


@pytest.mark.parametrize("platform", [quad_x(), tilted_hexa()], ids=lambda p: p.name)
def test_scaled_batch_arrays_are_its_plants_fields(platform):
    """The reset builds the integrator's columns and start rotor states from ``scaled_batch``'s stacked arrays:
    they must be the plants' own fields, so the columns equal ``plant_columns`` of the plant objects."""
    scaled = platform.scaled_batch(np.random.default_rng(4).uniform(0.8, 1.2, (7, 3)))
    np.testing.assert_array_equal(scaled_plant_columns(scaled), plant_columns(scaled.plants))
    np.testing.assert_array_equal(scaled.hover_gamma, [p.hover_gamma for p in scaled.plants])
    assert [p.mass for p in scaled.plants] == scaled.mass.tolist()


@pytest.mark.parametrize("env_id", ["UAVPerception/FollowObstaclesRandom-v0", "UAVPerception/TrackTrajectoryRandom-v0",
                                    "UAVPerception/FollowObstacles-v0"])
def test_started_episodes_hold_their_drawn_scenario_plant_and_seed(env_id):
    """``start_episodes`` (one compiled copy for all worlds) writes each world's rows as the drawn episode says:
    the path rows of its drawn scenario (as ``_write_paths`` writes a scenario), the integrator's column of its
    plant at its start state, its seed, wind, and zeroed metrics; the other worlds' rows untouched."""
    env = gym.make_vec(env_id, num_envs=40, vectorization_mode="vector_entry_point", sensing="camera")
    env.reset(seed=5)
    u = env.unwrapped
    world = u._world
    action = np.zeros((40, world.platform.num_rotors))
    for _ in range(5):
        env.step(action)
    before = {name: getattr(world, name).copy() for name in ("state", "path_p", "lanes", "metrics", "rng")}
    worlds = np.array([0, 3, 16, 17, 39])
    draws = world.draw_episodes(worlds, [u._rngs[b] for b in worlds])
    world.start_episodes(draws)
    lay = world.lane_layout
    others = np.setdiff1d(np.arange(40), worlds)
    for name, value in before.items():
        if name != "lanes":
            np.testing.assert_array_equal(getattr(world, name)[..., others] if name == "metrics"
                                          else getattr(world, name)[others], value[..., others] if name == "metrics"
                                          else value[others], err_msg=name)
    reference = world.__class__.__new__(world.__class__)
    reference.__dict__.update({name: getattr(world, name).copy() for name in ("path_t", "path_p", "path_v", "path_n")},
                              max_obstacles=world.max_obstacles)
    for i, b in enumerate(worlds.tolist()):
        reference._write_paths(b, world.episode_scenarios[b])
        for name in ("path_t", "path_p", "path_v", "path_n"):
            np.testing.assert_array_equal(getattr(world, name)[b], getattr(reference, name)[b], err_msg=name)
        column = world._lanes3[b // 16, :, b % 16]
        np.testing.assert_array_equal(column[:lay.nx], world.state[b])
        np.testing.assert_array_equal(column[lay.u:lay.mass], 0.0)
        np.testing.assert_array_equal(column[lay.mass:], plant_column(world.episode_platforms[b]))
        np.testing.assert_array_equal(world.state[b, -world.platform.num_rotors:],
                                      world.episode_platforms[b].hover_gamma)
        assert world.rng[b] == draws.seeds[i] and world.step_index[b] == 0 and world.termination[b] == 0
        np.testing.assert_array_equal(world.wind[b], draws.wind_rows[i])
        assert not world.metrics[:, b].any() and not world.terms[:, b].any()
        assert not world._fext4[b // 16, :, :, b % 16].any()
    env.close()
