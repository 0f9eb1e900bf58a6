"""The vector env draws its autoresets while the compiled step runs (``WorldBatch.step(during=...)``): the draws
write nothing of the batch (``draw_episodes``), and the episodes are those of drawing after the step, bit for bit,
with the batch stepped in several shards."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from envtest_utils import hover_action

from uav_perception_env.simulator import PARALLEL_MIN_WORLDS, WorldBatch

NUM_ENVS = PARALLEL_MIN_WORLDS + 40  # stepped in shards (one per thread)
ARRAYS = ("state", "step_index", "rng", "filt", "wind", "plant", "world", "path_t", "path_p", "path_v", "path_n",
          "lanes", "fext", "obs", "metrics", "max_steps")


def _draw_after_the_step(world: WorldBatch):
    """The order before: the whole step, then the draws."""
    def step(during=None):
        WorldBatch.step(world)
        return None if during is None else during()
    return step


def test_autoresets_drawn_during_the_step_equal_drawn_after_it():
    envs = [gym.make_vec("UAVPerception/FollowObstaclesRandom-v0", num_envs=NUM_ENVS,
                         vectorization_mode="vector_entry_point", sensing="camera") for _ in range(2)]
    try:
        envs[1].unwrapped._world.step = _draw_after_the_step(envs[1].unwrapped._world)
        outs = [env.reset(seed=4) for env in envs]
        hover = hover_action(envs[0].unwrapped.platform)
        rng = np.random.default_rng(0)
        resets = 0
        for _ in range(120):
            action = np.clip(hover + 0.6 * rng.standard_normal((NUM_ENVS, hover.size)), -1.0, 1.0)
            outs = [env.step(action) for env in envs]
            for a, b in zip(outs[0][:4], outs[1][:4], strict=True):
                np.testing.assert_array_equal(a, b)
            for key in ("target_estimate_error", "obstacle_distances", "termination_reason"):
                np.testing.assert_array_equal(outs[0][4][key], outs[1][4][key])
            if "plant" in outs[0][4]:
                resets += int(outs[0][4]["_plant"].sum())
                mass = [p.mass if p is not None else 0.0 for p in outs[0][4]["plant"]]
                assert mass == [p.mass if p is not None else 0.0 for p in outs[1][4]["plant"]]
        assert resets > 20  # the overlapped path was taken, many times
        for name in ARRAYS:
            np.testing.assert_array_equal(getattr(envs[0].unwrapped._world, name),
                                          getattr(envs[1].unwrapped._world, name))
    finally:
        for env in envs:
            env.close()


def test_drawing_episodes_writes_nothing_and_starting_them_is_a_reset():
    envs = [gym.make_vec("UAVPerception/TrackTrajectoryRandom-v0", num_envs=40, vectorization_mode="vector_entry_point",
                         sensing="camera") for _ in range(2)]
    try:
        for env in envs:
            env.reset(seed=9)
            for _ in range(3):
                env.step(np.tile(hover_action(env.unwrapped.platform), (40, 1)))
        (world, rngs), (reference, reference_rngs) = ((e.unwrapped._world, e.unwrapped._rngs) for e in envs)
        worlds = np.array([3, 17, 18, 39])
        draws = world.draw_episodes(worlds, [rngs[b] for b in worlds])
        for name in ARRAYS:
            np.testing.assert_array_equal(getattr(world, name), getattr(reference, name))
        world.start_episodes(draws)
        reference.reset_worlds(worlds, [reference_rngs[b] for b in worlds])
        for name in ARRAYS:
            np.testing.assert_array_equal(getattr(world, name), getattr(reference, name))
        assert world.episode_scenarios[17] is draws.scenarios[1] and world.episode_platforms[39] is draws.plants[3]
        assert [rngs[b].random() for b in worlds] == [reference_rngs[b].random() for b in worlds]
    finally:
        for env in envs:
            env.close()
