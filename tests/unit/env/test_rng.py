"""The kernels' random stream (``rng``): splitmix64 and the ziggurat normals, bit for bit against a plain Python
transcription of the two algorithms, in both forms the kernels use (the state in the array, ``gaussian``, and
in a register over a loop, ``gaussian_next``); the observation noise drawn from it entry by entry; and the
stream's seed drawn from a world's generator."""

from __future__ import annotations

import math

import gymnasium as gym
import numba
import numpy as np
import pytest
from envtest_utils import hover_action

from uav_perception_env.rng import (
    ZIGGURAT_F,
    ZIGGURAT_K,
    ZIGGURAT_R,
    ZIGGURAT_W,
    bitgen_addresses,
    bitgen_double,
    bitgen_integer,
    gaussian,
    gaussian_next,
    seed_state,
    seed_states,
    uniform,
)
from uav_perception_env.sensing import S_NOISE

_M64 = (1 << 64) - 1


class _Reference:
    """splitmix64 (Steele, Lea, Flood 2014) and Marsaglia and Tsang's ziggurat (2000) on Python ints."""

    def __init__(self, state: int) -> None:
        self.state, self.tails, self.wedges = state, 0, 0

    def bits(self) -> int:
        self.state = (self.state + 0x9E3779B97F4A7C15) & _M64
        z = ((self.state ^ (self.state >> 30)) * 0xBF58476D1CE4E5B9) & _M64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
        return z ^ (z >> 31)

    def uniform(self) -> float:
        return (self.bits() >> 11) * 2.0**-53

    def normal(self) -> float:
        z = self.bits()
        iz, hz = z & 127, (z >> 32) - 2**31
        while abs(hz) >= ZIGGURAT_K[iz]:
            x = hz * ZIGGURAT_W[iz]
            if iz == 0:
                self.tails += 1
                while True:
                    x = -math.log(1.0 - self.uniform()) / ZIGGURAT_R
                    y = -math.log(1.0 - self.uniform())
                    if y + y >= x * x:
                        return ZIGGURAT_R + x if hz > 0 else -ZIGGURAT_R - x
            self.wedges += 1
            if ZIGGURAT_F[iz] + self.uniform() * (ZIGGURAT_F[iz - 1] - ZIGGURAT_F[iz]) < math.exp(-0.5 * x * x):
                return x
            z = self.bits()
            iz, hz = z & 127, (z >> 32) - 2**31
        return hz * ZIGGURAT_W[iz]


@numba.njit  # no fastmath: every operation rounds as the Python reference's
def _draws_in_array(state, out, uniforms):
    for i in range(out.shape[0]):
        out[i] = gaussian(state, 0)
        uniforms[i] = uniform(state, 0)


@numba.njit
def _draws_in_register(state, out):
    s = state[0]
    for i in range(out.shape[0]):
        out[i], s = gaussian_next(s)
    state[0] = s


@pytest.mark.parametrize("seed", [1, 0xDEADBEEF, _M64])
def test_normal_draws_equal_the_reference_bit_for_bit(seed):
    n = 60_000
    ref = _Reference(seed)
    expected_normals, expected_uniforms = [], []
    for _ in range(n):
        expected_normals.append(ref.normal())
        expected_uniforms.append(ref.uniform())
    assert ref.tails > 0 and ref.wedges > 100  # both rejection paths were taken
    state = np.array([seed], dtype=np.uint64)
    normals, uniforms = np.empty(n), np.empty(n)
    _draws_in_array(state, normals, uniforms)
    np.testing.assert_array_equal(normals, expected_normals)
    np.testing.assert_array_equal(uniforms, expected_uniforms)
    assert int(state[0]) == ref.state

    ref = _Reference(seed)
    expected = [ref.normal() for _ in range(n)]
    state = np.array([seed], dtype=np.uint64)
    _draws_in_register(state, normals)
    np.testing.assert_array_equal(normals, expected)
    assert int(state[0]) == ref.state  # the state after the loop, stored once


@pytest.mark.parametrize("env_id", ["UAVPerception/FollowObstaclesRandom-v0", "UAVPerception/TrackTrajectoryRandom-v0"])
def test_observation_noise_is_one_draw_per_measured_entry_in_order(env_id):
    """The noise adds std_i n_i to every entry with a noise std, in entry order from the world's stream, and
    draws nothing for padding (absent obstacles, a missing reference): the noisy observation minus the
    noise-free one is the reference's draws times the stds, and the stream ends where the reference's does."""
    env = gym.make_vec(env_id, num_envs=24, vectorization_mode="vector_entry_point")
    try:
        world = env.unwrapped._world
        env.reset(seed=11)
        for _ in range(3):
            env.step(np.tile(hover_action(env.unwrapped.platform), (24, 1)))
        layout, everyone = world.layout, np.ones(24, dtype=bool)
        noisy = world.noise_std > 0
        world.sensor[S_NOISE] = 0.0
        world.observe(everyone)
        clean = world.obs.astype(np.float64)
        world.sensor[S_NOISE] = 1.0
        start = world.rng.copy()
        world.observe(everyone)
        sl = layout.slices
        counts = set()
        for b in range(24):
            measured = noisy.copy()
            mask = clean[b, sl["obstacle_mask"]] > 0.5
            for field in ("obstacle_rel_positions", "obstacle_velocities"):
                measured[sl[field]] &= np.repeat(mask, 3)
            if clean[b, sl["has_reference"]][0] < 0.5:
                measured[sl["reference_rel_positions"]] = False
            ref = _Reference(int(start[b]))
            expected = clean[b].copy()
            for i in np.flatnonzero(measured):
                expected[i] += world.noise_std[i] * ref.normal()
            np.testing.assert_allclose(world.obs[b], expected.astype(np.float32), rtol=2e-7, atol=1e-9)
            np.testing.assert_array_equal(world.obs[b, ~measured], clean[b, ~measured].astype(np.float32))
            assert int(world.rng[b]) == ref.state
            counts.add(int(measured.sum()))
        assert len(counts) > 1  # the draws skip padding: worlds with other obstacle counts draw other numbers
    finally:
        env.close()


def test_noise_plan_lists_the_noisy_entries_with_the_flag_that_gates_each():
    """``ObservationLayout.noise_plan``: the entries with a std, in order, each obstacle entry gated by its slot's
    mask, each reference entry by ``has_reference``, the others by nothing (-1)."""
    from uav_perception_env.observation import NOISE_FLAG, NOISE_INDEX, NOISE_STD, ObservationLayout

    layout = ObservationLayout(4, 3, (0.0, 0.25, 0.5), camera_sensing=True)
    std = layout.noise_std(0.01, 0.02)
    plan = layout.noise_plan(std)
    sl = layout.slices
    np.testing.assert_array_equal(plan[NOISE_INDEX], np.flatnonzero(std))
    np.testing.assert_array_equal(plan[NOISE_STD], std[std > 0])
    flags = dict(zip(plan[NOISE_INDEX].astype(int).tolist(), plan[NOISE_FLAG].astype(int).tolist(), strict=True))
    mask, has_ref = sl["obstacle_mask"].start, sl["has_reference"].start
    for field in ("obstacle_rel_positions", "obstacle_velocities"):
        start = sl[field].start
        assert [flags[start + j] for j in range(9)] == [mask + j // 3 for j in range(9)]
    assert {flags[i] for i in range(sl["reference_rel_positions"].start, sl["reference_rel_positions"].stop)} == {
        has_ref}
    for field in ("position", "velocity", "target_rel_position", "target_velocity"):
        assert {flags[i] for i in range(sl[field].start, sl[field].stop)} == {-1}
    assert layout.noise_plan(np.zeros(layout.size)).shape == (3, 0)


@pytest.mark.parametrize("bit_generator", [np.random.PCG64, np.random.MT19937, np.random.Philox])
def test_seed_state_is_the_generators_full_range_uint64_draw(bit_generator):
    """``seed_state`` (PCG64: its raw output) is ``integers(0, 2**64 - 1, uint64, endpoint=True)``, bit for bit,
    and leaves the generator where that call does, also after a draw that left half of a 64-bit output buffered."""
    fast, reference = (np.random.Generator(bit_generator(12345)) for _ in range(2))
    seeds, expected = [], []
    for i in range(200):
        if i % 3 == 0:  # a small bounded draw takes 32 bits and buffers the other 32
            assert fast.integers(0, 5) == reference.integers(0, 5)
        seeds.append(seed_state(fast))
        expected.append(reference.integers(0, np.iinfo(np.uint64).max, dtype=np.uint64, endpoint=True))
    np.testing.assert_array_equal(np.array(seeds, dtype=np.uint64), np.array(expected, dtype=np.uint64))
    assert max(int(s) for s in seeds) >= 2**63  # the high bit is drawn too
    np.testing.assert_equal(fast.bit_generator.state, reference.bit_generator.state)


@numba.njit
def _compiled_draws(bitgens, plan, low, high, out):
    """For each generator, the draws of ``plan`` one after the other: 0 a double, 1 an integer in [low, high]."""
    for w in range(bitgens.shape[0]):
        for i in range(plan.shape[0]):
            out[w, i] = bitgen_double(bitgens[w]) if plan[i] == 0 else bitgen_integer(bitgens[w], low, high)


@pytest.mark.parametrize("bit_generator", [np.random.PCG64, np.random.MT19937, np.random.Philox])
@pytest.mark.parametrize(("low", "high"), [(1, 4), (0, 2), (3, 3), (0, 2**31), (5, 2**32 - 3)])
def test_compiled_generator_calls_are_the_generators_draws(bit_generator, low, high):
    """``bitgen_double`` is ``random()`` and ``bitgen_integer`` is ``integers(low, high + 1)`` (rejections and the
    32-bit half a bounded draw leaves buffered included), bit for bit, each generator left where those calls leave
    it; ``seed_states`` is ``seed_state`` of each (after a buffered half too)."""
    plan = np.random.default_rng(0).integers(0, 2, 60)
    fast = [np.random.Generator(bit_generator(s)) for s in range(50)]
    reference = [np.random.Generator(bit_generator(s)) for s in range(50)]
    out = np.empty((50, plan.size))
    _compiled_draws(bitgen_addresses(fast), plan, low, high, out)
    expected = np.array([[rng.random() if p == 0 else rng.integers(low, high + 1) for p in plan] for rng in reference])
    np.testing.assert_array_equal(out, expected)
    for a, b in zip(fast, reference, strict=True):
        np.testing.assert_equal(a.bit_generator.state, b.bit_generator.state)
    for a, b in zip(fast, reference, strict=True):  # leave half a 64-bit output buffered where the plan did not
        assert a.integers(0, 5) == b.integers(0, 5)
    np.testing.assert_array_equal(seed_states(fast), np.array([seed_state(r) for r in reference], dtype=np.uint64))
    for a, b in zip(fast, reference, strict=True):
        np.testing.assert_equal(a.bit_generator.state, b.bit_generator.state)
