"""The pure-RL wrappers: action history (single and vector, across autoresets), the privileged info
(equal to the episode's plant, wind and true states), the violation penalty (equal to the bounds'
violations computed from the true state)."""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np
import pytest

from uav_perception_env import kernels as K
from uav_perception_env.errors import ConfigError
from uav_perception_env.info import VIOLATION_TOLERANCE
from uav_perception_env.wrappers import (
    PRIVILEGED_SIZE,
    ActionHistory,
    ActionHistoryObservation,
    PrivilegedInfo,
    VectorActionHistoryObservation,
    VectorPrivilegedInfo,
    VectorViolationPenalty,
    ViolationPenalty,
    hover_command,
)

ENV_ID = "UAVPerception/FollowRandom-v0"


def make_vec(num_envs: int):
    return gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point")


def crashing_actions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Random rotor commands: the vehicle flips within ~30-70 steps, so episodes end and worlds autoreset."""
    return rng.uniform(-1, 1, shape).astype(np.float32)


def test_single_env_history_holds_the_last_actions_newest_first_and_restarts_at_reset():
    env = ActionHistoryObservation(gym.make(ENV_ID), 3)
    n_obs = env.unwrapped.observation_space.shape[0]
    fill = hover_command(env)
    assert env.observation_space.shape == (n_obs + 12,)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[n_obs:], np.tile(fill, 3))
    actions = [np.full(4, v, dtype=np.float32) for v in (0.1, 0.2, 0.3, 0.4)]
    for i, a in enumerate(actions):
        obs, *_ = env.step(a)
        expected = [*reversed(actions[max(0, i - 2):i + 1]), *([fill] * max(0, 2 - i))]
        np.testing.assert_array_equal(obs[n_obs:], np.concatenate(expected))
    obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(obs[n_obs:], np.tile(fill, 3))


def test_vector_history_equals_an_independent_record_across_autoresets():
    n, length = 3, 4
    env = VectorActionHistoryObservation(make_vec(n), length)
    n_obs = env.unwrapped.single_observation_space.shape[0]
    fill = hover_command(env)
    obs, _ = env.reset(seed=5)
    records = [deque([fill] * length, maxlen=length) for _ in range(n)]
    rng = np.random.default_rng(0)
    resetting, autoresets = np.zeros(n, dtype=bool), 0
    for _ in range(150):
        actions = crashing_actions(rng, (n, 4))
        obs, _, terminated, truncated, _ = env.step(actions)
        for b in range(n):
            if resetting[b]:  # this step returned the reset observation: the action was not applied
                records[b] = deque([fill] * length, maxlen=length)
                autoresets += 1
            else:
                records[b].appendleft(actions[b])
            np.testing.assert_array_equal(obs[b, n_obs:], np.concatenate(list(records[b])))
        resetting = terminated | truncated
    assert autoresets >= 3


def test_vector_history_equals_the_single_env_wrapper_per_world():
    n = 2
    vec = VectorActionHistoryObservation(make_vec(n), 5)
    singles = [ActionHistoryObservation(gym.make(ENV_ID), 5) for _ in range(n)]
    obs, _ = vec.reset(seed=7)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=7 + i)[0])
    rng = np.random.default_rng(1)
    for _ in range(25):
        actions = rng.uniform(-0.2, 0.2, (n, 4)).astype(np.float32)
        obs, *_ = vec.step(actions)
        for i, env in enumerate(singles):
            np.testing.assert_array_equal(obs[i], env.step(actions[i])[0])


def true_privileged(vec, info: dict, plants: list) -> np.ndarray:
    """The privileged rows computed independently: the episodes' Platforms, the wind's sinusoids, the
    scenario's target path at the env's time and the true plant state."""
    base = vec.unwrapped
    world, nominal = base._world, base.platform
    states = base.states
    rows = np.empty((base.num_envs, PRIVILEGED_SIZE))
    for b in range(base.num_envs):
        plant = plants[b]
        t = world.step_index[b] * base.sim_config.control_period
        w = world.wind[b]
        amp, freq, phase = (w[k:k + K.NUM_GUSTS] for k in (K.WIND_AMP, K.WIND_FREQ, K.WIND_PHASE))
        gusts = amp * np.sin(2 * np.pi * freq * t + phase)
        target_p, target_v, _ = world.episode_scenarios[b].target.state(t)
        rows[b] = np.concatenate([[plant.mass / nominal.mass, plant.inertia[1, 1] / nominal.inertia[1, 1],
                                   plant.thrust_coefficient / nominal.thrust_coefficient],
                                  w[0] + gusts.sum(axis=0), np.ravel(target_p) - states[b, :3], np.ravel(target_v),
                                  states[b, :3], states[b, 7:10]])
    return rows


def test_vector_privileged_info_equals_the_plant_wind_and_true_states_across_autoresets():
    n = 3
    env = VectorPrivilegedInfo(make_vec(n))
    _, info = env.reset(seed=11)
    plants = list(info["plant"])
    assert info["privileged"].shape == (n, PRIVILEGED_SIZE) and info["privileged"].dtype == np.float32
    np.testing.assert_allclose(info["privileged"], true_privileged(env, info, plants), rtol=1e-6, atol=1e-6)
    assert np.ptp(info["privileged"][:, 0]) > 0  # the worlds fly different plants
    rng = np.random.default_rng(2)
    new_plants = 0
    for _ in range(120):
        _, _, _, _, info = env.step(crashing_actions(rng, (n, 4)))
        if "plant" in info:
            for b in np.flatnonzero(info["_plant"]):
                plants[b] = info["plant"][b]
                new_plants += 1
        np.testing.assert_allclose(info["privileged"], true_privileged(env, info, plants), rtol=1e-6, atol=1e-6)
    assert new_plants >= 3


def test_single_env_privileged_info_equals_the_reset_plant_and_the_vector_row():
    env = PrivilegedInfo(gym.make(ENV_ID))
    vec = VectorPrivilegedInfo(make_vec(1))
    _, info = env.reset(seed=3)
    _, vinfo = vec.reset(seed=3)
    plant, nominal = info["plant"], env.unwrapped.platform
    np.testing.assert_allclose(info["privileged"][:3], [plant.mass / nominal.mass,
                                                        plant.inertia[2, 2] / nominal.inertia[2, 2],
                                                        plant.thrust_coefficient / nominal.thrust_coefficient],
                               rtol=1e-6)
    np.testing.assert_array_equal(info["privileged"], vinfo["privileged"][0])
    action = np.full(4, 0.1, dtype=np.float32)
    for _ in range(10):
        info = env.step(action)[-1]
        vinfo = vec.step(action[None])[-1]
        np.testing.assert_array_equal(info["privileged"], vinfo["privileged"][0])


def independent_violations(vec) -> np.ndarray:
    """Body-rate and speed bounds violated, from the true state: |omega|_inf and |v| past the bound by 1 %."""
    states, p = vec.unwrapped.states, vec.unwrapped.platform
    rate = np.abs(states[:, 10:13]).max(axis=1) > p.max_body_rate * (1 + VIOLATION_TOLERANCE)
    speed = np.linalg.norm(states[:, 7:10], axis=1) > p.max_speed * (1 + VIOLATION_TOLERANCE)
    return rate.astype(float) + speed.astype(float)


def test_vector_penalty_equals_the_violations_of_the_true_state_and_is_zero_in_autoreset_steps():
    n, weight = 3, 0.7
    plain, penalised = make_vec(n), VectorViolationPenalty(make_vec(n), weight)
    plain.reset(seed=4)
    penalised.reset(seed=4)
    rng = np.random.default_rng(3)
    resetting, charged = np.zeros(n, dtype=bool), 0
    for _ in range(120):
        actions = crashing_actions(rng, (n, 4))
        _, reward, terminated, truncated, _ = plain.step(actions)
        _, shaped, _, _, info = penalised.step(actions)
        expected = weight * independent_violations(penalised)
        expected[resetting] = 0.0
        np.testing.assert_allclose(reward - shaped, expected, atol=1e-12)
        np.testing.assert_allclose(info["violation_penalty"], expected, atol=1e-12)
        charged += int((expected > 0).sum())
        resetting = terminated | truncated
    assert charged >= 5 and resetting.dtype == bool


def test_single_env_penalty_equals_the_violations_of_the_true_state():
    env = ViolationPenalty(gym.make(ENV_ID), 2.0)
    plain = gym.make(ENV_ID)
    env.reset(seed=0)
    plain.reset(seed=0)
    rng = np.random.default_rng(4)
    charged = 0
    for _ in range(40):
        a = crashing_actions(rng, (4,))
        _, shaped, terminated, truncated, info = env.step(a)
        _, reward, *_ = plain.step(a)
        x = env.unwrapped.state
        p = env.unwrapped.platform
        n = (float(np.abs(x[10:13]).max() > p.max_body_rate * (1 + VIOLATION_TOLERANCE))
             + float(np.linalg.norm(x[7:10]) > p.max_speed * (1 + VIOLATION_TOLERANCE)))
        assert info["violation_penalty"] == pytest.approx(2.0 * n)
        assert reward - shaped == pytest.approx(2.0 * n)
        charged += n > 0
        if terminated or truncated:
            break
    assert charged >= 1


@pytest.mark.parametrize(("build", "match"), [
    (lambda: ActionHistory(2, np.zeros(4), 0), "action_history"),
    (lambda: ActionHistory(2, np.zeros(4), 2.5), "action_history"),
    (lambda: VectorViolationPenalty(make_vec(1), -1.0), "violation_penalty"),
    (lambda: ViolationPenalty(gym.make(ENV_ID), float("nan")), "violation_penalty"),
])
def test_bad_arguments_name_the_parameter(build, match):
    with pytest.raises((ConfigError, ValueError), match=match):
        build()
