"""The curriculum and the survival reward: stages switch at their first step (the training env is rebuilt
then, at the stage's difficulty), difficulty 1 is the registered id and 0 the nominal plant, the reward's
values from the env's own terms, a surviving step always pays, a terminating one pays the penalty."""

from __future__ import annotations

import json
import re

import gymnasium as gym
import numpy as np
import pytest

import training.lean_ppo as lean_ppo
from training.cli import main as cli_main
from training.config import default_config
from training.curriculum import (
    CurriculumConfig,
    VectorSurvivalReward,
    bound_excess,
    clearance_shortfall,
    fov_shortfall,
    scaled_env_kwargs,
    survival_reward,
    termination_probability,
)
from uav_perception_env import kernels as K
from uav_perception_env.errors import ConfigError
from uav_perception_env.info import VIOLATION_TOLERANCE
from uav_perception_env.realism import ROBUSTNESS, Realism
from uav_perception_env.scenarios import FOLLOW_RANDOMIZATION
from uav_perception_env.wrappers import violation_count

ENV_ID = "UAVPerception/FollowRandom-v0"


def test_stage_at_switches_at_each_stage_first_step():
    cur = CurriculumConfig(stage_steps=(0, 100, 250), difficulties=(0.0, 0.5, 1.0), penalties=(0.1, 0.2, 0.5))
    assert [cur.stage_at(s) for s in (0, 99, 100, 249, 250, 10**9)] == [0, 0, 1, 1, 2, 2]
    assert CurriculumConfig.flat(0.5).stage_at(10**6) == 0


def test_difficulty_one_is_the_registered_id_and_zero_the_nominal_plant():
    full = scaled_env_kwargs(ENV_ID, None, 1.0)
    assert full["realism"] == ROBUSTNESS
    assert full["scenario"].randomization == FOLLOW_RANDOMIZATION
    zero = scaled_env_kwargs(ENV_ID, None, 0.0)
    assert zero["realism"] == Realism()  # the nominal plant: no perturbation, wind or noise
    assert zero["realism"].plant_draws == 0 and zero["realism"].wind_draws == 0
    assert zero["scenario"].randomization.start_jitter == 0 and zero["scenario"].randomization.target_jitter == 0
    half = scaled_env_kwargs(ENV_ID, None, 0.5)["realism"]
    assert half.mass_scale == pytest.approx((0.925, 1.075)) and half.wind_force == pytest.approx(0.5)


OBSTACLE_ID = "UAVPerception/FollowObstaclesRandom-v0"


def test_a_stage_obstacle_count_draws_that_many_obstacles_in_the_ids_slots():
    """``obstacle_counts`` replaces the randomization's obstacle count of the stage's training layouts: every
    world of a (4, 4) stage holds four obstacles from its first episode on and after autoresets, a (1, 1) stage
    one, in the id's four observation slots (the same observation shape); the rest of the draw is the id's."""
    crowded = scaled_env_kwargs(OBSTACLE_ID, None, 1.0, (4, 4))
    assert crowded["scenario"].randomization.obstacle_count == (4, 4) and crowded["max_obstacles"] == 4
    assert crowded["scenario"].randomization.obstacle_speed == scaled_env_kwargs(
        OBSTACLE_ID, None, 1.0)["scenario"].randomization.obstacle_speed
    shapes = set()
    for counts, kwargs in (((4, 4), crowded), ((1, 1), scaled_env_kwargs(OBSTACLE_ID, None, 1.0, (1, 1))),
                           ((1, 4), {})):
        env = gym.make_vec(OBSTACLE_ID, num_envs=32, vectorization_mode="vector_entry_point",
                           max_episode_steps=20, **kwargs)
        obs, info = env.reset(seed=5)
        seen = [info["obstacle_mask"].sum(axis=1)]
        for _ in range(25):  # past one truncation: the autoreset's draws too
            obs, _, _, _, info = env.step(np.tile(env.unwrapped.single_action_space.sample() * 0, (32, 1)))
            seen.append(info["obstacle_mask"].sum(axis=1))
        env.close()
        shapes.add(obs.shape)
        seen = np.concatenate(seen)
        assert seen.min() == counts[0] and seen.max() == counts[1], counts
    assert len(shapes) == 1


def test_a_stage_obstacle_count_is_refused_beyond_the_slots_or_on_a_fixed_layout():
    with pytest.raises(ConfigError, match=r"0 <= low <= high <= 4, the observation's obstacle slots"):
        scaled_env_kwargs(OBSTACLE_ID, None, 1.0, (2, 5))
    with pytest.raises(ConfigError, match="needs a randomized id"):
        scaled_env_kwargs("UAVPerception/FollowObstacles-v0", None, 1.0, (1, 2))
    assert scaled_env_kwargs(OBSTACLE_ID, {"max_obstacles": 6}, 1.0, (5, 6))["max_obstacles"] == 6


def test_survival_reward_values():
    cur = CurriculumConfig(alive_bonus=2.0, scale=0.5, termination_penalty=7.0)
    task = np.array([-1.0, 0.0, -30.0, -1.0])
    n = np.array([0.0, 2.0, 0.0, 1.0])
    terminated = np.array([False, False, False, True])
    r = survival_reward(task, n, terminated, 0.25, cur)
    np.testing.assert_allclose(r, [2 * np.exp(-2.0), 2 * np.exp(-1.0), 2 * np.exp(-60.0), -7.0])
    assert np.all(r[:3] > 0)  # however bad the step, surviving it pays


def test_wrapper_reward_from_the_env_terms_across_crashes_and_autoresets():
    n = 4
    base = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
    cur = CurriculumConfig.flat(0.3)
    env = VectorSurvivalReward(base, cur, 0.3)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    previous_done = np.zeros(n, dtype=bool)
    seen_termination = seen_reset = False
    for _ in range(150):
        _, r, terminated, truncated, info = env.step(rng.uniform(-1, 1, (n, 4)).astype(np.float32))
        terms = info["reward_terms"]
        task = info["env_reward"] - terms["alive"] - terms["termination"]
        count = violation_count(info["constraint_violations"])
        expected = np.where(terminated, -cur.termination_penalty, np.exp(task - 0.3 * count))
        expected[previous_done] = 0.0  # the autoreset step: no transition
        np.testing.assert_allclose(r, expected)
        assert np.all(r[~terminated & ~previous_done] > 0)
        seen_termination |= bool(terminated.any())
        seen_reset |= bool(previous_done.any())
        previous_done = terminated | truncated
    assert seen_termination and seen_reset


@pytest.mark.parametrize("per_stage", [False, True])
def test_excess_price_is_the_relative_excess_of_the_true_state_outside_the_exponential(per_stage):
    """The excess priced outside the exponential equals max(0, |omega|_inf / omega_max - 1) + max(0, |v| / v_max - 1)
    of the worlds' true states, is 0 within the bounds, and is > 0 wherever the benchmark counts a violation; the
    proximity price k is the run's or the stage's (``proximity_prices``); the yaw-rate price y adds
    y |omega_z| / omega_bound of the true state."""
    n, c, k, y = 8, 3.0, 0.7, 0.4
    base = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
    if per_stage:
        cur = CurriculumConfig.flat(0.3, excess_penalties=(c,), proximity_prices=(k,), yaw_rate_prices=(y,))
        env = VectorSurvivalReward(base, cur, 0.3, cur.excess_penalty(0), cur.proximity_price_at(0),
                                   cur.yaw_rate_price(0))
    else:
        y = 0.0
        cur = CurriculumConfig.flat(0.3, excess_penalties=(c,), proximity_price=k)
        env = VectorSurvivalReward(base, cur, 0.3, cur.excess_penalty(0))
    assert env.proximity_price == k
    env.reset(seed=11)
    platform, world = base.platform, base._world
    rng = np.random.default_rng(2)
    previous_done = np.zeros(n, dtype=bool)
    violating_steps = 0
    for _ in range(60):  # full-scale random rotor commands spin the vehicles past the body-rate bound
        _, r, terminated, truncated, info = env.step(rng.uniform(-1, 1, (n, 4)).astype(np.float32))
        x = world.state
        rate = np.abs(x[:, 10:13]).max(axis=1)
        speed = np.linalg.norm(x[:, 7:10], axis=1)
        excess = np.maximum(rate / platform.max_body_rate - 1, 0) + np.maximum(speed / platform.max_speed - 1, 0)
        live = ~previous_done & ~terminated
        terms = info["reward_terms"]
        task = info["env_reward"] - terms["alive"] - terms["termination"]
        count = violation_count(info["constraint_violations"])
        outside = c * excess - k * terms["obstacle_proximity"] + y * np.abs(x[:, 12]) / platform.max_body_rate
        np.testing.assert_allclose(r[live], (np.exp(task - 0.3 * count) - outside)[live], rtol=1e-12)
        np.testing.assert_allclose(info["violation_penalty"][live], (0.3 * count + outside)[live], rtol=1e-12)
        counted = info["constraint_violations"]["body_rate"] & live
        assert np.all(excess[counted] > VIOLATION_TOLERANCE * 0.99)
        violating_steps += int(counted.sum())
        previous_done = terminated | truncated
    assert violating_steps > 0
    metrics = np.zeros_like(world.metrics[:, :2])
    metrics[K.M_BODY_RATE] = [0.5, 2.0]
    metrics[K.M_SPEED] = [platform.max_speed, 1.5 * platform.max_speed]
    np.testing.assert_allclose(bound_excess(metrics, platform), [0.0, 2.0 / platform.max_body_rate - 1 + 0.5])


def test_clearance_shortfall_values_on_constructed_distances():
    """0 beyond (1 + m) d_min, 1 per body at d_min, +1 per m d_min of depth; summed over the target and the
    obstacles; an empty slot (inf) costs nothing; each world its own d_min."""
    d_min = np.array([1.0, 1.0, 1.0, 0.5, 1.0])
    target = np.array([1.5, 1.0, 2.0, 0.5, 0.9])
    obstacles = np.array([[np.inf, 1.25], [1.3, 0.95], [0.75, np.inf], [0.6, 0.4], [1.125, np.inf]])
    s = clearance_shortfall(target, obstacles, d_min, 0.25)
    # world 0: target and obstacle at or beyond 1.25 d_min; world 1: target at d_min (1), obstacle 0.05 inside
    # (1 + 0.05 / 0.25 = 1.2); world 2: obstacle 0.25 inside (2); world 3 (d_min 0.5, edge 0.625): target at
    # d_min (1), 0.025 short of the edge (0.2), 0.1 inside (1.8); world 4: 0.1 inside (1.4), half the margin (0.5)
    np.testing.assert_allclose(s, [0.0, 2.2, 2.0, 3.0, 1.9])
    np.testing.assert_allclose(clearance_shortfall(target[:1], obstacles[:1, :1], d_min[:1], 0.5), [0.0])
    np.testing.assert_allclose(clearance_shortfall(np.array([1.25]), np.zeros((1, 0)), np.ones(1), 0.5), [0.5])


def test_clearance_price_enters_outside_the_exponential(monkeypatch):
    """In the wrapper the clearance price q adds q clearance_shortfall(info distances, the worlds' d_min, m) to the
    cost outside the exponential, on FollowObstaclesRandom-v0 worlds whose vehicles start 0.8-1.5 d_min from the
    target (moved there in their true states after the reset)."""
    env_id, n, q, margin = "UAVPerception/FollowObstaclesRandom-v0", 8, 1.5, 0.5
    base = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    cur = CurriculumConfig.flat(0.3, clearance_prices=(q,), clearance_margin=margin)
    assert cur.clearance_price(0) == q and CurriculumConfig.flat(0.3).clearance_price(0) == 0.0
    env = VectorSurvivalReward(base, cur, 0.3, clearance_price=cur.clearance_price(0))
    env.reset(seed=7)
    world = base._world
    rel = world.layout.unpack(world.obs)["target_rel_position"].astype(np.float64)
    wanted = np.linspace(0.8, 1.5, n) * world.world[:, K.W_D_MIN]
    world.state[:, 0:3] += rel * (1 - wanted / np.linalg.norm(rel, axis=1))[:, None]
    previous_done = np.zeros(n, dtype=bool)
    priced_steps = 0
    for _ in range(40):
        _, r, terminated, truncated, info = env.step(np.zeros((n, 4), dtype=np.float32))
        d_min = world.world[:, K.W_D_MIN]
        d = np.column_stack([info["target_distance"], info["obstacle_distances"]])
        shortfall = np.sum(np.maximum((1 + margin) * d_min[:, None] - d, 0) / (margin * d_min[:, None]), axis=1)
        terms = info["reward_terms"]
        task = info["env_reward"] - terms["alive"] - terms["termination"]
        count = violation_count(info["constraint_violations"])
        live = ~previous_done & ~terminated
        np.testing.assert_allclose(r[live], (np.exp(task - 0.3 * count) - q * shortfall)[live], rtol=1e-12)
        priced_steps += int((shortfall[live] > 0).sum())
        previous_done = terminated | truncated
    assert priced_steps > 0


def test_termination_probability_values_on_constructed_distances():
    """0 outside d_min, p s_in / depth inside (s_in the summed depth over d_min of the target and the obstacles),
    capped at p; each world its own d_min; an empty slot (inf) counts nothing."""
    d_min = np.array([1.0, 1.0, 1.0, 0.5, 1.0])
    target = np.array([1.5, 1.0, 0.98, 0.45, 0.99])
    obstacles = np.array([[np.inf, 1.01], [0.95, np.inf], [0.97, np.inf], [0.6, np.inf], [0.99, 0.2]])
    # world 0: outside; world 1: the target at d_min (0), an obstacle 5 % inside (half of depth 0.1);
    # world 2: 2 % + 3 % inside; world 3 (d_min 0.5): the target 10 % inside; world 4: far inside (the cap)
    np.testing.assert_allclose(termination_probability(target, obstacles, d_min, 0.8, 0.1),
                               [0.0, 0.4, 0.4, 0.8, 0.8])
    np.testing.assert_allclose(termination_probability(target, obstacles, d_min, 1.0, 0.5), [0, 0.1, 0.1, 0.2, 1.0])
    assert termination_probability(np.array([0.5]), np.zeros((1, 0)), np.ones(1), 0.0, 0.1)[0] == 0.0


def test_termination_probability_is_reported_and_the_reward_is_its_expectation():
    """In the wrapper a stage's termination probability p adds info["termination_probability"] delta = p min(1,
    s_in / depth) from the info distances and the worlds' d_min (0 in an autoreset step), and a step that does not
    terminate pays (1 - delta) r - delta termination_penalty, r the reward the prices alone make, on
    FollowObstaclesRandom-v0 worlds whose vehicles start 0.8-1.1 d_min from the target."""
    env_id, n, q, p, depth = "UAVPerception/FollowObstaclesRandom-v0", 8, 1.5, 0.6, 0.1
    rewards, deltas, ends = {}, [], []
    for prob in (0.0, p):
        base = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
        cur = CurriculumConfig.flat(0.3, clearance_prices=(q,), clearance_margin=0.5, termination_probabilities=(prob,),
                                    termination_depth=depth)
        assert cur.termination_probability_at(0) == prob
        env = VectorSurvivalReward(base, cur, 0.3, clearance_price=q,
                                   termination_probability=cur.termination_probability_at(0))
        env.reset(seed=7)
        world = base._world
        rel = world.layout.unpack(world.obs)["target_rel_position"].astype(np.float64)
        wanted = np.linspace(0.8, 1.1, n) * world.world[:, K.W_D_MIN]
        world.state[:, 0:3] += rel * (1 - wanted / np.linalg.norm(rel, axis=1))[:, None]
        previous_done, inside, out = np.zeros(n, dtype=bool), 0, []
        for _ in range(30):
            _, r, terminated, truncated, info = env.step(np.zeros((n, 4), dtype=np.float32))
            out.append(r)
            if prob == 0.0:
                assert "termination_probability" not in info
            else:
                d_min = world.world[:, K.W_D_MIN]
                d = np.column_stack([info["target_distance"], info["obstacle_distances"]])
                s_in = np.sum(np.maximum(d_min[:, None] - d, 0) / d_min[:, None], axis=1)
                expected = np.where(previous_done, 0.0, p * np.minimum(s_in / depth, 1.0))
                np.testing.assert_allclose(info["termination_probability"], expected, rtol=1e-12)
                inside += int((expected > 0).sum())
                deltas.append(expected)
                ends.append(terminated)
            previous_done = terminated | truncated
        rewards[prob] = np.array(out)
        if prob > 0:
            assert inside > 0
    delta, ended = np.array(deltas), np.array(ends)
    expected = np.where(ended, rewards[0.0], (1 - delta) * rewards[0.0] - delta * cur.termination_penalty)
    np.testing.assert_allclose(rewards[p], expected, rtol=1e-12, atol=1e-12)
    assert np.any(delta > 0) and np.all(rewards[p][delta > 0] < rewards[0.0][delta > 0])


def test_fov_shortfall_values_on_constructed_metrics():
    """0 while both axes' residuals are more than mu d inside, 1 per axis at its edge, linear in g / d, summed over
    the two axes; each world its own target distance."""
    metrics = np.zeros((K.METRICS_SIZE, 5))
    metrics[K.M_TARGET_DIST] = [2.0, 2.0, 1.0, 4.0, 0.5]
    metrics[K.M_FOV_H] = [-2.0, 0.0, -0.25, 1.0, -0.1]
    metrics[K.M_FOV_V] = [-1.5, -1.0, 0.1, -1.0, -0.5]
    # world 0: g / d = -1 and -0.75, both deeper than mu = 0.5; world 1: h at its edge (1), v at -0.5 (0);
    # world 2: h at -0.25 (0.5), v 0.1 outside (1.2); world 3: h 0.25 outside (1.5), v at -0.25 (0.5);
    # world 4: h at -0.2 (0.6), v at -1 (0)
    np.testing.assert_allclose(fov_shortfall(metrics, 0.5), [0.0, 1.0, 1.7, 2.0, 0.6])
    np.testing.assert_allclose(fov_shortfall(metrics, 1.0)[:2], [0.25, 1.5])


def test_fov_price_enters_outside_the_exponential():
    """In the wrapper the FoV price u adds u fov_shortfall(the true state's metrics, mu) beside the clearance price,
    on FollowObstaclesRandom-v0 worlds, half of them turned away from the target after the reset (a yaw of pi in
    their true states); the shortfall is at least 1 on every out-of-view step (info["target_in_fov"] False) and at
    most 2 (1 per axis) on every step in view."""
    env_id, n, u, mu, q, margin = "UAVPerception/FollowObstaclesRandom-v0", 8, 0.7, 0.4, 1.5, 0.5
    base = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    cur = CurriculumConfig.flat(0.3, clearance_prices=(q,), clearance_margin=margin, fov_prices=(u,), fov_margin=mu)
    assert cur.fov_price(0) == u and CurriculumConfig.flat(0.3).fov_price(0) == 0.0
    env = VectorSurvivalReward(base, cur, 0.3, clearance_price=q, fov_price=cur.fov_price(0))
    env.reset(seed=11)
    world = base._world
    w, x, y, z = (world.state[: n // 2, 3 + i].copy() for i in range(4))
    world.state[: n // 2, 3:7] = np.column_stack([-z, -y, x, w])  # (0, 0, 0, 1) * q: a yaw of pi first
    previous_done = np.zeros(n, dtype=bool)
    seen = {True: 0, False: 0}
    for _ in range(30):
        _, r, terminated, truncated, info = env.step(np.zeros((n, 4), dtype=np.float32))
        m = world.metrics
        d_min = world.world[:, K.W_D_MIN]
        d = np.column_stack([info["target_distance"], info["obstacle_distances"]])
        shortfall = np.sum(np.maximum((1 + margin) * d_min[:, None] - d, 0) / (margin * d_min[:, None]), axis=1)
        fov = np.array([sum(max(0.0, m[row, b] / info["target_distance"][b] + mu) / mu
                            for row in (K.M_FOV_H, K.M_FOV_V)) for b in range(n)])
        terms = info["reward_terms"]
        task = info["env_reward"] - terms["alive"] - terms["termination"]
        count = violation_count(info["constraint_violations"])
        live = ~previous_done & ~terminated
        np.testing.assert_allclose(r[live], (np.exp(task - 0.3 * count) - q * shortfall - u * fov)[live],
                                   rtol=1e-12)
        np.testing.assert_allclose(info["violation_penalty"][live], (0.3 * count + q * shortfall + u * fov)[live],
                                   rtol=1e-12)
        in_view = info["target_in_fov"]
        assert np.all(fov[live & ~in_view] >= 1.0) and np.all(fov[live & in_view] <= 2.0)
        for flag in (True, False):
            seen[flag] += int((live & (in_view == flag)).sum())
        previous_done = terminated | truncated
    assert seen[True] > 0 and seen[False] > 0


def test_without_survival_the_reward_is_the_env_minus_the_penalty():
    base = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    env = VectorSurvivalReward(base, CurriculumConfig.flat(0.4, survival=False), 0.4)
    env.reset(seed=3)
    _, r, _, _, info = env.step(np.ones((2, 4), dtype=np.float32))
    np.testing.assert_allclose(r, info["env_reward"] - 0.4 * violation_count(info["constraint_violations"]))


def _record_training_envs(monkeypatch, describe) -> list:
    """Patch the lean loop's env builder to append ``(stage, *describe(env))`` for every training env it builds."""
    built: list[tuple] = []
    original = lean_ppo.make_lean_vec_env

    def recording(cfg, num_envs, *, evaluation=False, curriculum=None, stage=0):
        env = original(cfg, num_envs, evaluation=evaluation, curriculum=curriculum, stage=stage)
        if not evaluation:
            built.append((stage, *describe(env)))
        return env

    monkeypatch.setattr(lean_ppo, "make_lean_vec_env", recording)
    return built


def test_training_rebuilds_the_env_at_each_stage_first_step(tmp_path, monkeypatch):
    built = _record_training_envs(monkeypatch, lambda env: (env.penalty, env.unwrapped.realism.wind_force))
    worlds, steps = 4, 8
    per_update = worlds * steps
    cfg = default_config("lean_ppo", ENV_ID, total_timesteps=5 * per_update, seed=3, eval_freq=0,
                         out=str(tmp_path / "run"), env__n_envs=worlds, lean_ppo__num_steps=steps,
                         lean_ppo__num_minibatches=1, lean_ppo__update_epochs=1, progress_bar=False)
    cur = CurriculumConfig(stage_steps=(0, 2 * per_update, 3 * per_update), difficulties=(0.0, 0.5, 1.0),
                           penalties=(0.1, 0.2, 0.3))
    result = lean_ppo.train_lean_ppo(cfg, curriculum=cur)
    assert result.timesteps == 5 * per_update
    assert built == [(0, 0.1, 0.0), (1, 0.2, 0.5 * ROBUSTNESS.wind_force), (2, 0.3, ROBUSTNESS.wind_force)]
    assert CurriculumConfig.load(tmp_path / "run" / "curriculum.json") == cur
    assert json.loads((tmp_path / "run" / "curriculum.json").read_text())["stage_steps"] == [0, 64, 96]


def test_later_stages_carry_the_excess_proximity_yaw_rate_and_fov_prices(tmp_path, monkeypatch):
    """One run from scratch: the training env of each stage is priced with that stage's excess price c, proximity
    price k (``proximity_prices``), yaw-rate price y (``yaw_rate_prices``) and FoV price u (``fov_prices``), 0 until
    the stage that switches them on."""
    built = _record_training_envs(monkeypatch, lambda env: (env.excess_penalty, env.proximity_price,
                                                            env.yaw_rate_price, env.fov_price,
                                                            env.termination_probability))
    worlds, steps = 4, 8
    per_update = worlds * steps
    cfg = default_config("lean_ppo", ENV_ID, total_timesteps=4 * per_update, seed=3, eval_freq=0,
                         out=str(tmp_path / "run"), env__n_envs=worlds, lean_ppo__num_steps=steps,
                         lean_ppo__num_minibatches=1, lean_ppo__update_epochs=1, progress_bar=False)
    cur = CurriculumConfig(stage_steps=(0, per_update, 2 * per_update), difficulties=(0.0, 1.0, 1.0),
                           penalties=(0.1, 0.5, 0.5), excess_penalties=(0.0, 2.0, 4.0),
                           proximity_prices=(0.0, 0.0, 1.0), yaw_rate_prices=(0.0, 0.5, 0.5),
                           fov_prices=(0.0, 0.0, 0.8), termination_probabilities=(0.0, 0.5, 1.0))
    lean_ppo.train_lean_ppo(cfg, curriculum=cur)
    assert built == [(0, 0.0, 0.0, 0.0, 0.0, 0.0), (1, 2.0, 0.0, 0.5, 0.0, 0.5), (2, 4.0, 1.0, 0.5, 0.8, 1.0)]
    assert [cur.proximity_price_at(i) for i in range(3)] == [0.0, 0.0, 1.0]
    assert CurriculumConfig.flat(0.5, proximity_price=0.3).proximity_price_at(0) == 0.3
    assert CurriculumConfig.load(tmp_path / "run" / "curriculum.json") == cur


def test_training_stages_draw_their_obstacle_counts(tmp_path, monkeypatch):
    """A run whose stages set ``obstacle_counts`` trains each stage on layouts with that many obstacles; the
    saved ``curriculum.json`` reads back equal."""
    built = _record_training_envs(monkeypatch, lambda env: (env.unwrapped.scenario.randomization.obstacle_count,
                                                            env.unwrapped.observation_layout.max_obstacles))
    worlds, steps = 4, 8
    per_update = worlds * steps
    cfg = default_config("lean_ppo", OBSTACLE_ID, total_timesteps=2 * per_update, seed=3, eval_freq=0,
                         out=str(tmp_path / "run"), env__n_envs=worlds, lean_ppo__num_steps=steps,
                         lean_ppo__num_minibatches=1, lean_ppo__update_epochs=1, progress_bar=False)
    cur = CurriculumConfig(stage_steps=(0, per_update), difficulties=(1.0, 1.0), penalties=(0.5, 0.5),
                           obstacle_counts=((4, 4), (1, 2)))
    lean_ppo.train_lean_ppo(cfg, curriculum=cur)
    assert built == [(0, (4, 4), 4), (1, (1, 2), 4)]
    assert CurriculumConfig.load(tmp_path / "run" / "curriculum.json") == cur


@pytest.mark.parametrize("kwargs, match", [
    ({"stage_steps": (0, 10), "difficulties": (0.0,), "penalties": (0.1,)}, "same length"),
    ({"stage_steps": (5,), "difficulties": (0.0,), "penalties": (0.1,)}, "start at 0"),
    ({"stage_steps": (0, 10), "difficulties": (0.0, 1.5), "penalties": (0.1, 0.1)}, r"\[0, 1\]"),
    ({"penalties": (0.1, -1.0, 0.5, 0.5)}, "penalties"),
    ({"scale": 0.0}, "scale"),
    ({"termination_penalty": -1.0}, "termination_penalty"),
    ({"excess_penalties": (1.0, 2.0)}, "excess_penalties needs one entry per stage"),
    ({"excess_penalties": (1.0, 1.0, -2.0, 1.0)}, "excess_penalties must be finite"),
    ({"proximity_prices": (1.0,)}, "proximity_prices needs one entry per stage"),
    ({"proximity_prices": (0.0, 0.0, float("nan"), 1.0)}, "proximity_prices must be finite"),
    ({"proximity_prices": (0.0, 0.0, -1.0, 1.0)}, "proximity_prices must be finite"),
    ({"proximity_prices": (0.0, 0.0, 1.0, 1.0), "proximity_price": 1.0}, "not both"),
    ({"yaw_rate_prices": (0.5,)}, "yaw_rate_prices needs one entry per stage"),
    ({"yaw_rate_prices": (0.0, 0.5, float("inf"), 0.5)}, "yaw_rate_prices must be finite"),
    ({"clearance_prices": (1.0,)}, "clearance_prices needs one entry per stage"),
    ({"clearance_prices": (0.0, 0.0, -2.0, 1.0)}, "clearance_prices must be finite"),
    ({"fov_prices": (1.0, 1.0)}, "fov_prices needs one entry per stage"),
    ({"fov_prices": (0.0, 0.0, -0.5, 1.0)}, "fov_prices must be finite"),
    ({"fov_prices": (0.0, float("nan"), 0.0, 1.0)}, "fov_prices must be finite"),
    ({"fov_margin": 0.0}, "fov_margin"),
    ({"fov_margin": float("inf")}, "fov_margin"),
    ({"clearance_margin": 0.0}, "clearance_margin"),
    ({"clearance_margin": float("nan")}, "clearance_margin"),
    ({"termination_probabilities": (0.5,)}, "termination_probabilities needs one entry per stage"),
    ({"termination_probabilities": (0.0, 0.0, 0.5, 1.5)}, r"termination_probabilities must lie in \[0, 1\]"),
    ({"termination_probabilities": (0.0, 0.0, -0.1, 1.0)}, "termination_probabilities must be finite"),
    ({"termination_depth": 0.0}, "termination_depth"),
    ({"obstacle_counts": ((4, 4),)}, "obstacle_counts needs one"),
    ({"obstacle_counts": ((0, 1), (0, 1), (3, 2), (4, 4))}, r"obstacle_counts: each entry .*\(3, 2\)"),
    ({"obstacle_counts": ((0, 1), (0, 1), (-1, 2), (4, 4))}, "0 <= low <= high"),
    ({"obstacle_counts": ((0, 1), (0, 1), (1.0, 2), (4, 4))}, "pair of integers"),
    ({"obstacle_counts": ((0, 1), (0, 1), (1, 2, 3), (4, 4))}, "pair of integers"),
    ({"actor_delay": -1}, "actor_delay"),
    ({"actor_delay": 2.5}, "actor_delay"),
])
def test_bad_curriculum_names_the_field(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        CurriculumConfig(**kwargs)


def test_cli_trains_through_a_curriculum(tmp_path):
    run = tmp_path / "cli"
    spec = '{"stage_steps": [0, 256], "difficulties": [0.0, 1.0], "penalties": [0.1, 0.5], "scale": 4.0}'
    assert cli_main(["train", "--algo", "lean_ppo", "--env", ENV_ID, "--timesteps", "512", "--n-envs", "32",
                     "--eval-freq", "0", "--max-episode-steps", "30", "--no-progress", "--set", "lean_ppo.num_steps=8",
                     "--curriculum", spec, "--out", str(run)]) == 0
    assert CurriculumConfig.load(run / "curriculum.json") == CurriculumConfig(
        stage_steps=(0, 256), difficulties=(0.0, 1.0), penalties=(0.1, 0.5), scale=4.0)
    assert (run / "final_model.zip").is_file()


@pytest.mark.parametrize(("argv", "match"), [
    (["--algo", "lean_ppo", "--curriculum", "[1, 2]"], "JSON object of CurriculumConfig"),
    (["--algo", "lean_ppo", "--curriculum", '{"stages": 3}'], "--curriculum: .*stages"),
    (["--algo", "ppo", "--max-seconds", "10"], "need --algo lean_ppo"),
])
def test_cli_rejects_a_bad_curriculum(tmp_path, capsys, argv, match):
    with pytest.raises(SystemExit):
        cli_main(["train", "--env", ENV_ID, "--timesteps", "8192", "--n-envs", "8", "--no-progress",
                  "--out", str(tmp_path / "bad"), *argv])
    assert re.search(match, capsys.readouterr().err)
    assert not (tmp_path / "bad" / "final_model.zip").exists()
