"""Env steps per second of pure-RL training, updates included: stable-baselines3's PPO against the lean PPO.

Both loops run in this process, one after the other, on the same env id, each after a warm-up (kernels
compiled, torch loaded), and report where their time goes:

- ``sb3_ppo``: today's path, ``uavpe train --algo ppo`` (:func:`training.train.build_agent` on
  :func:`training.envs.make_vec_env`: 8 numba-batched worlds, ``VecNormalize``, PPO with (128, 128)
  networks); env = the ``VecEnv``'s ``step`` (with its normalisation), update = ``PPO.train``, policy =
  the rest of the rollout (forward passes, buffer, callbacks);
- ``lean_ppo``: :func:`training.lean_ppo.train_lean_ppo` (1024 worlds by default, action history,
  disturbance estimate, asymmetric critic, violation penalty; its ``Timings``).

Run (about 2 minutes on the 2-core machine)::

    python bench/rl_throughput.py                      # FollowRandom-v0, prints a markdown table
    python bench/rl_throughput.py --lean-steps 262144 --worlds 2048 --json /tmp/rl_throughput.json

The machine's load average is printed with the table: other processes on the cores slow both loops.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads (see training.lean_ppo)

from stable_baselines3.common.vec_env import VecEnvWrapper  # noqa: E402

from training.config import default_config  # noqa: E402
from training.envs import make_vec_env  # noqa: E402
from training.lean_ppo import train_lean_ppo  # noqa: E402
from training.train import build_agent  # noqa: E402


class TimedVecEnv(VecEnvWrapper):
    """Adds the wall time of every ``step`` of the wrapped ``VecEnv`` to :attr:`seconds`."""

    def __init__(self, venv) -> None:
        super().__init__(venv)
        self.seconds = 0.0

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        t0 = time.perf_counter()
        out = self.venv.step_wait()
        self.seconds += time.perf_counter() - t0
        return out

    def step_async(self, actions) -> None:
        t0 = time.perf_counter()
        self.venv.step_async(actions)
        self.seconds += time.perf_counter() - t0


def bench_sb3(env_id: str, steps: int, threads: int, out: Path) -> dict:
    """SB3 PPO with the repository's defaults for ``env_id``: ``steps`` env steps after one warm-up rollout."""
    import torch

    cfg = default_config("ppo", env_id, total_timesteps=steps, eval_freq=0, checkpoint_freq=0, progress_bar=False,
                         out=str(out / "sb3"), torch_threads=threads)
    torch.set_num_threads(threads)
    venv = TimedVecEnv(make_vec_env(cfg))
    model = build_agent(cfg, venv)
    update_seconds = [0.0]
    train = model.train

    def timed_train() -> None:
        t0 = time.perf_counter()
        train()
        update_seconds[0] += time.perf_counter() - t0

    model.train = timed_train
    model.learn(total_timesteps=cfg.rollout_steps)  # warm-up
    venv.seconds, update_seconds[0] = 0.0, 0.0
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=True)
    wall = time.perf_counter() - t0
    done = cfg.planned_timesteps
    return {"loop": "sb3_ppo", "worlds": cfg.env.n_envs, "steps": done, "wall_s": wall, "steps_per_s": done / wall,
            "env_s": venv.seconds, "update_s": update_seconds[0], "policy_s": wall - venv.seconds - update_seconds[0],
            "torch_threads": threads}


def bench_lean(env_id: str, steps: int, worlds: int, threads: int, out: Path) -> dict:
    """The lean PPO's default config for ``env_id`` on ``worlds`` worlds: ``steps`` env steps after a warm-up."""
    def config(total: int, name: str):
        return default_config("lean_ppo", env_id, total_timesteps=total, eval_freq=0, progress_bar=False,
                              out=str(out / name), env__n_envs=worlds, torch_threads=threads)

    cfg = config(steps, "lean")
    train_lean_ppo(cfg.replace(total_timesteps=cfg.rollout_steps, out=str(out / "lean_warmup")))
    result = train_lean_ppo(cfg)
    t = result.timings
    return {"loop": "lean_ppo", "worlds": worlds, "steps": result.timesteps, "wall_s": result.wall_time,
            "steps_per_s": result.timesteps / result.wall_time, "env_s": t.env, "update_s": t.update,
            "policy_s": t.policy, "torch_threads": threads}


def markdown(rows: list[dict], load: tuple[float, float]) -> str:
    lines = ["| loop | worlds | torch threads | env steps | wall [s] | env steps/s | env | policy | update |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        share = {k: 100.0 * r[f"{k}_s"] / r["wall_s"] for k in ("env", "policy", "update")}
        lines.append(f"| {r['loop']} | {r['worlds']} | {r['torch_threads']} | {r['steps']} | {r['wall_s']:.1f} | "
                     f"{r['steps_per_s']:,.0f} | {share['env']:.0f} % | {share['policy']:.0f} % | "
                     f"{share['update']:.0f} % |")
    base = next((r for r in rows if r["loop"] == "sb3_ppo"), None)
    if base is not None:
        for r in rows:
            if r["loop"] != "sb3_ppo":
                lines.append(f"\n{r['loop']} ({r['worlds']} worlds): {r['steps_per_s'] / base['steps_per_s']:.1f}x "
                             "the SB3 PPO's env steps/s in this run")
    lines.append(f"\nload average (1 min) before / after: {load[0]:.2f} / {load[1]:.2f} on {os.cpu_count()} CPUs")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="UAVPerception/FollowRandom-v0")
    parser.add_argument("--sb3-steps", type=int, default=16_384, help="SB3 PPO env steps (whole rollouts of 4096)")
    parser.add_argument("--lean-steps", type=int, default=131_072, help="lean PPO env steps (whole rollouts)")
    parser.add_argument("--worlds", type=int, default=1024, help="the lean PPO's worlds")
    parser.add_argument("--threads", type=int, default=2, help="torch threads of the updates (both loops)")
    parser.add_argument("--json", default=None, help="also write the rows here")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        rows = [bench_sb3(args.env, args.sb3_steps, args.threads, Path(tmp)),
                bench_lean(args.env, args.lean_steps, args.worlds, args.threads, Path(tmp))]
    text = markdown(rows, (load_before, os.getloadavg()[0]))
    print(f"{args.env}\n\n{text}")
    if args.json:
        payload = {"env": args.env, "rows": rows, "load": [load_before, os.getloadavg()[0]]}
        Path(args.json).write_text(json.dumps(payload, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
