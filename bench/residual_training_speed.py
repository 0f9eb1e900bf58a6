"""Env steps per second of residual SAC training with the NMPC in the loop: today's path against the batched one.

    python bench/residual_training_speed.py                      # 1 world vs 16 batched worlds, 2 threads
    python bench/residual_training_speed.py --worlds 8 --gradient-steps 1 --batch-size 512

Both settings train the same residual SAC (``default_config("sac", ENV, residual=True)``: the
tuned nets, VecNormalize, TensorBoard logging, evaluation off) in one process, one after the other:

- ``serial``: today's path, one world (``DummyVecEnv``, the NMPC called in the wrapper's step), one
  gradient update of ``--serial-batch-size`` per env step;
- ``batched``: ``--worlds`` worlds whose NMPCs decide in one ``BatchNMPCPolicy`` call per step over
  ``--threads`` threads (:class:`training.envs.BatchedBaseVecEnv`), ``--gradient-steps`` updates of
  ``--batch-size`` every ``--train-freq`` steps of all worlds.

Each runs ``learning_starts`` (= its batch size) warm-up steps first (updates start there), then
the timed window of ``--steps`` env steps (all worlds), for which it reports env steps per second of
wall time and per second of this process's CPU time (all its threads; less sensitive to other
processes on a shared machine, and the wall rate on free cores is at most the CPU rate times the
number of cores the process keeps busy). Where the time goes in the window: the NMPC (each world's
``base_compute_time``, serial; the batch call's wall time, batched), the env (the vector env's step
less the NMPC), SAC's gradient updates (``SAC.train``) and the rest (SB3's action sampling,
replay buffer, VecNormalize, logging). The machine may be shared: compare the ratio of the two
settings of one run, and give the load (``os.getloadavg``) with it.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import set_random_seed

from training.config import default_config
from training.envs import BatchedBaseVecEnv, make_vec_env
from training.train import build_agent

PHASES = ("nmpc", "env", "sac_updates", "rest")


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="UAVPerception/FollowObstaclesRandom-v0")
    parser.add_argument("--base", default="nmpc_offset_free_view")
    parser.add_argument("--steps", type=int, default=4000, help="timed env steps of the batched setting")
    parser.add_argument("--serial-steps", type=int, default=1000, help="timed env steps of the serial setting")
    parser.add_argument("--serial-batch-size", type=int, default=256)
    parser.add_argument("--worlds", type=int, default=16)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--train-freq", type=int, default=1, help="batched: steps of all worlds between updates")
    parser.add_argument("--gradient-steps", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="write the result as JSON")
    return parser.parse_args(argv)


class PhaseTimer(BaseCallback):
    """Sums the wall time of the vector env's step, the NMPC inside it and ``SAC.train`` from the step where
    the timed window starts (``start`` env steps) to the end of ``learn``."""

    def __init__(self, start: int) -> None:
        super().__init__()
        self.start = start
        self.sums = {"step_wait": 0.0, "nmpc": 0.0, "sac_updates": 0.0}
        self.t0: float | None = None
        self.cpu0 = 0.0
        self.steps0 = 0
        self.wall = self.cpu = 0.0
        self.steps = 0

    def _on_training_start(self) -> None:
        raw = self.training_env.unwrapped
        step_wait, train = raw.step_wait, self.model.train

        def timed_step_wait():
            t = time.perf_counter()
            out = step_wait()
            if self.t0 is not None:
                self.sums["step_wait"] += time.perf_counter() - t
                if isinstance(raw, BatchedBaseVecEnv):
                    self.sums["nmpc"] += raw.base_compute_time
                else:  # a world whose episode ended decided on its reset observation (in its reset info)
                    self.sums["nmpc"] += sum((raw.reset_infos[i] if done else info).get("base_compute_time", 0.0)
                                             for i, (done, info) in enumerate(zip(out[2], out[3], strict=True)))
            return out

        def timed_train(*args, **kwargs):
            t = time.perf_counter()
            train(*args, **kwargs)
            if self.t0 is not None:
                self.sums["sac_updates"] += time.perf_counter() - t

        raw.step_wait, self.model.train = timed_step_wait, timed_train

    def _on_step(self) -> bool:
        if self.t0 is None and self.num_timesteps >= self.start:
            self.t0, self.cpu0, self.steps0 = time.perf_counter(), time.process_time(), self.num_timesteps
        return True

    def _on_training_end(self) -> None:
        self.wall = time.perf_counter() - self.t0
        self.cpu = time.process_time() - self.cpu0
        self.steps = self.num_timesteps - self.steps0

    def result(self) -> dict[str, Any]:
        s = self.sums
        seconds = {"nmpc": s["nmpc"], "env": s["step_wait"] - s["nmpc"], "sac_updates": s["sac_updates"]}
        seconds["rest"] = self.wall - sum(seconds.values())
        return {"env_steps": self.steps, "wall_s": self.wall, "cpu_s": self.cpu,
                "env_steps_per_s": self.steps / self.wall, "env_steps_per_cpu_s": self.steps / self.cpu,
                "seconds": seconds, "fraction": {k: v / self.wall for k, v in seconds.items()}}


def run_setting(args: argparse.Namespace, worlds: int, steps: int, **overrides: Any) -> dict[str, Any]:
    """Train one setting for its warm-up and ``steps`` timed env steps; its rates and time split."""
    with tempfile.TemporaryDirectory() as out:
        cfg = default_config("sac", args.env_id, residual=True, base=args.base, seed=args.seed, out=out,
                             eval_freq=0, checkpoint_freq=0, progress_bar=False, env__n_envs=worlds,
                             residual__base_threads=args.threads, **overrides)
        warmup = cfg.sac.learning_starts
        cfg = cfg.replace(total_timesteps=warmup + steps)
        torch.set_num_threads(cfg.torch_threads)
        set_random_seed(cfg.seed)
        venv = make_vec_env(cfg)
        model = build_agent(cfg, venv)
        timer = PhaseTimer(start=warmup)
        model.learn(total_timesteps=cfg.total_timesteps, callback=timer)
        venv.close()
    sac = cfg.sac
    return {"worlds": worlds, "vec_env": type(venv.unwrapped).__name__, "train_freq": sac.train_freq,
            "gradient_steps": sac.gradient_steps, "batch_size": sac.batch_size, "learning_starts": warmup,
            "updates_per_env_step": sac.gradient_steps / (sac.train_freq * worlds), **timer.result()}


def markdown(result: dict[str, Any]) -> str:
    lines = ["| setting | worlds | vec env | updates per env step x batch | env steps/s | per CPU-s | NMPC | env "
             "| SAC updates | rest |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name in ("serial", "batched"):
        r = result[name]
        shares = " | ".join(f"{100 * r['fraction'][p]:.0f} %" for p in PHASES)
        lines.append(f"| {name} | {r['worlds']} | {r['vec_env']} | {r['updates_per_env_step']:.3g} x {r['batch_size']} "
                     f"| {r['env_steps_per_s']:.0f} | {r['env_steps_per_cpu_s']:.0f} | {shares} |")
    lines.append(f"\nbatched / serial: {result['speedup']:.2f}x (load average before: {result['load_before']})")
    return "\n".join(lines)


def main(argv=None) -> dict[str, Any]:
    args = parse_args(argv)
    load_before = [round(x, 2) for x in os.getloadavg()]
    serial = run_setting(args, 1, args.serial_steps, sac__train_freq=1, sac__gradient_steps=1,
                         sac__batch_size=args.serial_batch_size, sac__learning_starts=args.serial_batch_size)
    batched = run_setting(args, args.worlds, args.steps, sac__train_freq=args.train_freq,
                          sac__gradient_steps=args.gradient_steps, sac__batch_size=args.batch_size,
                          sac__learning_starts=args.batch_size)
    result = {"env_id": args.env_id, "base": args.base, "threads": args.threads, "cpus": os.cpu_count(),
              "load_before": load_before, "load_after": [round(x, 2) for x in os.getloadavg()],
              "serial": serial, "batched": batched,
              "speedup": batched["env_steps_per_s"] / serial["env_steps_per_s"]}
    print(markdown(result))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
