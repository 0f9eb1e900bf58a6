"""Why the model error belongs in the NMPC's model, not on its action.

Compares, on the same seeded scenarios of a randomized env under model mismatch:

- ``nmpc``: the thesis's NMPC;
- ``nmpc_offset_free``: the NMPC with the :class:`~controllers.disturbance.ModelErrorObserver`
  estimate in its prediction model (``NMPCConfig(disturbance_observer=True)``);
- ``action_feedforward_<gain>``: the thesis's NMPC plus a classical disturbance-observer
  feedforward on its action: the rotor-rate command is raised so that the rotors' extra wrench
  cancels ``gain`` times the :class:`~controllers.disturbance.DisturbanceObserver` estimate
  (force along the body axes the allocation can produce, torque J d_w; allocation pseudo-inverse).

The feedforward is what a residual correction of the NMPC's action would have to learn to cancel
the mismatch. The NMPC measures the rotor rates (gamma is part of its state, eq. 4.7), so it
sees the extra command as rotors running faster than it planned and works against it.

Usage::

    python bench/action_feedforward.py                       # FollowRandom-v0, seeds 0-19, gains 1.0 and 0.5
    python bench/action_feedforward.py --seeds 8 --gains 1.0 --env UAVPerception/TrackTrajectoryRandom-v0
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

from controllers import NMPCPolicy
from controllers.disturbance import DisturbanceObserver
from training.evaluate import evaluate
from uav_perception_env.geometry import rotate_inverse
from uav_perception_env.spaces import rate_action, rate_command


class ActionFeedforward:
    """The thesis's NMPC with a disturbance-cancelling rotor command added (see the module docstring)."""

    def __init__(self, env: gym.Env, gain: float) -> None:
        base = env.unwrapped
        self.nmpc = NMPCPolicy.from_env(env)
        self.platform, self.layout = base.platform, base.observation_layout
        self.observer = DisturbanceObserver(self.platform, self.layout, base.sim_config.control_period)
        self.gain = float(gain)
        allocation = self.platform.allocation_matrix
        self.rows = slice(0, 6) if self.platform.is_fully_actuated else slice(2, 6)
        self.pinv = np.linalg.pinv(allocation[self.rows])
        self.first = True

    def reset(self, info: dict | None = None) -> None:
        self.nmpc.reset(info)
        self.first = True

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        action, _ = self.nmpc.predict(obs)
        d = self.observer.reset(obs) if self.first else self.observer.update(obs)
        self.first = False
        pf = self.platform
        force_body = rotate_inverse(*self.layout.own_state(obs)[3:7], *(-pf.mass * d[:3]))
        wrench = np.r_[np.array(force_body), -pf.inertia @ d[3:]]
        extra_gamma = self.gain * self.pinv @ wrench[self.rows]
        gamma = np.clip(rate_command(pf, action) ** 2 + extra_gamma, pf.omega_min**2, pf.omega_max**2)
        return np.clip(rate_action(pf, np.sqrt(gamma)), -1.0, 1.0).astype(np.float32), None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="UAVPerception/FollowRandom-v0")
    parser.add_argument("--seeds", type=int, default=20, help="scenario seeds 0..n-1 (default: %(default)s)")
    parser.add_argument("--gains", type=float, nargs="+", default=[1.0, 0.5])
    args = parser.parse_args()

    policies = {"nmpc": "nmpc", "nmpc_offset_free": "nmpc_offset_free"}
    for gain in args.gains:
        policies[f"action_feedforward_{gain:g}"] = lambda env, g=gain: ActionFeedforward(env, g)
    print(f"{args.env}, seeds 0-{args.seeds - 1}: means over the episodes")
    print(f"{'policy':>24} {'terminated':>10} {'in view':>8} {'dist err':>8} {'track err':>9} {'violations':>10}")
    for label, policy in policies.items():
        episodes = evaluate(policy, [args.env], range(args.seeds), label=label, progress=True)
        ended = np.mean([e.termination_reason != "" for e in episodes])
        mean = {k: np.mean([getattr(e, k) for e in episodes]) for k in
                ("in_view_fraction", "distance_error", "tracking_error", "constraint_violation_fraction")}
        print(f"{label:>24} {ended:10.2f} {mean['in_view_fraction']:8.3f} {mean['distance_error']:8.3f} "
              f"{mean['tracking_error']:9.3f} {mean['constraint_violation_fraction']:10.3f}")


if __name__ == "__main__":
    main()
