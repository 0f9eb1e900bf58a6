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
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="write the result as JSON")
    return parser.parse_args(argv)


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
                             sac__learning_starts=args.batch_size)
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


def markdown(result: dict[str, Any]) -> str:
    lines = ["| setting | worlds | vec env | updates per env step x batch | env steps/s | per CPU-s | NMPC | env "
             "| SAC updates | rest |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name in ("residual", "params"):
        r = result[name]
        shares = " | ".join(f"{100 * r['fraction'][p]:.0f} %" for p in PHASES)
        lines.append(f"| {name} | {r['worlds']} | {r['vec_env']} | {r['updates_per_env_step']:.3g} x {r['batch_size']} "
                     f"| {r['env_steps_per_s']:.0f} | {r['env_steps_per_cpu_s']:.0f} | {shares} |")
    lines.append(f"\nparams / residual: {result['speedup']:.2f}x (load average before: {result['load_before']}, "
                 f"after: {result['load_after']})")
    return "\n".join(lines)


def main(argv=None) -> dict[str, Any]:
    args = parse_args(argv)
    load_before = [round(x, 2) for x in os.getloadavg()]
    residual_args = argparse.Namespace(env_id=args.env_id, base=args.base, seed=args.seed, threads=args.threads)
    residual = run_setting(residual_args, 1, args.residual_steps, sac__train_freq=1, sac__gradient_steps=1,
                           sac__batch_size=args.residual_batch_size, sac__learning_starts=args.residual_batch_size)
    params = run_params(args)
    result = {"env_id": args.env_id, "base": args.base, "threads": args.threads, "cpus": os.cpu_count(),
              "load_before": load_before, "load_after": [round(x, 2) for x in os.getloadavg()],
              "residual": residual, "params": params,
              "speedup": params["env_steps_per_s"] / residual["env_steps_per_s"]}
    print(markdown(result))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
