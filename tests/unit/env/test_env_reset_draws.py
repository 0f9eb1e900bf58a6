"""The fast reset path (issue 11, section 2): the same draws, the same objects, as the validating constructors.

A randomized reset builds its scenario, bodies and plant without validating them again
(``Scenario._drawn``, ``BodyPath.from_valid_arrays``, ``Platform.scaled``). These tests hold every
one of them equal, field by field and bit for bit, to what the validating constructors build
from the same values, and pin a few draws of a seed (computed with the code before the fast path).
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env
from uav_perception_env.errors import ConfigError
from uav_perception_env.motion import BodyPath, path_state, waypoints
from uav_perception_env.presets import quad_x
from uav_perception_env.realism import ROBUSTNESS
from uav_perception_env.scenarios import SCENARIOS, unit_to_range

RANDOM_IDS = sorted(env_id for env_id in uav_perception_env.ENV_IDS if "Random" in env_id)
DERIVED = ("force_matrix", "torque_matrix", "allocation_matrix", "inertia_inv", "hover_gamma")


def assert_platforms_equal(a, b):
    for name in (*(f.name for f in dataclasses.fields(a)), *DERIVED):
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and not x.flags.writeable, name
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            assert type(x) is type(y) and x == y, name


def assert_paths_equal(a, b):
    for name in ("times", "positions", "velocities"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype == np.float64 and x.shape == y.shape and not x.flags.writeable, name
        np.testing.assert_array_equal(x, y, err_msg=name)


def assert_scenarios_equal(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, BodyPath):
            assert_paths_equal(x, y)
        elif f.name == "obstacles":
            assert len(x) == len(y)
            for p, q in zip(x, y, strict=True):
                assert_paths_equal(p, q)
        else:
            assert x == y, f.name


def test_unit_to_range_is_generator_uniform_bit_for_bit():
    bounds = np.random.default_rng(0)
    first, second = np.random.default_rng(1), np.random.default_rng(1)
    for _ in range(2000):
        low, high = np.sort(bounds.uniform(-10, 10, 2) * 10.0 ** bounds.uniform(-3, 3)).tolist()
        low = 0 if bounds.random() < 0.3 and high > 0 else low
        assert unit_to_range(first.random(), low, high) == second.uniform(low, high)
        np.testing.assert_array_equal(unit_to_range(first.random((3, 2)), low, high), second.uniform(low, high, (3, 2)))
    assert first.random() == second.random()  # the same stream consumed


@pytest.mark.parametrize("factors", [(1.0, 1.0, 1.0), (0.85, 1.2, 0.9), (1.15, 0.8, 1.1), (1.03, 0.97, 1.01)])
def test_scaled_platform_equals_with_changes(factors):
    nominal = quad_x()
    m, j, c = factors
    reference = nominal.with_changes(mass=nominal.mass * m, inertia=nominal.inertia * j,
                                     thrust_coefficient=nominal.thrust_coefficient * c)
    assert_platforms_equal(nominal.scaled(mass=m, inertia=j, thrust=c), reference)


def test_scaled_platform_checks_factors_and_hover():
    nominal = quad_x()
    for bad in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(ConfigError, match=r"Platform.scaled\(mass"):
            nominal.scaled(mass=bad, inertia=1.0, thrust=1.0)
    with pytest.raises(ConfigError, match="Platform.scaled"):
        nominal.scaled(mass=1.0, inertia="1", thrust=1.0)
    # a plant ten times heavier cannot hover within omega_max, whichever way it is built
    with pytest.raises(ConfigError, match="hover rotor rates"):
        nominal.with_changes(mass=10 * nominal.mass)
    with pytest.raises(ConfigError, match="hover rotor rates"):
        nominal.scaled(mass=10.0, inertia=1.0, thrust=1.0)


def test_sampled_plants_equal_validated_ones():
    nominal, rng = quad_x(), np.random.default_rng(3)
    for _ in range(20):
        plant = ROBUSTNESS.sample_platform(nominal, rng)
        assert_platforms_equal(plant, plant.with_changes())


@pytest.mark.parametrize("name", ["follow_random", "follow_obstacles_random", "track_trajectory_random"])
def test_drawn_scenarios_equal_validated_ones(name):
    base, rng = SCENARIOS[name](), np.random.default_rng(11)
    for _ in range(20):
        drawn = base.sample(rng)
        assert drawn.randomization is None and drawn.name == base.name + "-sample"
        rebuilt = dataclasses.replace(drawn, target=BodyPath(drawn.target.times, drawn.target.positions,
                                                             drawn.target.velocities),
                                      obstacles=tuple(BodyPath(o.times, o.positions, o.velocities)
                                                      for o in drawn.obstacles))
        assert_scenarios_equal(drawn, rebuilt)


def test_drawn_start_outside_the_arena_is_refused():
    base = SCENARIOS["follow_random"]()
    tight = dataclasses.replace(base, arena_low=(-0.05, -0.05, -1.0), arena_high=(0.05, 0.05, 2.0))
    with pytest.raises(ConfigError, match="Scenario.start_position"):
        for seed in range(20):
            tight.sample(np.random.default_rng(seed))


def test_compiled_path_state_equals_the_python_function_bit_for_bit():
    rng = np.random.default_rng(5)
    path = waypoints(rng.uniform(-5, 5, (5, 3)), np.cumsum(rng.uniform(0.3, 2.0, 5)))
    ts = np.concatenate([rng.uniform(-1.0, path.times[-1] + 1.0, 200), path.times])
    p, v, a = path.state(ts)
    out = np.empty(9)
    for i, t in enumerate(ts):
        path_state(path.times[None, None], path.positions[None, None], path.velocities[None, None], 0, 0,
                   path.num_knots, float(t), out)
        np.testing.assert_array_equal(np.concatenate([p[i], v[i], a[i]]), out)
    assert path.state(1.0)[0].shape == (3,)


# Draws of a vector env reset with seed 123 (world 0 and world 5), recorded with the code before the
# fast reset path: the start, the obstacle count and first obstacle's start, the plant's mass and
# hover rate, the mean wind force.
PINNED = {
    "UAVPerception/FollowObstaclesRandom-v0": [
        [[0.10941111794888608, -0.2677073887186664, 0.0], 1, [2.259812958078448, 5.651342839101269, 0.0],
         1.1174826005285703, 65.14111780240161, [0.09064440264015917, 0.7939676085723351, 0.0]],
        [[0.09550758056014041, -0.01673024915108784, 0.0], 1, [2.1523147632495228, 7.410697189509662, 0.0],
         0.9193753143072276, 58.81087406252923, [0.2980962965998565, 0.09013176011878378, 0.0]]],
    "UAVPerception/FollowRandom-v0": [
        [[0.10941111794888608, -0.2677073887186664, 1.0], 1, [1.8740177877923228, 0.8913354966556115, 1.0],
         1.0460545643047516, 63.6325488666962, [0.16736536549279576, 0.7223311041226819, 0.0]],
        [[0.09550758056014041, -0.01673024915108784, 1.0], 0, [],
         1.14918236337295, 69.43250573217641, [0.23681566373139717, -0.2526412259974343, 0.0]]],
    "UAVPerception/TrackTrajectoryRandom-v0": [
        [[0.10941111794888608, -0.2677073887186664, 0.0], 2, [7.090456868102983, 2.2524182382698736, 0.0],
         1.0826193079547344, 68.66742418090875, [0.15741046221466637, -0.4936769711075652, 0.0]],
        [[0.09550758056014041, -0.01673024915108784, 0.0], 2, [1.3668252873943152, 2.9529494850095963, 0.0],
         0.9641989766859183, 66.10963166432323, [-0.009120682257843023, 0.0224471757959539, 0.0]]],
}


def draws(env_id: str) -> list:
    env = gym.make_vec(env_id, num_envs=6, vectorization_mode="vector_entry_point")
    _, info = env.reset(seed=123)
    wind = env.unwrapped._world.wind
    out = []
    for b in (0, 5):
        scenario, plant = info["scenario"][b], info["plant"][b]
        first = scenario.obstacles[0].positions[0].tolist() if scenario.obstacles else []
        out.append([[float(v) for v in scenario.start_position], len(scenario.obstacles), first, plant.mass,
                    float(plant.hover_omega[0]), wind[b, 0].tolist()])
    env.close()
    return out


@pytest.mark.parametrize("env_id", RANDOM_IDS)
def test_pinned_draws(env_id):
    got, expected = draws(env_id), PINNED[env_id]
    for g, e in zip(got, expected, strict=True):
        assert g[1] == e[1]
        for x, y in zip([*g[0], *g[2], g[3], g[4], *g[5]], [*e[0], *e[2], e[3], e[4], *e[5]], strict=True):
            assert x == pytest.approx(y, rel=1e-12, abs=1e-12)
