"""Per-step trace of one NMPC episode on a randomized id: the plan, the slacks and the plant before an early end.

Prints one line every ``--every`` steps (and every step of the last ``--tail`` before the end, and every step the
arena check refused): position, speed,
body rates, tilt, the true distances to the target and the nearest obstacle, the predicted plan's end (x_N: its
distance from the arena's walls, from the target, its speed and tilt), the largest slack of each soft constraint over
the horizon, the QP status, iterations, the fallback rung and the plan check, and the disturbance estimate (theta, the
thrust factor, for the offset-free NMPC). Builds the policy as ``bench/nmpc_robustness.py`` does.

Usage::

    python results/nmpc_robustness/trace_arena_exit.py --seed 280 --nmpc nmpc --terminal-velocity 10
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.nmpc_robustness import make_policy  # noqa: E402
from training.config import NMPC_BASES  # noqa: E402
from uav_perception_env.state import QUAT, RATE, VEL  # noqa: E402


def tilt_deg(q: np.ndarray) -> np.ndarray:
    """Tilt from level [deg] of quaternions (..., 4) (w, x, y, z)."""
    return np.degrees(np.arccos(np.clip(1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2), -1.0, 1.0)))


def yaw(q: np.ndarray) -> float:
    """Yaw [rad] of a quaternion (w, x, y, z) (ZYX Euler angles)."""
    w, x, y, z = q
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def trace(env_id: str, nmpc: str, seed: int, terminal_velocity: float | None, every: int, tail: int,
          plan_check: bool = True, **policy_kw) -> list[dict]:
    """Run the episode; return one dict per step (the printed columns)."""
    env = gym.make(env_id)
    policy = make_policy(env, nmpc, plan_check, terminal_velocity=terminal_velocity, **policy_kw)
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    scen = info["scenario"]
    lo, hi = np.asarray(scen.arena_low), np.asarray(scen.arena_high)
    names = policy.ocp.slack_names
    print(f"{env_id} {nmpc} seed {seed} terminal w_v {terminal_velocity}; plant {info['plant'].name} "
          f"mass {info['plant'].mass:.3f} (model {policy.platform.mass:.3f}); arena {tuple(lo)}..{tuple(hi)}; "
          f"{len(scen.obstacles)} obstacles; target's last knot {np.round(scen.target.positions[-1], 2)}")
    rows = []
    step, prev_cos_beta = 0, float("nan")
    while True:
        action, _ = policy.predict(obs)
        li = policy.last_info
        x0 = np.asarray(obs[:3], float)
        xs = li["predicted_states"]
        sl = li["slacks"]
        t = step * policy.config.control_period
        tgt, _, _ = scen.target.state(t)
        tgt = np.asarray(tgt).reshape(-1)[:3]
        obst = [np.asarray(o.state(t)[0]).reshape(-1)[:3] for o in scen.obstacles]
        d_obs = min((np.linalg.norm(x0 - o) for o in obst), default=np.inf)
        wall = lambda p: float(np.min(np.r_[p - lo, hi - p]))  # noqa: E731
        me = li.get("model_error")
        row = {
            "step": step, "x": x0.round(2), "speed": float(np.linalg.norm(obs[VEL])),
            "rate": float(np.max(np.abs(obs[RATE]))), "omega": np.asarray(obs[RATE], float).round(2),
            "yaw": float(np.degrees(yaw(np.asarray(obs[QUAT], float)))), "cos_beta": prev_cos_beta,
            "xN": xs[-1, :3].round(1), "tilt": float(tilt_deg(np.asarray(obs[QUAT], float))),
            "d_tgt": float(np.linalg.norm(x0 - tgt)), "d_obs": float(d_obs), "wall": wall(x0),
            "plan_wall": min(wall(p) for p in xs[:, :3]), "xN_d_tgt": float(np.linalg.norm(xs[-1, :3] - tgt)),
            "xN_speed": float(np.linalg.norm(xs[-1, VEL])), "plan_tilt": float(np.max(tilt_deg(xs[:, QUAT]))),
            "plan_rate": float(np.max(np.abs(xs[:, RATE]))),
            "slacks": {n: float(np.max(sl[:, i])) for i, n in enumerate(names) if np.max(sl[:, i]) > 1e-3},
            "status": li["status"], "it": li["qp_iterations"], "rung": li["fallback"], "check": li["plan_check"],
            "theta": None if me is None else float(np.asarray(me)[0]),
        }
        rows.append(row)
        obs, _, terminated, truncated, info = env.step(action)
        prev_cos_beta = float(info["cos_beta_tgt"])
        step += 1
        if terminated or truncated:
            break
    n = len(rows)
    for row in rows:
        if row["step"] % every == 0 or row["step"] >= n - tail or row["check"].startswith("stopping point"):
            slk = " ".join(f"{k}={v:.2f}" for k, v in row["slacks"].items())
            th = "" if row["theta"] is None else f" theta={row['theta']:+.3f}"
            print(f"{row['step']:4d} x={row['x']} |v|={row['speed']:5.2f} |w|={row['rate']:4.2f}"
                  f" tilt={row['tilt']:5.1f}"
                  f" w={row['omega']} yaw={row['yaw']:6.1f} cb={row['cos_beta']:5.2f}"
                  f" d_tgt={row['d_tgt']:5.2f} d_obs={row['d_obs']:5.2f} wall={row['wall']:5.2f} |"
                  f" plan: xN={row['xN']} wall={row['plan_wall']:5.2f} xN_dtgt={row['xN_d_tgt']:5.2f}"
                  f" |vN|={row['xN_speed']:5.2f}"
                  f" tilt<={row['plan_tilt']:5.1f} |w|<={row['plan_rate']:4.2f} | {row['status']} it={row['it']}"
                  f" {row['rung']} {row['check']}{th} | {slk}")
    end = info.get("termination_reason", "") if terminated else "truncated"
    print(f"end at step {n}: {end}")
    env.close()
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--id", default="UAVPerception/FollowObstaclesRandom-v0")
    parser.add_argument("--nmpc", default="nmpc", choices=sorted(NMPC_BASES))
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--terminal-velocity", type=float, default=None)
    parser.add_argument("--every", type=int, default=25, help="print every this many steps (default 25)")
    parser.add_argument("--tail", type=int, default=40, help="print each of the last this many steps (default 40)")
    parser.add_argument("--arena-check", type=float, default=None, metavar="A_B",
                        help="the opt-in arena check (PlanCheck.arena) with this deceleration [m/s^2]")
    parser.add_argument("--no-plan-check", action="store_true")
    args = parser.parse_args(argv)
    trace(args.id, args.nmpc, args.seed, args.terminal_velocity, args.every, args.tail, not args.no_plan_check,
          arena_deceleration=args.arena_check)


if __name__ == "__main__":
    main()
