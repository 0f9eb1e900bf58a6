"""Env steps per second: the single env through ``gym.make``, the vector env, and Pendulum-v1;
then every registered id at 4096 worlds, with ideal and camera sensing, as a ratio to the nominal
``FollowObstacles-v0`` measured in the same run (target: >= 0.6 on every row).

Usage, from the repository root (``python -m`` imports this checkout's package; ``python bench/env_speed.py``
imports the installed one, which may be another checkout's: the output's first line names it)::

    python -m bench.env_speed                      # default sizes, ~2 s per measurement
    python -m bench.env_speed --seconds 5 --num-envs 1 64 1024 4096
    python -m bench.env_speed --ids-only           # only the table of every id at 4096 worlds
    python -m bench.env_speed --ids-only --repeats 5
    python -m bench.env_speed --kernels            # the serial kernel of every id, its parts and draws, ~1 min
    python -m bench.env_speed --ids-only --only FollowObstaclesRandom-v0:camera   # some rows of the table
    python -m bench.env_speed --overlap            # the step with and without the autoreset draws beside it

Every env gets a constant action (the hover command for the UAV envs); episodes that end are
reset, as in training. The first call (numba compilation, first reset) is excluded. A vector
env's rate is ``num_envs * vector steps / s``. The table of every id is measured in interleaved
rounds (:func:`run_ids`): each id's ratio is taken against the baseline measured just before and
just after it, and the table shows the median over the rounds and their range, so that a machine
whose speed drifts during the run moves both sides of a ratio alike.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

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
    rate, _ = time_vector_env(env, action, seconds)
    env.close()
    return rate


def time_vector_env(env: gym.vector.VectorEnv, action: np.ndarray, seconds: float) -> tuple[float, float]:
    """Env steps per second of a built vector env from ``reset(seed=0)`` (autoresets included), over wall-clock
    and over this process's CPU time (all threads): ``(wall rate, CPU rate)``. The CPU rate leaves out the time
    the process waited for a core, so on a machine shared with other jobs it moves less than the wall rate."""
    actions = np.tile(action, (env.num_envs, 1))
    env.reset(seed=0)
    env.step(actions)  # warm-up: compilation, thread pool start
    calls, start, cpu = 0, time.perf_counter(), time.process_time()
    while True:
        env.step(actions)
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds and calls >= 5:
            return env.num_envs * calls / elapsed, env.num_envs * calls / max(time.process_time() - cpu, 1e-9)


def time_kernel_serial(num_worlds: int = 4096, repeats: int = 20, env_id: str = ENV_ID, **kwargs) -> float:
    """Serial kernel cost [us per world-step], best of ``repeats`` (a steadier signal than wall-clock rates;
    no autoresets: it isolates the compiled step, noise and sensing included, from the Python resets)."""
    env = gym.make_vec(env_id, num_envs=num_worlds, vectorization_mode="vector_entry_point", **kwargs)
    cost = time_kernel_env(env, repeats)
    env.close()
    return cost


def time_kernel_env(env: gym.vector.VectorEnv, repeats: int = 20, reset: bool = True) -> float:
    """:func:`time_kernel_serial` of a built vector env: every world stepped in this thread from the state after
    ``reset(seed=0)`` (or, with ``reset=False``, the env's current state) and one step, that state (and the random
    streams, filters and gust phasors the step advances) restored before each of the ``repeats`` steps timed
    (:func:`kernel_costs`)."""
    w = env.unwrapped._world
    if reset:
        env.reset(seed=0)
    w.action[:] = hover_action(env.unwrapped.platform)
    w.active[:] = True
    w._step_shard(0, w.num_blocks)  # the whole batch in this thread; compilation
    return kernel_costs(w, {"all": ()}, rounds=repeats)["all"]


def snapshot(w, *extra: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Copies of the arrays a step of the world batch ``w`` advances (state, step index, streams, filters, gust
    phasors) and of ``extra``, as (array, copy) pairs: ``a[:] = copy`` for each restores them."""
    return [(a, a.copy()) for a in (w.state, w.step_index, w.rng, w.filt, w.wind, *extra)]


def kernel_costs(w, variants: dict[str, tuple], rounds: int = 20, repeats: int = 1, chunk: int = 128
                 ) -> dict[str, float]:
    """The serial kernel's cost [us per world-step] of the world batch ``w`` from its current state, for each
    variant: a tuple of (array, index) entries zeroed before stepping (a part switched off), ``()`` for none.

    Timed in thread CPU time (a descheduled thread's wait left out) on chunks of ``chunk`` worlds (a fraction
    of a millisecond, which a busy machine interrupts less often than a whole batch), each chunk the best of
    ``rounds`` x ``repeats`` steps from the same state (streams, filters and phasors restored), less the best
    of an empty call (the dispatch); the variants interleaved round by round; the sum over the chunks."""
    from uav_perception_env.lane_integrator import LANES

    saved = snapshot(w, w.sensor, w.plant)
    per = max(chunk // LANES, 1)
    chunks = [(lo, min(lo + per, w.num_blocks)) for lo in range(0, w.num_blocks, per)]
    best = {name: [np.inf] * len(chunks) for name in (*variants, "empty")}
    for _ in range(rounds):
        for name, zeroed in (*variants.items(), ("empty", ())):
            for _ in range(repeats):
                for a, copy in saved:
                    a[:] = copy
                for a, index in zeroed:
                    a[index] = 0.0
                for c, (lo, hi) in enumerate(chunks):
                    lo = hi if name == "empty" else lo
                    start = time.thread_time()
                    w._step_shard(lo, hi)
                    best[name][c] = min(best[name][c], time.thread_time() - start)
    for a, copy in saved:
        a[:] = copy
    return {name: sum(t - e for t, e in zip(best[name], best["empty"], strict=True)) / w.num_worlds * 1e6
            for name in variants}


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


@dataclass
class IdRow:
    """One id and sensing at 4096 worlds over the rounds of :func:`run_ids`: per round its rate [steps/s], its rate
    and CPU rate over the nominal baseline's measured just before and just after it, its serial kernel cost
    [us per world-step] and the baseline's kernel cost over it (> 1: slower than the baseline); then its reset
    cost [ms per world]."""

    env_id: str
    sensing: str
    rates: list[float] = field(default_factory=list)
    ratios: list[float] = field(default_factory=list)
    cpu_ratios: list[float] = field(default_factory=list)
    kernels: list[float] = field(default_factory=list)
    kernel_ratios: list[float] = field(default_factory=list)
    reset_ms: float = np.nan

    @property
    def ratio(self) -> float:
        """The median over the rounds of the rate over the adjacent baselines."""
        return float(np.median(self.ratios))


def run_ids(seconds: float, num_envs: int = 4096, repeats: int = 3, only: list[str] | None = None
            ) -> tuple[list[IdRow], list[float]]:
    """Every registered id with either sensing at ``num_envs`` worlds against the nominal ``ENV_ID`` (ideal
    sensing), interleaved: each round measures the baseline, an id, the baseline, the next id, ..., the
    baseline (the ids in an order rotated by one per round), every id and the baseline from ``reset(seed=0)``
    for ``seconds``, and gives each id the ratio of its rate to the mean of the two baseline measurements
    around it; :class:`IdRow` keeps every round's numbers, the table their medians. The baseline is itself a
    row (its ratio shows the bench's own spread). ``only``: the rows to measure, as ``"Id-v0:sensing"`` (the
    namespace may be left out), all of them if None. Returns the rows and the baseline's rates."""
    action = hover_action(gym.make(ENV_ID).unwrapped.platform)
    rows = [IdRow(env_id, sensing) for env_id in sorted(uav_perception_env.ENV_IDS) for sensing in SENSING_MODES]
    if only is not None:
        wanted = {name if "/" in name else f"UAVPerception/{name}" for name in only}
        unknown = wanted - {f"{r.env_id}:{r.sensing}" for r in rows}
        if unknown:
            raise SystemExit(f"--only: unknown rows {sorted(unknown)}; rows are ID:SENSING, e.g. "
                             f"FollowRandom-v0:camera, SENSING one of {SENSING_MODES}")
        rows = [r for r in rows if f"{r.env_id}:{r.sensing}" in wanted]
    envs_needed = {(r.env_id, r.sensing) for r in rows} | {(ENV_ID, "ideal")}
    envs = {key: gym.make_vec(key[0], num_envs=num_envs, vectorization_mode="vector_entry_point", sensing=key[1])
            for key in sorted(envs_needed)}
    base_env = envs[(ENV_ID, "ideal")]

    def measure(env) -> tuple[float, float, float]:
        rate, cpu_rate = time_vector_env(env, action, seconds)
        return rate, cpu_rate, time_kernel_env(env, reset=False)  # from where the rate's steps left the worlds

    baseline_rates = []
    for k in range(repeats):
        before = measure(base_env)
        baseline_rates.append(before[0])
        for row in rows[k % len(rows):] + rows[:k % len(rows)]:
            rate, cpu_rate, kernel = measure(envs[(row.env_id, row.sensing)])
            after = measure(base_env)
            baseline_rates.append(after[0])
            row.rates.append(rate)
            row.ratios.append(rate / (0.5 * (before[0] + after[0])))
            row.cpu_ratios.append(cpu_rate / (0.5 * (before[1] + after[1])))
            row.kernels.append(kernel)
            row.kernel_ratios.append(kernel / (0.5 * (before[2] + after[2])))
            before = after
    for env in envs.values():
        env.close()
    for row in rows:
        row.reset_ms = time_reset_world(row.env_id, sensing=row.sensing)
    return rows, baseline_rates


def ids_table(rows: list[IdRow], baseline_rates: list[float], num_envs: int = 4096) -> str:
    """The medians over the rounds of every id's rate, ratio (with its range over the rounds), CPU ratio and
    kernel cost (``kernel x``: the id's serial kernel time over the baseline's, > 1 is slower)."""
    rounds = len(rows[0].ratios)
    lines = [f"nominal {ENV_ID} (ideal sensing) at {num_envs} worlds: median {np.median(baseline_rates):,.0f} steps/s "
             f"over its {len(baseline_rates)} measurements ({min(baseline_rates):,.0f} to {max(baseline_rates):,.0f}); "
             f"{rounds} rounds, medians", "",
             f"| id | sensing | steps/s at {num_envs} | ratio | ratio range | CPU ratio | kernel us/world-step | "
             "kernel x | reset ms/world |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r.env_id} | {r.sensing} | {np.median(r.rates):,.0f} | {r.ratio:.2f} | "
                     f"{min(r.ratios):.2f}-{max(r.ratios):.2f} | {np.median(r.cpu_ratios):.2f} | "
                     f"{np.median(r.kernels):.3f} | {np.median(r.kernel_ratios):.2f} | {r.reset_ms:.3f} |")
    return "\n".join(lines)


def time_overlap(env_id: str = "UAVPerception/FollowObstaclesRandom-v0", num_worlds: int = 4096, resets: int = 9,
                 calls: int = 300) -> dict[str, tuple[float, float]]:
    """The vector env's step with its autoreset draws, in parts [ms]: the step alone (every world active), the
    draws of ``resets`` worlds alone (``WorldBatch.draw_episodes``, from generators seeded 0, 1, ... and drawn
    on), the step with the draws in its ``during`` (the vector env's path: drawn while the pool's threads step),
    and the draws then the step. Each the (median, min) over ``calls`` calls from the same state (restored
    before each), after 5 steps under the hover action from ``reset(seed=0)``; the variants interleaved call by
    call."""
    env = gym.make_vec(env_id, num_envs=num_worlds, vectorization_mode="vector_entry_point")
    w = env.unwrapped._world
    action = np.tile(hover_action(env.unwrapped.platform), (num_worlds, 1))
    env.reset(seed=0)
    for _ in range(5):
        env.step(action)
    w.action[:] = action
    w.active[:] = True
    saved = snapshot(w)
    worlds, rngs = np.arange(resets), [np.random.default_rng(i) for i in range(resets)]

    def draws():
        return w.draw_episodes(worlds, rngs)

    variants = {"step alone": w.step, "draws alone": draws, "step, draws in during": lambda: w.step(during=draws),
                "draws, then step": lambda: (draws(), w.step())}
    times = {name: [] for name in variants}
    for _ in range(calls):
        for name, call in variants.items():
            for a, copy in saved:
                a[:] = copy
            start = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - start)
    env.close()
    return {name: (1e3 * float(np.median(t)), 1e3 * min(t)) for name, t in times.items()}


def time_reset_parts(env_id: str = "UAVPerception/FollowObstaclesRandom-v0", num_worlds: int = 4096, resets: int = 9,
                     calls: int = 300) -> dict[str, float]:
    """Median cost [us] of each part of an autoreset of ``resets`` worlds, each part timed right after a step of
    ``num_worlds`` worlds (with the caches the step leaves, as the vector env runs it): the parts of
    ``WorldBatch.draw_episodes`` (the layout draw, its ``Scenario`` objects, the stream seeds, the plants, their
    wind, start states and integrator columns), then ``start_episodes``, ``observe`` and the info with and without
    the reset columns."""
    from uav_perception_env.info import batch_info
    from uav_perception_env.rng import seed_states
    from uav_perception_env.simulator import scaled_plant_columns

    env = gym.make_vec(env_id, num_envs=num_worlds, vectorization_mode="vector_entry_point")
    w = env.unwrapped._world
    env.reset(seed=0)
    w.action[:] = hover_action(env.unwrapped.platform)
    w.active[:] = True
    saved = snapshot(w)
    scenario, realism = w.scenario, w.realism
    n_plant, n_wind = realism.plant_draws, realism.wind_draws
    worlds, rngs = np.arange(resets), [np.random.default_rng(i) for i in range(resets)]
    mask = np.zeros(num_worlds, dtype=np.bool_)
    mask[:resets] = True
    layouts, draws = scenario.randomization.draw(scenario, rngs, n_plant + n_wind)
    scaled = realism.scaled_plants(w.platform, draws[:, :n_plant])
    parts = {
        "layout draw": lambda: scenario.randomization.draw(scenario, rngs, n_plant + n_wind),
        "Scenario objects": lambda: layouts.scenarios(scenario),
        "stream seeds": lambda: seed_states(rngs),
        "plants (Platform.scaled_batch)": lambda: realism.scaled_plants(w.platform, draws[:, :n_plant]),
        "wind": lambda: w._wind_rows(realism.winds(draws[:, n_plant:])),
        "start states": lambda: w._start_states(layouts.start, layouts.yaw, scaled.hover_gamma),
        "integrator columns": lambda: scaled_plant_columns(scaled),
        "draw_episodes, whole": lambda: w.draw_episodes(worlds, rngs),
        "start_episodes": lambda: w.start_episodes(drawn[0]),
        "observe": lambda: w.observe(mask),
        "info with reset columns": lambda: batch_info(w, mask),
        "info without": lambda: batch_info(w, None),
    }
    times = {name: [] for name in parts}
    drawn = [None]
    for _ in range(calls):
        for name, call in parts.items():
            for a, copy in saved:
                a[:] = copy
            drawn[0] = w.draw_episodes(worlds, rngs) if name == "start_episodes" else None
            w.step()
            start = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - start)
    env.close()
    return {name: 1e6 * float(np.median(t)) for name, t in times.items()}


KERNEL_PARTS = ("noise", "wind", "camera")
_STREAM_STEP_INV = pow(0x9E3779B97F4A7C15, -1, 2**64)  # inverse of rng.py's per-draw increment, mod 2**64


def stream_draws(w) -> float:
    """64-bit draws per world-step of the world batch ``w``'s streams in one serial step from its current state
    (restored after): each draw advances a stream's state by the golden-ratio increment (:mod:`uav_perception_env.rng`),
    so the count is the state's advance times that increment's inverse, mod 2**64."""
    saved = snapshot(w)
    w._step_shard(0, w.num_blocks)
    draws = (w.rng - saved[2][1]) * np.uint64(_STREAM_STEP_INV)  # uint64 arithmetic wraps: exact mod 2**64
    for a, copy in saved:
        a[:] = copy
    return float(draws.mean())


def kernel_parts(num_worlds: int = 1024, rounds: int = 10, repeats: int = 3) -> list[tuple[str, str, dict]]:
    """The serial kernel of every id and sensing [us per world-step] and what its parts cost: the kernel with the
    realism's observation noise, the wind or the camera sensor switched off (their rows of ``sensor`` and
    ``plant`` zeroed, the same compiled code), the part's cost being the difference (:func:`kernel_costs`,
    after 5 steps from ``reset(seed=0)``); and the stream draws per world-step (:func:`stream_draws`)."""
    from uav_perception_env import kernels
    from uav_perception_env.sensing import S_CAMERA, S_NOISE

    out = []
    for env_id in sorted(uav_perception_env.ENV_IDS):
        for sensing in SENSING_MODES:
            env = gym.make_vec(env_id, num_envs=num_worlds, vectorization_mode="vector_entry_point", sensing=sensing)
            w = env.unwrapped._world
            env.reset(seed=0)
            w.action[:] = hover_action(env.unwrapped.platform)
            for _ in range(5):
                w._step_shard(0, w.num_blocks)
            us = kernel_costs(w, {"all": (), "noise": ((w.sensor, S_NOISE),),
                                  "wind": ((w.plant, (slice(None), kernels.P_HAS_WIND)),),
                                  "camera": ((w.sensor, S_CAMERA),)}, rounds, repeats)
            draws = stream_draws(w)
            env.close()
            out.append((env_id, sensing, {"all": us["all"], **{p: us["all"] - us[p] for p in KERNEL_PARTS},
                                          "draws": draws}))
    return out


def kernel_parts_table(rows: list[tuple[str, str, dict]]) -> str:
    """:func:`kernel_parts` as a table, the cost of the whole kernel also over the nominal ``ENV_ID``'s."""
    nominal = next(parts["all"] for env_id, sensing, parts in rows if env_id == ENV_ID and sensing == "ideal")
    lines = ["| id | sensing | kernel us/world-step | x nominal | noise | wind | camera | draws/world-step |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for env_id, sensing, parts in rows:
        lines.append(f"| {env_id} | {sensing} | {parts['all']:.3f} | {parts['all'] / nominal:.2f} | "
                     + " | ".join(f"{parts[p]:.3f}" for p in KERNEL_PARTS) + f" | {parts['draws']:.1f} |")
    return "\n".join(lines)


def markdown_table(rows: list[tuple[str, float]]) -> str:
    pendulum = rows[0][1]
    lines = ["| env | steps/s | ratio to Pendulum-v1 |", "|---|---:|---:|"]
    for name, rate in rows:
        lines.append(f"| {name} | {rate:,.0f} | {rate / pendulum:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> list:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="measuring time per row [s]")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 64, 1024, 4096],
                        help="vector env sizes to measure")
    parser.add_argument("--ids-only", action="store_true", help="only the table of every id at 4096 worlds")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved rounds of the table of every id")
    parser.add_argument("--kernels", action="store_true",
                        help="only the serial kernel of every id and the cost of its parts (noise, wind, camera)")
    parser.add_argument("--only", nargs="+", metavar="ID:SENSING",
                        help="with --ids-only: only these rows, e.g. FollowRandom-v0:camera (and the baseline)")
    parser.add_argument("--overlap", action="store_true",
                        help="only the step of FollowObstaclesRandom-v0 at 4096 worlds with and without the "
                             "autoreset draws beside it (time_overlap), and the autoreset's parts (time_reset_parts)")
    args = parser.parse_args(argv)
    print(f"measuring {Path(uav_perception_env.__file__).parent} (load average {os.getloadavg()[0]:.1f})")
    if args.kernels:
        print(kernel_parts_table(kernel_parts()))
        print(f"\nload average {os.getloadavg()[0]:.1f}")
        return []
    if args.overlap:
        print("| FollowObstaclesRandom-v0, 4096 worlds, 9 worlds drawn | median [ms] | min [ms] |\n|---|---:|---:|")
        for name, (median, best) in time_overlap().items():
            print(f"| {name} | {median:.3f} | {best:.3f} |")
        print("\n| a 9-world autoreset's part, right after a step | median [us] |\n|---|---:|")
        for name, us in time_reset_parts().items():
            print(f"| {name} | {us:.1f} |")
        return []
    id_rows, baseline_rates = run_ids(args.seconds, repeats=args.repeats, only=args.only)
    print(ids_table(id_rows, baseline_rates))
    worst = min(r.ratio for r in id_rows)
    print(f"\nworst ratio {worst:.2f} (target {RATIO_TARGET}: {'met' if worst >= RATIO_TARGET else 'missed'}); "
          f"load average {os.getloadavg()[0]:.1f}\n")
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
