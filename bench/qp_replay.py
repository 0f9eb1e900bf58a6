"""Record the Riccati QPs of a closed-loop episode, then solve them again back to back under other solver settings.

    python bench/qp_replay.py record --episode bench --out /tmp/qp_replay/bench.npz
    python bench/qp_replay.py record --episode follow_random --seed 100 --out /tmp/qp_replay/fr100.npz
    python bench/qp_replay.py replay /tmp/qp_replay/bench.npz /tmp/qp_replay/fr100.npz --settings fast fast_warm

``record`` runs one episode with the NMPC of the episode kind (``bench``: the speed bench's FollowObstacles-v0,
quad_x, N = 50, seed 0, :mod:`bench.nmpc_speed`; ``follow_random``: ``nmpc_offset_free_view`` on
FollowRandom-v0 with its default model mismatch, the params path's NMPC) and stores every QP the solver was
given (the stage QP's buffer and x0) with the RTI's events before it (a shift of the guess, a new guess), so
that a replay sees the warm start's sequence as the closed loop would. The closed loop's own QP settings are
``--settings`` (one name); its iterations per solve are printed.

``replay`` solves each file's QPs in order with each named setting (``SETTINGS``) on one bound solver and
reports iterations (mean, median, p95, p99, max, at the cap), statuses, thread CPU per QP and the largest
difference of each solution from the cold start of the same setting (``*_warm`` against its cold base;
scaled variables). The first QP (the episode's cold start from a hover guess) is left out of the statistics.
The files hold about 0.5 MB per QP: keep them outside the repository.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np

import uav_perception_env  # noqa: F401  (registers the ids)
from controllers import NMPCConfig, NMPCPolicy, RiccatiSettings, RTIOptions
from controllers.qp_structure import StageQP
from controllers.riccati import RiccatiBackend

SETTINGS = {
    "defaults": RiccatiSettings(),
    "fast": RiccatiSettings.fast(),
    "defaults_warm": RiccatiSettings(warm_start=True),
    "fast_warm": replace(RiccatiSettings.fast(), warm_start=True),
}
TIGHT = RiccatiSettings(tol=1e-9, step_tol=1e-8, max_iter=60)  # the reference solutions of ``--against tight``


def settings_named(text: str) -> RiccatiSettings:
    """A name of ``SETTINGS`` or ``"tight"``, optionally with fields changed:
    ``fast_warm+warm_mu_min=1e-4,warm_alpha_min=0``."""
    name, _, changes = text.partition("+")
    if name != "tight" and name not in SETTINGS:
        raise argparse.ArgumentTypeError(f"settings must start with one of {sorted(SETTINGS)} or 'tight' "
                                         f"(got {text!r})")
    base = TIGHT if name == "tight" else SETTINGS[name]
    fields = {}
    for item in filter(None, changes.split(",")):
        key, _, value = item.partition("=")
        current = getattr(base, key, None)
        if current is None or not value:
            raise argparse.ArgumentTypeError(f"{item!r} is not a RiccatiSettings field=value")
        fields[key] = type(current)(value == "True" if isinstance(current, bool) else value)
    return replace(base, **fields)


# the events before a QP: 0 none (another SQP iteration on the same guess), 1 a shift, 2 a new guess (initialize)
EVENT_NONE, EVENT_SHIFT, EVENT_RESET = 0, 1, 2


def build_policy(episode: str, settings: RiccatiSettings) -> tuple[gym.Env, NMPCPolicy]:
    """The env and NMPC of an episode kind (see the module docstring) with the QP solver's ``settings``."""
    rti = RTIOptions(qp_backend="riccati", riccati=settings)
    if episode == "bench":
        env = gym.make("UAVPerception/FollowObstacles-v0", platform="quad_x")
        return env, NMPCPolicy.from_env(env, config=NMPCConfig(rti=rti), horizon=50, kinematic_constraints="soft")
    if episode == "follow_random":
        from training.config import NMPC_BASES

        offset_free, weights = NMPC_BASES["nmpc_offset_free_view"]
        env = gym.make("UAVPerception/FollowRandom-v0")
        return env, NMPCPolicy.from_env(env, NMPCConfig(disturbance_observer=offset_free, rti=rti), weights=weights)
    raise ValueError(f"--episode must be 'bench' or 'follow_random' (got {episode!r})")


def record(episode: str, seed: int, settings: RiccatiSettings, out: Path | None) -> dict:
    """Run the episode, store its QPs and events in ``out`` (npz) where given; the closed loop's counts."""
    env, policy = build_policy(episode, settings)
    solver = policy.solver
    backend = solver.backend
    if not isinstance(backend, RiccatiBackend):
        raise RuntimeError("the replay needs the Riccati backend (gcc)")
    qp = solver.stage.qp
    data, x0s, events, iterations, statuses = [], [], [], [], []
    pending = [EVENT_RESET]
    call, note_shift, reset_warm = backend._call, solver._note_shift, solver._reset_warm

    def recorded_call() -> int:
        data.append(qp.data.copy())
        x0s.append(qp.x0.copy())
        events.append(pending[0])
        pending[0] = EVENT_NONE
        code = call()
        iterations.append(int(backend._info[1]))
        statuses.append(code)
        return code

    def shifted() -> None:
        pending[0] = EVENT_SHIFT if pending[0] == EVENT_NONE else EVENT_RESET  # two shifts: as a new guess
        note_shift()

    def reset() -> None:
        pending[0] = EVENT_RESET
        reset_warm()

    backend._call, solver._note_shift, solver._reset_warm = recorded_call, shifted, reset
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    steps, cpu = 0, []
    while True:
        c0 = time.thread_time()
        action, _ = policy.predict(obs)
        cpu.append(time.thread_time() - c0)
        obs, _, terminated, truncated, _ = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    env.close()
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        np.savez(out, data=np.asarray(data), x0=np.asarray(x0s), events=np.asarray(events, dtype=np.int8),
                 N=qp.N, nx=qp.nx, nu=qp.nu, ns=qp.ns, ng=qp.ng, sidx=qp.sidx, idxbx=qp.idxbx,
                 scale_x=qp.scale_x, scale_w=np.concatenate([qp.scale_u, qp.scale_s]),
                 closed_loop_iterations=np.asarray(iterations), closed_loop_status=np.asarray(statuses))
    it = np.asarray(iterations[1:])
    return {"episode": episode, "seed": seed, "steps": steps, "qps": len(iterations), "terminated": bool(terminated),
            "iterations_mean": float(it.mean()), "iterations_p99": float(np.percentile(it, 99)),
            "not_solved": int(np.count_nonzero(np.asarray(statuses[1:]) != 0)),
            "cpu_ms_median": 1e3 * float(np.median(cpu[1:])), "cpu_ms_mean": 1e3 * float(np.mean(cpu[1:]))}


class Replay:
    """A recorded QP sequence (``record``'s file) on a solver bound once per setting."""

    def __init__(self, path: Path) -> None:
        f = np.load(path)
        self.path = path
        self.data, self.x0, self.events = f["data"], f["x0"], f["events"]
        self.qp = StageQP(int(f["N"]), int(f["nx"]), int(f["nu"]), int(f["ns"]), int(f["ng"]), f["sidx"],
                          f["idxbx"], f["scale_x"], f["scale_w"])

    def __len__(self) -> int:
        return len(self.data)

    def solve_all(self, settings: RiccatiSettings) -> dict[str, np.ndarray]:
        """Every QP in order under ``settings``: iterations, status codes, warm flags (``info[5]``: 0 cold,
        1 warm, 2 warm then restarted cold), thread CPU [s] and the solutions (x, u, s stacked)."""
        backend = RiccatiBackend(settings)
        backend.setup(self.qp)
        n = len(self)
        out = {"iterations": np.zeros(n, dtype=int), "status": np.zeros(n, dtype=int),
               "warm": np.zeros(n, dtype=int), "cpu": np.zeros(n),
               "z": np.zeros((n, sum(p.size for p in backend.solution_parts)))}
        for i in range(n):
            if self.events[i] == EVENT_RESET:
                backend.reset_warm()
            elif self.events[i] == EVENT_SHIFT:
                backend.note_shift()
            self.qp.data[:] = self.data[i]
            self.qp.x0[:] = self.x0[i]
            c0 = time.thread_time()
            code = backend._call()
            out["cpu"][i] = time.thread_time() - c0
            out["status"][i], out["iterations"][i], out["warm"][i] = code, backend._info[1], backend._info[5]
            out["z"][i] = np.concatenate(backend.solution_parts)
        return out


def summary(res: dict[str, np.ndarray], base: dict[str, np.ndarray] | None) -> dict:
    """Statistics over the QPs after the first (see the module docstring)."""
    it, cpu = res["iterations"][1:], res["cpu"][1:] * 1e3
    ok = (res["status"] == 0) & ((base["status"] == 0) if base is not None else True)
    dz = float(np.max(np.abs(res["z"][ok] - base["z"][ok]))) if base is not None and ok.any() else float("nan")
    return {"mean": float(it.mean()), "median": float(np.median(it)), "p95": float(np.percentile(it, 95)),
            "p99": float(np.percentile(it, 99)), "max": int(it.max()),
            "at_cap": int(np.count_nonzero(res["status"][1:] == 1)),
            "not_solved": int(np.count_nonzero(res["status"][1:] != 0)),
            "restarted": int(np.count_nonzero(res["warm"][1:] == 2)),
            "cpu_median_ms": float(np.median(cpu)), "cpu_p99_ms": float(np.percentile(cpu, 99)), "max_dz": dz}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="record one episode's QPs")
    rec.add_argument("--episode", choices=["bench", "follow_random"], default="bench")
    rec.add_argument("--seed", type=int, default=0)
    rec.add_argument("--settings", choices=sorted(SETTINGS), default="defaults",
                     help="the closed loop's QP settings (default: defaults)")
    rec.add_argument("--out", type=Path, default=None,
                     help="npz file for the QPs (none: only the closed loop's counts)")
    rep = sub.add_parser("replay", help="solve recorded QPs again")
    rep.add_argument("files", nargs="+", type=Path)
    rep.add_argument("--settings", nargs="+", default=["defaults", "defaults_warm"],
                     help="names of SETTINGS or 'tight', each optionally +field=value,... (see settings_named)")
    rep.add_argument("--against", choices=["cold", "tight"], default="cold",
                     help="max dz against the cold base setting (default) or a tightly converged solve")
    args = parser.parse_args(argv)
    if args.command == "record":
        print(record(args.episode, args.seed, SETTINGS[args.settings], args.out))
        return
    print("| file | settings | mean | median | p95 | p99 | max | at cap | not solved | warm restarted | "
          f"CPU/QP median [ms] | p99 | max dz vs {args.against} |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for path in args.files:
        replay = Replay(path)
        results = {name: replay.solve_all(settings_named(name)) for name in args.settings}
        tight = replay.solve_all(TIGHT) if args.against == "tight" else None
        for name, res in results.items():
            base_name = name.partition("+")[0].removesuffix("_warm")
            base = tight if tight is not None else results.get(base_name) if base_name != name else None
            s = summary(res, base)
            print(f"| {path.stem} | {name} | {s['mean']:.2f} | {s['median']:.0f} | {s['p95']:.0f} | {s['p99']:.0f} | "
                  f"{s['max']} | {s['at_cap']} | {s['not_solved']} | {s['restarted']} | {s['cpu_median_ms']:.2f} | "
                  f"{s['cpu_p99_ms']:.2f} | {s['max_dz']:.1e} |")


if __name__ == "__main__":
    main()
