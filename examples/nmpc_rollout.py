"""NMPC rollout of UAVPerception/FollowObstacles-v0 (thesis fig. 5.4-5.6): plots and metrics.

    python examples/nmpc_rollout.py --out results/nmpc_rollout

writes trajectory_3d.png, trajectory_2d.png, distances.png, rotor_rates.png, slacks.png,
metrics.json and metrics.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import gymnasium as gym

import uav_perception_env  # noqa: F401  (registers the ids)
from controllers import NMPCPolicy
from controllers import plotting as plots
from controllers.rollout import run_episode


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="UAVPerception/FollowObstacles-v0")
    parser.add_argument("--platform", default="quad_x", help="quad_x, quad_plus, hexa or tilted_hexa")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=None, help="stop early (small budget)")
    parser.add_argument("--horizon", type=int, default=50, help="N shooting intervals")
    parser.add_argument("--out", type=Path, default=Path("results/nmpc_rollout"))
    return parser.parse_args(argv)


def say(message: str) -> None:
    """Progress on stderr (the metrics table goes to stdout)."""
    print(f"nmpc_rollout: {message}", file=sys.stderr, flush=True)


def warm_up_kernels(env_id: str, platform: str, seed: int) -> None:
    """Reset and step a throwaway env, so that the simulator's kernels are compiled (or loaded from the
    cache) here, while the NMPC's C compiles in gcc subprocesses on the other core; the kernels are
    shared by the process, the episode's env starts from its own reset."""
    env = gym.make(env_id, platform=platform)
    env.reset(seed=seed)
    env.step(env.action_space.sample() * 0.0)
    env.close()


def main(argv=None) -> dict:
    args = parse_args(argv)
    start = time.perf_counter()
    env = gym.make(args.env_id, platform=args.platform)
    say("building the NMPC (CasADi model, generated C compiled with gcc on the first run, then cached) while "
        "the simulator's kernels load (compiled on the first run) ...")
    with ThreadPoolExecutor(1, thread_name_prefix="nmpc-build") as pool:
        building = pool.submit(NMPCPolicy.from_env, env, horizon=args.horizon)
        warm_up_kernels(args.env_id, args.platform, args.seed)
        policy = building.result()
    say(f"NMPC and simulator ready after {time.perf_counter() - start:.1f} s; running the episode ...")
    rec = run_episode(env, policy, seed=args.seed, max_steps=args.max_steps)
    env.close()
    say(f"{len(rec.positions)} steps after {time.perf_counter() - start:.1f} s; writing the figures to {args.out}")
    camera = env.unwrapped.camera
    d_min = rec.scenario.d_min
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    title = f"{args.env_id.split('/')[-1]} ({args.platform})"
    plots.trajectory_3d(rec, camera, out / "trajectory_3d.png", f"fig. 5.4: {title}, among obstacles")
    plots.trajectory_2d(rec, camera, out / "trajectory_2d.png", f"fig. 5.4: {title}, top view")
    plots.distances(rec, out / "distances.png", d_min, f"fig. 5.5: {title}, distances to the obstacles and the target")
    plots.rotor_rates(rec, out / "rotor_rates.png", env.unwrapped.platform,
                      f"fig. 5.6: {title}, rotor rates and their derivatives")
    plots.slacks(rec, out / "slacks.png", f"{title}: slack variables of the first stage")
    metrics = {"env_id": args.env_id, "platform": args.platform, "seed": args.seed, "horizon": args.horizon,
               "d_min": d_min, **rec.metrics()}
    plots.write_metrics(out, metrics, f"NMPC rollout: {args.env_id} ({args.platform})")
    print((out / "metrics.md").read_text())
    return metrics


if __name__ == "__main__":
    main()
