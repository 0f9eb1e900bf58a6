"""Record NMPC closed loops bit for bit, and compare two recordings (a change that must not move any action).

    python bench/nmpc_bit_check.py record /tmp/branch.npz                   # this checkout
    python bench/nmpc_bit_check.py record /tmp/main.npz --root /work/main  # another checkout's controllers
    python bench/nmpc_bit_check.py compare /tmp/main.npz /tmp/branch.npz

Recorded: full episodes of ``NMPCPolicy`` on FollowObstacles-v0 (seed 0) and FollowObstaclesRandom-v0 (seeds 15,
with ``recover`` steps and capped QPs, and 3), one on FollowObstacles-v0 (seed 1) with the QP capped at 2
iterations and a residual above 1e-3 refused (the ``shifted``, ``hover`` and ``reinitialise`` rungs), and 16
worlds of FollowObstaclesRandom-v0 through ``BatchNMPCPolicy`` (2 threads, autoresets, 120 steps). Per step: the
action's bytes, and from ``last_info`` the status, fallback rung, plan check, QP and SQP iterations, primal
residual (``repr``), message, fault and a hash of the predicted states' bytes. ``compare`` exits 1 unless every
entry is the same to the byte.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

# (env id, seed, capped): "capped" runs the QP with max_iter 2 and accepts a residual up to 1e-3 only, so that
# refused QPs walk the fallback ladder (shifted, hover, reinitialise)
EPISODES = (("UAVPerception/FollowObstacles-v0", 0, False), ("UAVPerception/FollowObstaclesRandom-v0", 15, False),
            ("UAVPerception/FollowObstaclesRandom-v0", 3, False), ("UAVPerception/FollowObstacles-v0", 1, True))
BATCH_ENV, BATCH_WORLDS, BATCH_STEPS, BATCH_SEED = "UAVPerception/FollowObstaclesRandom-v0", 16, 120, 7


def _row(info: dict) -> list:
    return [info["status"], info["fallback"], info.get("plan_check", ""), info["qp_iterations"],
            info["sqp_iterations"], repr(info["primal_residual"]), info["message"], info.get("fault", ""),
            hashlib.sha1(np.ascontiguousarray(info["predicted_states"]).tobytes()).hexdigest()]


def record(out: Path, root: Path) -> None:
    sys.path.insert(0, str(root.resolve()))  # that checkout, not the installed one
    import gymnasium as gym

    import controllers
    import uav_perception_env  # noqa: F401
    from controllers import BatchNMPCPolicy, NMPCConfig, NMPCPolicy, RTIOptions
    from controllers.riccati import RiccatiSettings

    if not Path(controllers.__file__).resolve().is_relative_to(root.resolve()):
        raise SystemExit(f"imported {controllers.__file__}, not the checkout {root}")

    rec = {}
    capped = NMPCConfig(rti=RTIOptions(riccati=RiccatiSettings(max_iter=2), accept_primal_residual=1e-3))
    for env_id, seed, cap in EPISODES:
        env = gym.make(env_id)
        policy = NMPCPolicy.from_env(env, capped if cap else None)
        obs, info = env.reset(seed=seed)
        policy.reset(info)
        actions, rows = [], []
        while True:
            action, _ = policy.predict(obs)
            actions.append(action)
            rows.append(_row(policy.last_info))
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        env.close()
        name = f"{env_id}:{seed}{':capped' if cap else ''}"
        rec[f"{name}:actions"] = np.array(actions)
        rec[f"{name}:info"] = np.array(json.dumps(rows))
        print(f"{name}: {len(actions)} steps, rungs {sorted({r[1] for r in rows})}, statuses "
              f"{sorted({r[0] for r in rows})}", flush=True)
    vec = gym.make_vec(BATCH_ENV, num_envs=BATCH_WORLDS, vectorization_mode="vector_entry_point")
    with BatchNMPCPolicy.from_env(vec, threads=2) as batch:
        obs, infos = vec.reset(seed=BATCH_SEED)
        batch.reset(infos)
        done = np.zeros(BATCH_WORLDS, dtype=bool)
        actions, rows = [], []
        for _ in range(BATCH_STEPS):
            action, _ = batch.predict(obs, episode_start=done)
            actions.append(action)
            rows.append([_row(info) for info in batch.last_info])
            obs, _, terminated, truncated, infos = vec.step(action)
            done = terminated | truncated
    vec.close()
    rec["batch:actions"] = np.array(actions)
    rec["batch:info"] = np.array(json.dumps(rows))
    print(f"{BATCH_WORLDS} worlds: {BATCH_STEPS} steps, rungs {sorted({r[1] for rr in rows for r in rr})}")
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, **rec)


def compare(a_path: Path, b_path: Path) -> bool:
    a, b = np.load(a_path), np.load(b_path)
    same_all = sorted(a.files) == sorted(b.files)
    for key in sorted(set(a.files) | set(b.files)):
        x, y = (a[key] if key in a.files else None), (b[key] if key in b.files else None)
        same = x is not None and y is not None and x.dtype == y.dtype and x.shape == y.shape \
            and x.tobytes() == y.tobytes()
        same_all &= same
        print(f"{key:55s} {'bit-identical' if same else 'DIFFERENT'}")
    print("ALL BIT-IDENTICAL" if same_all else "MISMATCH")
    return same_all


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("out", type=Path)
    rec.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent,
                     help="the checkout whose controllers are recorded (default: this one)")
    cmp = sub.add_parser("compare")
    cmp.add_argument("a", type=Path)
    cmp.add_argument("b", type=Path)
    args = parser.parse_args(argv)
    if args.command == "record":
        record(args.out, args.root)
        return 0
    return 0 if compare(args.a, args.b) else 1


if __name__ == "__main__":
    sys.exit(main())
