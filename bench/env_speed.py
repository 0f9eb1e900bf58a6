"""Env steps per second: the single env through ``gym.make``, the vector env, and Pendulum-v1.

Usage::

    python bench/env_speed.py                      # default sizes, ~2 s per measurement
    python bench/env_speed.py --seconds 5 --num-envs 1 64 1024 4096

Every env gets a constant action (the hover command for the UAV envs); episodes that end are
reset, as in training. The first call (numba compilation, first reset) is excluded. A vector
env's rate is ``num_envs * vector steps / s``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import uav_perception_env  # noqa: F401  (registers the ids)

ENV_ID = "UAVPerception/FollowObstacles-v0"
SINGLE_TARGET = 30_000.0  # steps/s
VECTOR_TARGET = 3_000_000.0  # steps/s at 4096 worlds


def hover_action(platform) -> np.ndarray:
    """Rate-mode action that holds every rotor at the hover rate."""
    omega = platform.hover_omega
    return (2.0 * (omega - platform.omega_min) / (platform.omega_max - platform.omega_min) - 1.0).astype(np.float32)


def time_single(env: gym.Env, action: np.ndarray, seconds: float) -> float:
    """Steps per second of one env (resets included when an episode ends)."""
    env.reset(seed=0)
    env.step(action)  # warm-up: compilation and first-call costs
    steps, start = 0, time.perf_counter()
    while True:
        for _ in range(200):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        steps += 200
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return steps / elapsed


def time_vector(num_envs: int, action: np.ndarray, seconds: float) -> float:
    """Env steps per second of the batched vector env with ``num_envs`` worlds."""
    env = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point")
    actions = np.tile(action, (num_envs, 1))
    env.reset(seed=0)
    env.step(actions)  # warm-up: compilation, thread pool start
    calls, start = 0, time.perf_counter()
    while True:
        env.step(actions)
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds and calls >= 5:
            env.close()
            return num_envs * calls / elapsed


def time_kernel_serial(num_worlds: int = 4096, repeats: int = 20) -> float:
    """Serial kernel cost [us per world-step], best of ``repeats`` (a steadier signal than wall-clock rates)."""

    env = gym.make_vec(ENV_ID, num_envs=num_worlds, vectorization_mode="vector_entry_point")
    w = env.unwrapped._world
    env.reset(seed=0)
    w.action[:] = hover_action(env.unwrapped.platform)
    w._step_shard(0, w.num_blocks)  # the whole batch in this thread; compilation
    state, step_index = w.state.copy(), w.step_index.copy()
    best = np.inf
    for _ in range(repeats):
        w.state[:], w.step_index[:] = state, step_index
        start = time.perf_counter()
        w._step_shard(0, w.num_blocks)
        best = min(best, time.perf_counter() - start)
    env.close()
    return best / num_worlds * 1e6


def run(num_envs: list[int], seconds: float) -> list[tuple[str, float]]:
    rows = []
    pendulum = gym.make("Pendulum-v1")
    rows.append(("Pendulum-v1, single (gym.make)", time_single(pendulum, np.zeros(1, np.float32), seconds)))
    pendulum.close()
    env = gym.make(ENV_ID)
    rows.append((f"{ENV_ID}, single (gym.make)", time_single(env, hover_action(env.unwrapped.platform), seconds)))
    action = hover_action(env.unwrapped.platform)
    env.close()
    for n in num_envs:
        rows.append((f"{ENV_ID}, vector, num_envs={n}", time_vector(n, action, seconds)))
    return rows


def markdown_table(rows: list[tuple[str, float]]) -> str:
    pendulum = rows[0][1]
    lines = ["| env | steps/s | ratio to Pendulum-v1 |", "|---|---:|---:|"]
    for name, rate in rows:
        lines.append(f"| {name} | {rate:,.0f} | {rate / pendulum:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> list[tuple[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="measuring time per row [s]")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 64, 1024, 4096],
                        help="vector env sizes to measure")
    args = parser.parse_args(argv)
    rows = run(args.num_envs, args.seconds)
    print(markdown_table(rows))
    single = rows[1][1]
    print(f"\nsingle env: {single:,.0f} steps/s (target {SINGLE_TARGET:,.0f}: "
          f"{'met' if single >= SINGLE_TARGET else 'missed'})")
    print(f"serial kernel at 4096 worlds: {time_kernel_serial():.3f} us per world-step")
    largest = rows[-1]
    if args.num_envs[-1] == 4096:
        print(f"vector env at 4096: {largest[1]:,.0f} steps/s (target {VECTOR_TARGET:,.0f}: "
              f"{'met' if largest[1] >= VECTOR_TARGET else 'missed'})")
    return rows


if __name__ == "__main__":
    main()
