"""Env steps per second: the single env through ``gym.make``, the vector env, and Pendulum-v1;
then every registered id at 4096 worlds, with ideal and camera sensing, as a ratio to the nominal
``FollowObstacles-v0`` measured in the same run (target: >= 0.6 on every row).

Usage::

    python bench/env_speed.py                      # default sizes, ~2 s per measurement
    python bench/env_speed.py --seconds 5 --num-envs 1 64 1024 4096
    python bench/env_speed.py --ids-only           # only the table of every id at 4096 worlds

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
RATIO_TARGET = 0.6  # every id, either sensing, against the nominal ENV_ID at 4096 worlds
SENSING_MODES = ("ideal", "camera")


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


def time_vector(num_envs: int, action: np.ndarray, seconds: float, env_id: str = ENV_ID, **kwargs) -> float:
    """Env steps per second of the batched vector env with ``num_envs`` worlds (autoresets included)."""
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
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


def time_kernel_serial(num_worlds: int = 4096, repeats: int = 20, env_id: str = ENV_ID, **kwargs) -> float:
    """Serial kernel cost [us per world-step], best of ``repeats`` (a steadier signal than wall-clock rates;
    no autoresets: it isolates the compiled step, noise and sensing included, from the Python resets)."""

    env = gym.make_vec(env_id, num_envs=num_worlds, vectorization_mode="vector_entry_point", **kwargs)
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


def time_reset_world(env_id: str = ENV_ID, num_worlds: int = 64, resets: int = 640, group: int = 8,
                     **kwargs) -> float:
    """Cost of one world's autoreset [ms], best of 3 rounds of ``resets``: ``WorldBatch.reset_worlds`` (the draws,
    the episode's objects and rows) on ``group`` worlds at a time, as an autoreset of the vector env draws the
    worlds that ended in one step (about 5-8 per step at 4096 worlds on the randomized ids)."""
    env = gym.make_vec(env_id, num_envs=num_worlds, vectorization_mode="vector_entry_point", **kwargs)
    world, rngs = env.unwrapped._world, env.unwrapped._rngs
    env.reset(seed=0)
    groups = [np.arange(lo, lo + group) % num_worlds for lo in range(0, resets, group)]
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        for worlds in groups:
            world.reset_worlds(worlds, [rngs[b] for b in worlds])
        best = min(best, (time.perf_counter() - start) / (len(groups) * group))
    env.close()
    return best * 1e3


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


def run_ids(seconds: float, num_envs: int = 4096) -> list[tuple[str, str, float, float, float]]:
    """(id, sensing, steps/s, serial kernel us per world-step, reset ms per world) of every registered id at
    ``num_envs`` worlds; the nominal ``ENV_ID`` with ideal sensing is measured first and again last (the
    ratios' baseline is their mean)."""
    action = hover_action(gym.make(ENV_ID).unwrapped.platform)

    def row(env_id: str, sensing: str) -> tuple[str, str, float, float, float]:
        return (env_id, sensing, time_vector(num_envs, action, seconds, env_id, sensing=sensing),
                time_kernel_serial(num_envs, env_id=env_id, sensing=sensing),
                time_reset_world(env_id, sensing=sensing))

    rows = [row(ENV_ID, "ideal")]
    for env_id in sorted(uav_perception_env.ENV_IDS):
        for sensing in SENSING_MODES:
            rows.append(row(env_id, sensing))
    rows.append(row(ENV_ID, "ideal"))
    return rows


def ids_table(rows: list[tuple[str, str, float, float, float]], num_envs: int = 4096) -> str:
    """Every id's rate and kernel cost as ratios to the nominal ``ENV_ID`` (the kernel ratio is the
    nominal kernel time over the id's: > 1 is faster)."""
    baseline = 0.5 * (rows[0][2] + rows[-1][2])
    kernel = 0.5 * (rows[0][3] + rows[-1][3])
    lines = [f"nominal {ENV_ID} at {num_envs} worlds: {baseline:,.0f} steps/s, serial kernel {kernel:.3f} us per "
             f"world-step (mean of the first and last measurement: {rows[0][2]:,.0f} and {rows[-1][2]:,.0f} "
             "steps/s)", "",
             f"| id | sensing | steps/s at {num_envs} | ratio | kernel us/world-step | kernel ratio | reset ms/world |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for env_id, sensing, rate, kernel_us, reset_ms in rows[1:-1]:
        lines.append(f"| {env_id} | {sensing} | {rate:,.0f} | {rate / baseline:.2f} | {kernel_us:.3f} | "
                     f"{kernel / kernel_us:.2f} | {reset_ms:.3f} |")
    return "\n".join(lines)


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
    parser.add_argument("--ids-only", action="store_true", help="only the table of every id at 4096 worlds")
    args = parser.parse_args(argv)
    id_rows = run_ids(args.seconds)
    print(ids_table(id_rows))
    worst = min(r[2] for r in id_rows[1:-1]) / (0.5 * (id_rows[0][2] + id_rows[-1][2]))
    print(f"\nworst ratio {worst:.2f} (target {RATIO_TARGET}: {'met' if worst >= RATIO_TARGET else 'missed'})\n")
    if args.ids_only:
        return id_rows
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
