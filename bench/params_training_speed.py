"""Env steps per second of NMPC-parameter SAC training (issue 13 section 4) against today's residual SAC path.

    PYTHONPATH=. python bench/params_training_speed.py                 # 8 worlds, hold 10, 2 threads
    PYTHONPATH=. python bench/params_training_speed.py --worlds 16 --hold 20 --out /tmp/params_speed.json

Both settings train in one process, one after the other, with the NMPC ``--base`` in the loop:

- ``residual``: today's residual SAC path as ``bench/residual_training_speed.py``'s serial setting runs it
  (``default_config("sac", ENV, residual=True)``, one world, the NMPC in the wrapper's step, one gradient
  update of ``--residual-batch-size`` per env step);
- ``params``: the NMPC-parameter agent (``default_config("sac", ENV, params=True)``, :mod:`training.params`):
  ``--worlds`` worlds whose NMPCs decide in one batch call per control step over ``--threads`` threads,
  each agent action held ``--hold`` control steps, ``--gradient-steps`` updates of ``--batch-size`` per step
  of all worlds (``--worlds`` x ``--hold`` env steps).

Each runs its warm-up (``learning_starts`` transitions: its batch size) first, then a timed window of
``--steps`` (``--residual-steps``) env steps, and reports env steps per second of wall time and of this
process's CPU time, and where the window's time went: the NMPC (the batch calls; the residual's
``base_compute_time``), the env (its steps and resets), SAC's gradient updates (``SAC.train``) and the rest
(SB3's sampling, replay buffer, VecNormalize). The machine may be shared: compare the two settings of one
run, and give the load (``os.getloadavg``) with it.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import torch
from residual_training_speed import PHASES, PhaseTimer, run_setting  # the sibling script (bench/ is on sys.path)
from stable_baselines3.common.utils import set_random_seed

from training.config import default_config
from training.envs import make_vec_env
from training.train import build_agent


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="UAVPerception/FollowRandom-v0")
    parser.add_argument("--base", default="nmpc_offset_free_view")
    parser.add_argument("--steps", type=int, default=4000, help="timed env steps of the params setting")
    parser.add_argument("--residual-steps", type=int, default=500, help="timed env steps of the residual setting")
    parser.add_argument("--residual-batch-size", type=int, default=256)
    parser.add_argument("--worlds", type=int, default=8)
    parser.add_argument("--hold", type=int, default=10, help="control steps per agent action")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--gradient-steps", type=int, default=8, help="updates per step of all worlds")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--learning-starts", type=int, default=256,
                        help="warm-up transitions of the params settings (the same for every lever)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="write the result as JSON")
    parser.add_argument("--profile", action="store_true",
                        help="first time one NMPC solve per control step, one world, on the profiled episodes "
                             "(PROFILED: FollowRandom's params base against nmpc_speed's bench episode)")
    parser.add_argument("--profile-steps", type=int, default=None, help="cap the profiled episodes (quick checks)")
    parser.add_argument("--settings", default="residual,params",
                        help="comma-separated training settings to run: residual, params and the names of "
                             "LEVERS (fewer, larger SAC updates; more worlds)")
    return parser.parse_args(argv)


PROFILED = (("UAVPerception/FollowRandom-v0", "nmpc_schedule", 100),
            ("UAVPerception/FollowRandom-v0", "nmpc_offset_free_view", 100),
            ("UAVPerception/FollowObstacles-v0", "nmpc", 0))
"""(env, base, seed) of the solve profile: the params path's NMPC and its base on a development seed, and the
thesis NMPC on bench/nmpc_speed.py's episode (FollowObstacles-v0, seed 0)."""


def profile_solves(env_id: str, base: str, seed: int, max_steps: int | None = None) -> dict[str, Any]:
    """One episode (at most ``max_steps`` control steps) of ``base`` on ``env_id``: per control step (the
    first, an SQP from hover, left out) the median wall and thread-CPU time of ``predict`` and of its phases
    (``NMPCPolicy.last_info["times"]``), the QP's interior-point iterations and the time per iteration."""
    import time

    import numpy as np

    from training.envs import make_env
    from training.residual import make_base_policy

    env = make_env(env_id)
    policy = make_base_policy(base, env)
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    rows: dict[str, list[float]] = {k: [] for k in ("total", "cpu", "linearization", "qp", "qp_iterations")}
    done, first = False, True
    steps = 0
    while not done and (max_steps is None or steps < max_steps):
        steps += 1
        t0, c0 = time.perf_counter(), time.thread_time()
        action, _ = policy.predict(obs)
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
        li = policy.last_info
        if not first:
            rows["total"].append(1e3 * wall)
            rows["cpu"].append(1e3 * cpu)
            rows["linearization"].append(1e3 * li["times"].get("linearization", np.nan))
            rows["qp"].append(1e3 * li["times"].get("qp", np.nan))
            rows["qp_iterations"].append(float(li["qp_iterations"]))
        first = False
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    env.close()
    a = {k: np.asarray(v) for k, v in rows.items()}
    return {"env_id": env_id, "base": base, "seed": seed, "steps": int(a["total"].size),
            "median_ms": float(np.median(a["total"])), "median_cpu_ms": float(np.median(a["cpu"])),
            "mean_ms": float(np.mean(a["total"])), "linearization_median_ms": float(np.median(a["linearization"])),
            "qp_median_ms": float(np.median(a["qp"])), "qp_iterations_mean": float(np.mean(a["qp_iterations"])),
            "qp_iterations_median": float(np.median(a["qp_iterations"])),
            "qp_ms_per_iteration": float(np.sum(a["qp"]) / np.sum(a["qp_iterations"])),
            "outside_qp_median_ms": float(np.median(a["total"] - a["qp"]))}


class ParamsPhaseTimer(PhaseTimer):
    """:class:`PhaseTimer` on a :class:`training.params.ParamsVecEnv`: the NMPC and env seconds from its counters,
    the window in env steps (each transition is up to ``hold`` control steps per world)."""

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self.raw = self.training_env.unwrapped

    def _on_step(self) -> bool:
        started = self.t0 is not None
        super()._on_step()
        if not started and self.t0 is not None:
            self.marks = (self.raw.nmpc_seconds, self.raw.env_seconds, self.raw.env_steps)
        return True

    def _on_training_end(self) -> None:
        super()._on_training_end()
        nmpc, env, steps = self.marks
        self.steps = self.raw.env_steps - steps
        # The parent sums the whole step_wait as "step_wait"; split it into the NMPC and the rest (env, set-up).
        self.sums["nmpc"] = self.raw.nmpc_seconds - nmpc
        self.env_part = self.raw.env_seconds - env

    def result(self) -> dict[str, Any]:
        out = super().result()
        out["seconds_env_steps_only"] = self.env_part
        return out


def run_params(args: argparse.Namespace) -> dict[str, Any]:
    """Train the NMPC-parameter agent for its warm-up and ``args.steps`` timed env steps."""
    with tempfile.TemporaryDirectory() as out:
        cfg = default_config("sac", args.env_id, base=args.base, params=True, seed=args.seed, out=out,
                             eval_freq=0, checkpoint_freq=0, progress_bar=False, env__n_envs=args.worlds,
                             params__hold=args.hold, params__threads=args.threads,
                             sac__gradient_steps=args.gradient_steps, sac__batch_size=args.batch_size,
                             sac__learning_starts=args.learning_starts)
        warmup = cfg.sac.learning_starts
        per_step = args.worlds * args.hold
        cfg = cfg.replace(total_timesteps=(warmup + -(-args.steps // per_step) * args.worlds) * args.hold)
        torch.set_num_threads(cfg.torch_threads)
        set_random_seed(cfg.seed)
        venv = make_vec_env(cfg)
        model = build_agent(cfg, venv)
        timer = ParamsPhaseTimer(start=warmup)
        model.learn(total_timesteps=cfg.total_timesteps // args.hold, callback=timer)
        venv.close()
    sac = cfg.sac
    return {"worlds": args.worlds, "vec_env": type(venv.unwrapped).__name__, "hold": args.hold,
            "train_freq": sac.train_freq, "gradient_steps": sac.gradient_steps, "batch_size": sac.batch_size,
            "learning_starts": warmup, "updates_per_env_step": sac.gradient_steps / (sac.train_freq * per_step),
            **timer.result()}


LEVERS: dict[str, dict[str, int]] = {
    "params_2x512": {"gradient_steps": 2, "batch_size": 512},
    "params_1x1024": {"gradient_steps": 1, "batch_size": 1024},
    "params_16_worlds": {"worlds": 16, "gradient_steps": 16},
}
"""The cheap levers of section 4 on the ``params`` setting (``--settings``): fewer, larger SAC updates per step
of all worlds (the same transitions replayed, 2 x 512 or 1 x 1024 samples instead of 8 x 256), and twice the
worlds per NMPC batch call (the same updates per transition)."""


def markdown(result: dict[str, Any]) -> str:
    lines = ["| setting | worlds | vec env | updates per env step x batch | env steps/s | per CPU-s | NMPC | env "
             "| SAC updates | rest |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name in result["settings"]:
        r = result[name]
        shares = " | ".join(f"{100 * r['fraction'][p]:.0f} %" for p in PHASES)
        lines.append(f"| {name} | {r['worlds']} | {r['vec_env']} | {r['updates_per_env_step']:.3g} x {r['batch_size']} "
                     f"| {r['env_steps_per_s']:.0f} | {r['env_steps_per_cpu_s']:.0f} | {shares} |")
    for name, ratio in result["speedup"].items():
        lines.append(f"\n{name} / residual: {ratio:.2f}x")
    for p in result.get("profile", []):
        lines.append(f"\nsolve profile {p['env_id']} {p['base']} seed {p['seed']}: median {p['median_ms']:.2f} ms "
                     f"(CPU {p['median_cpu_ms']:.2f}), QP {p['qp_median_ms']:.2f} ms, "
                     f"{p['qp_iterations_mean']:.1f} QP iterations ({p['qp_ms_per_iteration']:.3f} ms each), "
                     f"linearisation {p['linearization_median_ms']:.2f} ms, "
                     f"outside the QP {p['outside_qp_median_ms']:.2f} ms")
    lines.append(f"\n(load average before: {result['load_before']}, after: {result['load_after']})")
    return "\n".join(lines)


def main(argv=None) -> dict[str, Any]:
    args = parse_args(argv)
    load_before = [round(x, 2) for x in os.getloadavg()]
    settings = [n.strip() for n in args.settings.split(",") if n.strip()]
    unknown = sorted(set(settings) - {"residual", "params", *LEVERS})
    if unknown or "residual" not in settings:
        raise SystemExit(f"--settings must name 'residual' (the baseline) and any of 'params', {sorted(LEVERS)} "
                         f"(got {args.settings!r})")
    result: dict[str, Any] = {"env_id": args.env_id, "base": args.base, "threads": args.threads,
                              "cpus": os.cpu_count(), "load_before": load_before, "settings": settings}
    if args.profile:
        result["profile"] = [profile_solves(*p, max_steps=args.profile_steps) for p in PROFILED]
    residual_args = argparse.Namespace(env_id=args.env_id, base=args.base, seed=args.seed, threads=args.threads)
    result["residual"] = run_setting(residual_args, 1, args.residual_steps, sac__train_freq=1, sac__gradient_steps=1,
                                     sac__batch_size=args.residual_batch_size,
                                     sac__learning_starts=args.residual_batch_size)
    for name in settings[1:] if settings[0] == "residual" else [n for n in settings if n != "residual"]:
        result[name] = run_params(argparse.Namespace(**{**vars(args), **LEVERS.get(name, {})}))
    result["load_after"] = [round(x, 2) for x in os.getloadavg()]
    result["speedup"] = {n: result[n]["env_steps_per_s"] / result["residual"]["env_steps_per_s"]
                         for n in settings if n != "residual"}
    print(markdown(result))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
