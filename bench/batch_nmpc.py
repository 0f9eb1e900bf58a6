"""Solves per second of BatchNMPCPolicy over threads against NMPCPolicy objects called one after another.

    python bench/batch_nmpc.py                          # B = 16 worlds, 2 threads, 150 steps
    python bench/batch_nmpc.py --num-worlds 4 --threads 1 2 4

Both run side by side in one process on the same vector-env trajectory: at every step the
same observations go to B sequential ``NMPCPolicy`` objects (the baseline: one NMPC's
throughput) and to the batch at each thread count; the batch's actions step the env and are
checked equal to the baseline's. Solves per second = B x steps / the wall time of ``predict``
(the env's step is not counted). The first step of an episode (extra SQP iterations) is skipped.
The machine may be shared: a ratio needs as many free cores as threads. The process's CPU time
over the same calls (all threads) tells whether they got them: "cores busy" = CPU time / wall
time is at most 1 for the sequential policies and at most the thread count for the batch; below
that, other processes held the cores (or the GIL serialised the Python between the C calls).

Two measures that hold on a loaded machine: the voluntary context switches per ``predict``
(``getrusage``: a thread blocking on the GIL or on a future; the sequential policies make about one),
and the serial fraction of one world's step: the thread CPU time of world 0's sequential policy inside
its long C call (``StepGlue.step``: the compiled linearisation, the Riccati QP and the step on the guess
in one call; in older trees the two calls apart), which releases the GIL, against the rest of its
``predict`` (GIL held), with the Amdahl bound 1 / (s + (1 - s) / T) it implies. The script imports the
checkout it lies in (not an installed copy).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not the installed one

import uav_perception_env  # noqa: E402, F401
from controllers import BatchNMPCPolicy, NMPCPolicy  # noqa: E402
from controllers.batch import world_info  # noqa: E402


def _switches() -> int:
    """Voluntary context switches of the process so far (all threads)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_nvcsw


class ReleasedTime:
    """Thread CPU time inside a policy's long GIL-releasing C calls, wrapped: the fused step (``StepGlue.step``:
    linearisation, QP and the step on the guess in one call), or in a tree without it the compiled linearisation
    and the Riccati QP (wrapping those two where the fused step exists would switch it off)."""

    def __init__(self, policy: NMPCPolicy) -> None:
        self.seconds = 0.0
        solver = policy.solver
        glue = getattr(solver, "glue", None)
        native = getattr(solver.stage, "_native", None)
        if glue is not None and getattr(glue, "has_step", False):
            self.wrapped = True
            glue._step = self._timed(glue._step)
        else:
            self.wrapped = native is not None and hasattr(solver.backend, "_solve_c")
            if self.wrapped:
                native._fun = self._timed(native._fun)
                solver.backend._solve_c = self._timed(solver.backend._solve_c)

    def _timed(self, fun):
        def call(*args):
            c0 = time.thread_time()
            out = fun(*args)
            self.seconds += time.thread_time() - c0
            return out
        return call


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="UAVPerception/FollowObstacles-v0")
    parser.add_argument("--num-worlds", type=int, default=16)
    parser.add_argument("--threads", type=int, nargs="+", default=[2])
    parser.add_argument("--horizon", type=int, default=50)
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="write the result as JSON")
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    vec = gym.make_vec(args.env_id, num_envs=args.num_worlds, vectorization_mode="vector_entry_point")
    sequential = [NMPCPolicy.from_env(vec, horizon=args.horizon) for _ in range(args.num_worlds)]
    batches = {t: BatchNMPCPolicy.from_env(vec, threads=t, horizon=args.horizon) for t in args.threads}
    obs, infos = vec.reset(seed=args.seed)
    for i, p in enumerate(sequential):
        p.reset(world_info(infos, i))
    for b in batches.values():
        b.reset(infos)
    wall = {"sequential": 0.0, **{t: 0.0 for t in batches}}
    cpu = dict.fromkeys(wall, 0.0)  # process CPU time, all threads
    switches = dict.fromkeys(wall, 0)
    released = ReleasedTime(sequential[0])
    world0_cpu = 0.0  # thread CPU of world 0's sequential predict
    done = np.zeros(args.num_worlds, dtype=bool)
    timed = 0
    for step in range(args.steps):
        if step == 1:
            released.seconds = 0.0
        t0, c0, v0 = time.perf_counter(), time.process_time(), _switches()
        w0 = time.thread_time()
        first = sequential[0].predict(obs[0], episode_start=done[0])[0]
        w1 = time.thread_time()
        ref = np.stack([first, *(p.predict(obs[i], episode_start=done[i])[0] for i, p in enumerate(sequential)
                                 if i > 0)])
        t1, c1, v1 = time.perf_counter(), time.process_time(), _switches()
        if step > 0:
            wall["sequential"] += t1 - t0
            cpu["sequential"] += c1 - c0
            switches["sequential"] += v1 - v0
            world0_cpu += w1 - w0
        for t, b in batches.items():
            t0, c0, v0 = time.perf_counter(), time.process_time(), _switches()
            actions, _ = b.predict(obs, episode_start=done)
            t1, c1, v1 = time.perf_counter(), time.process_time(), _switches()
            if step > 0:
                wall[t] += t1 - t0
                cpu[t] += c1 - c0
                switches[t] += v1 - v0
            if not np.array_equal(actions, ref):
                raise AssertionError(f"batch over {t} threads differs from the sequential policies at step {step}")
        timed += step > 0
        obs, _, terminated, truncated, infos = vec.step(ref)
        done = terminated | truncated
    vec.close()
    solves = args.num_worlds * timed
    rate = {k: solves / v for k, v in wall.items()}
    result = {"env_id": args.env_id, "num_worlds": args.num_worlds, "horizon": args.horizon, "steps": timed,
              "cpu_count": os.cpu_count(), "solves_per_second": {str(k): v for k, v in rate.items()},
              "speedup": {str(t): rate[t] / rate["sequential"] for t in batches},
              "cpu_ms_per_solve": {str(k): 1e3 * v / solves for k, v in cpu.items()},
              "cores_busy": {str(k): cpu[k] / wall[k] for k in wall},
              "switches_per_predict": {str(k): v / max(timed, 1) for k, v in switches.items()},
              "load_average": os.getloadavg()}
    if released.wrapped and timed:
        held = world0_cpu - released.seconds
        s = held / world0_cpu
        result["world_step"] = {"thread_cpu_ms": 1e3 * world0_cpu / timed,
                                "gil_released_ms": 1e3 * released.seconds / timed,
                                "gil_held_ms": 1e3 * held / timed, "serial_fraction": s,
                                "amdahl_bound": {str(t): 1.0 / (s + (1.0 - s) / t) for t in batches}}
    print(f"{args.env_id} B={args.num_worlds} N={args.horizon} steps={timed} cpus={os.cpu_count()} "
          f"load average {' '.join(f'{v:.2f}' for v in result['load_average'])}")
    busy, cpu_ms, sw = result["cores_busy"], result["cpu_ms_per_solve"], result["switches_per_predict"]
    print("| policy | threads | solves/s | ms per solve | speedup | CPU ms per solve | cores busy | "
          "switches per predict |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| {args.num_worlds} x NMPCPolicy, one after another | 1 | {rate['sequential']:.0f} | "
          f"{1e3 / rate['sequential']:.2f} | 1.00 | {cpu_ms['sequential']:.2f} | {busy['sequential']:.2f} | "
          f"{sw['sequential']:.1f} |")
    for t in batches:
        print(f"| BatchNMPCPolicy | {t} | {rate[t]:.0f} | {1e3 / rate[t]:.2f} | {rate[t] / rate['sequential']:.2f} | "
              f"{cpu_ms[str(t)]:.2f} | {busy[str(t)]:.2f} | {sw[str(t)]:.1f} |")
    if "world_step" in result:
        ws = result["world_step"]
        print(f"one world's step (thread CPU): {ws['thread_cpu_ms']:.3f} ms, GIL released (linearisation, QP) "
              f"{ws['gil_released_ms']:.3f} ms, GIL held {ws['gil_held_ms']:.3f} ms: serial fraction "
              f"{ws['serial_fraction']:.3f}, Amdahl bound " +
              ", ".join(f"{v:.2f}x on {t} threads" for t, v in ws["amdahl_bound"].items()))
    for b in batches.values():
        b.close()
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
