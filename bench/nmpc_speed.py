"""Per-control-step time of the RTI NMPC over a full FollowObstacles-v0 episode, and IPOPT on the same OCP.

    python bench/nmpc_speed.py                     # N = 50, two obstacles, FoV slacks
    python bench/nmpc_speed.py --qp-backend piqp   # another QP backend (piqp, hpipm, osqp)
    python bench/nmpc_speed.py --fast-qp           # RiccatiSettings.fast(): fewer QP iterations (opt-in)
    python bench/nmpc_speed.py --warm-qp           # RiccatiSettings(warm_start=True): the QP warm-started (opt-in)

Times are measured from Python around ``NMPCPolicy.predict`` (everything: observation
parsing, prediction, linearisation, QP, action). IPOPT solves the same OCP (same x0,
parameters and initial guess) every ``--ipopt-every`` steps of the same run; the ratio uses
the medians. The Python share is the part of a step outside the compiled C (the stage-QP
linearisation, the QP solver, the model step in ``shift``, the per-step glue of :mod:`controllers.glue`), timed
around those calls; p99/median
measures the tail. The machine may be shared: run it a couple of times. The thread-CPU rows (the step and
its Python part in this thread's CPU time, which other processes do not inflate) bound what a
second thread can overlap under load: the Python part holds the GIL.
"""

from __future__ import annotations

import argparse
import gc
import json
import platform as host
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np

import uav_perception_env  # noqa: F401
from controllers import NMPCConfig, NMPCPolicy, RTIOptions
from controllers.ipopt import IpoptOCPSolver
from controllers.riccati import RiccatiSettings


def stats(values_ms: list[float]) -> dict:
    v = np.asarray(values_ms, dtype=float)
    return {"median_ms": float(np.median(v)), "p95_ms": float(np.percentile(v, 95)),
            "p99_ms": float(np.percentile(v, 99)), "max_ms": float(np.max(v)), "mean_ms": float(np.mean(v)),
            "count": int(v.size)}


class CTimer:
    """Accumulates the wall time spent inside compiled calls (ctypes functions wrapped in place)."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self.cpu_seconds = 0.0  # this thread's CPU time inside them (what other processes take is not in it)

    def timed(self, fun, also: CTimer | None = None):
        """``fun`` with its time added to the totals (and to ``also``'s)."""

        def timed(*args):
            t0, c0 = time.perf_counter(), time.thread_time()
            out = fun(*args)
            wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
            self.seconds += wall
            self.cpu_seconds += cpu
            if also is not None:
                also.seconds += wall
                also.cpu_seconds += cpu
            return out

        return timed

    def wrap(self, owner: object, attr: str, also: CTimer | None = None) -> None:
        setattr(owner, attr, self.timed(getattr(owner, attr), also))


def compiled_calls(policy: NMPCPolicy) -> tuple[CTimer, CTimer]:
    """Timers of every compiled call of the policy's solver (none where it runs CasADi's virtual machine)
    and of the C QP solver's call alone (the Riccati backend)."""
    timer, qp_timer = CTimer(), CTimer()
    solver = policy.solver
    # the whole step's compiled part in one call (StepGlue.step: linearisation, QP, the step on the guess): that call
    # is timed, not the two inside it (wrapping them would switch the one call off); the QP's own time is then the
    # step's "qp" phase (wall), its thread CPU is not separated
    fused = getattr(solver.glue, "has_step", False)
    if fused:
        timer.wrap(solver.glue, "_step")
    for native in (solver._F_native, None if fused else solver.stage._native):
        if native is not None:
            timer.wrap(native, "_fun")
    # the Riccati backend calls the C solver through the call object bound in setup (RiccatiLibrary.bind)
    if hasattr(solver.backend, "_solve_c") and not fused:
        timer.wrap(solver.backend, "_solve_c", also=qp_timer)
    # the per-step glue in C (controllers.glue; its shift calls the model step from C, not through _fun)
    for glue, calls in ((solver.glue, ("_apply", "_check", "_shift")),
                        (policy._glue, ("_peaks_plan", "_peaks_state", "_load")),
                        (getattr(policy, "_action_glue", None), ("_call",))):
        for attr in calls:
            if hasattr(glue, attr):  # (None: no glue; the bench also times older trees, without some calls)
                timer.wrap(glue, attr)
    if policy._glue is not None:
        calls = policy._glue._observe
        for key in calls:
            calls[key] = timer.timed(calls[key])
    return timer, qp_timer


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="UAVPerception/FollowObstacles-v0")
    parser.add_argument("--platform", default="quad_x")
    parser.add_argument("--horizon", type=int, default=50)
    parser.add_argument("--qp-backend", default="riccati", choices=["riccati", "piqp", "hpipm", "osqp"])
    parser.add_argument("--kinematic", default="soft", choices=["soft", "hard"],
                        help="speed and body-rate limits as soft rows or hard boxes (OCPOptions)")
    parser.add_argument("--fast-qp", action="store_true",
                        help="RiccatiSettings.fast(): the start at mu0 = 0.1 with lam >= 0.1 and step_tol 1e-2")
    parser.add_argument("--warm-qp", action="store_true",
                        help="RiccatiSettings.warm_start: each QP started from the previous one's pairs, shifted")
    parser.add_argument("--qp-max-iter", type=int, default=None,
                        help="RiccatiSettings.max_iter: an iteration budget per QP (default 30); a QP stopped there "
                             "is applied if its primal residual is within RTIOptions.accept_primal_residual")
    parser.add_argument("--max-steps", type=int, default=None)
    parser.add_argument("--ipopt-every", type=int, default=20, help="IPOPT solve every k-th step")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="write the result as JSON")
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    env = gym.make(args.env_id, platform=args.platform)
    riccati = RiccatiSettings.fast() if args.fast_qp else RiccatiSettings()
    if args.warm_qp:
        riccati = replace(riccati, warm_start=True)
    if args.qp_max_iter is not None:
        riccati = replace(riccati, max_iter=args.qp_max_iter)
    policy = NMPCPolicy.from_env(env, config=NMPCConfig(rti=RTIOptions(qp_backend=args.qp_backend, riccati=riccati)),
                                 horizon=args.horizon, kinematic_constraints=args.kinematic)
    ipopt = IpoptOCPSolver(policy.ocp, max_iter=500, tol=1e-6)
    obs, info = env.reset(seed=args.seed)
    policy.reset(info)
    phases: dict[str, list[float]] = {"total": [], "preparation": [], "feedback": [], "linearization": [],
                                      "qp_update": [], "qp": []}
    ipopt_ms, ipopt_ok, qp_iters, python_ms, gc_passes = [], [], [], [], []
    statuses, rejected, fallbacks = Counter(), 0, Counter()  # the QPs' outcomes (a budget may stop some early)
    python_cpu_ms, step_cpu_ms, qp_cpu_ms = [], [], []  # thread CPU time: robust to other processes on the machine
    timer, qp_timer = compiled_calls(policy)
    collections = [0]  # garbage-collector passes started, to tell gc pauses from slow QPs in the tail

    def count_gc(phase: str, info: dict) -> None:
        collections[0] += phase == "start"

    gc.callbacks.append(count_gc)
    step = 0
    while True:
        guess = (policy.solver.xs.copy(), policy.solver.ws.copy())
        first = step == 0
        c_before, cpu_c_before, gc_before = timer.seconds, timer.cpu_seconds, collections[0]
        cpu_qp_before = qp_timer.cpu_seconds
        cpu_before = time.thread_time()
        action, _ = policy.predict(obs)
        cpu_step = time.thread_time() - cpu_before
        li = policy.last_info
        if not first:  # the first step runs extra SQP iterations from a hover guess
            for k in phases:
                if k in li["times"]:
                    phases[k].append(li["times"][k] * 1e3)
            qp_iters.append(li["qp_iterations"])
            statuses[li["status"]] += 1
            rejected += not li["accepted"]
            fallbacks[li["fallback"]] += 1
            python_ms.append((li["times"]["total"] - (timer.seconds - c_before)) * 1e3)
            python_cpu_ms.append((cpu_step - (timer.cpu_seconds - cpu_c_before)) * 1e3)
            step_cpu_ms.append(cpu_step * 1e3)
            qp_cpu_ms.append((qp_timer.cpu_seconds - cpu_qp_before) * 1e3)
            gc_passes.append(collections[0] - gc_before)
        if not first and step % args.ipopt_every == 0:
            x0 = policy.layout.own_state(obs)
            res = ipopt.solve(x0, li["parameters"], guess[0], guess[1])
            ipopt_ms.append(res.solve_time * 1e3)
            ipopt_ok.append(res.success)
        obs, _, terminated, truncated, info = env.step(action)
        step += 1
        if terminated or truncated or (args.max_steps is not None and step >= args.max_steps):
            break
    env.close()
    gc.callbacks.remove(count_gc)
    rti = stats(phases["total"])
    total, iters, with_gc = np.asarray(phases["total"]), np.asarray(qp_iters), np.asarray(gc_passes) > 0
    slow = total > rti["p95_ms"]
    result = {
        "env_id": args.env_id, "platform": args.platform, "horizon": args.horizon, "qp_backend": args.qp_backend,
        "riccati_settings": repr(riccati),
        "obstacle_slots": policy.ocp.options.num_obstacles, "steps": step, "host": host.node(),
        "rti": rti, "python": stats(python_ms),
        "python_share": float(np.sum(python_ms) / np.sum(phases["total"])),
        "python_cpu": stats(python_cpu_ms), "step_cpu": stats(step_cpu_ms),
        "qp_cpu": stats(qp_cpu_ms) if qp_timer.cpu_seconds > 0 else {},
        "python_cpu_share": float(np.sum(python_cpu_ms) / np.sum(step_cpu_ms)),
        "p99_over_median": rti["p99_ms"] / rti["median_ms"],
        "p99_over_median_cpu": float(np.percentile(step_cpu_ms, 99) / np.median(step_cpu_ms)),
        "phases": {k: stats(v) for k, v in phases.items() if v and k != "total"},
        "qp_iterations": stats(qp_iters) if qp_iters else {},
        "ipopt": {**stats(ipopt_ms), "success_fraction": float(np.mean(ipopt_ok))},
        "terminated": bool(terminated),
        "qp_statuses": dict(statuses), "qp_rejected": rejected, "fallbacks": dict(fallbacks),
        # what the slowest 5 % of the steps have that the others do not: more QP iterations, a gc pass
        "tail": {"qp_iterations_slow_mean": float(iters[slow].mean()) if slow.any() else float("nan"),
                 "qp_iterations_mean": float(iters.mean()),
                 "gc_fraction_slow": float(with_gc[slow].mean()) if slow.any() else float("nan"),
                 "gc_fraction": float(with_gc.mean())},
    }
    result["ipopt_over_rti_median"] = result["ipopt"]["median_ms"] / rti["median_ms"]
    rows = [("RTI step (total, from Python)", rti)] + [(f"  {k}", v) for k, v in result["phases"].items()]
    rows.append(("  Python (outside compiled calls)", result["python"]))
    rows.append(("RTI step, thread CPU time", result["step_cpu"]))
    rows.append(("  Python, thread CPU time", result["python_cpu"]))
    if result["qp_cpu"]:
        rows.append(("  QP solve (C), thread CPU time", result["qp_cpu"]))
    rows.append(("IPOPT (same OCP, same run)", result["ipopt"]))
    print(f"{args.env_id} {args.platform} N={args.horizon} backend={args.qp_backend} kinematic={args.kinematic} "
          f"steps={step} ({riccati})")
    print(f"| {'phase':34s} | median | p95 | p99 | max |")
    print("|---|---|---|---|---|")
    for name, s in rows:
        print(f"| {name:34s} | {s['median_ms']:.2f} | {s['p95_ms']:.2f} | {s['p99_ms']:.2f} | {s['max_ms']:.2f} |")
    print(f"IPOPT / RTI (medians): {result['ipopt_over_rti_median']:.1f}x; "
          f"QP iterations median {result['qp_iterations'].get('median_ms', float('nan')):.0f}; "
          f"Python share {100 * result['python_share']:.1f} % (of thread CPU time "
          f"{100 * result['python_cpu_share']:.1f} %); p99/median {result['p99_over_median']:.2f} (of thread CPU "
          f"time {result['p99_over_median_cpu']:.2f})")
    tail = result["tail"]
    print(f"steps above p95: QP iterations mean {tail['qp_iterations_slow_mean']:.2f} (all steps "
          f"{tail['qp_iterations_mean']:.2f}); with a gc pass {100 * tail['gc_fraction_slow']:.0f} % (all steps "
          f"{100 * tail['gc_fraction']:.0f} %)")
    print(f"QP statuses {dict(statuses)}, {rejected} not applied; fallback rungs {dict(fallbacks)}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
