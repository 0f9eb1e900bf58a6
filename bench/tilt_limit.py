"""What a soft tilt limit in the OCP (``OCPOptions.max_tilt``) costs the NMPC and what it saves.

1. The thesis's NMPC and ``nmpc_offset_free_view`` with and without the limit on FollowRandom-v0
   (default seeds 0-49): IQM in view, distance error, violation fraction, episodes ended early.
2. The committed residual agents' episodes that ended in a flip (``crash``: tilt past 90 degrees),
   replayed with the limit added to the agent's base NMPC only (the agent is unchanged).

Usage::

    python bench/tilt_limit.py                     # 45 degrees, seeds 0-49, then the flips
    python bench/tilt_limit.py --degrees 30 --seeds 10 --skip-flips
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from controllers import NMPCConfig, NMPCPolicy
from training.agents import AgentPolicy
from training.config import NMPC_BASES, TrainConfig
from training.evaluate import evaluate, iqm

ENV_ID = "UAVPerception/FollowRandom-v0"
RUNS = Path(__file__).resolve().parents[1] / "results" / "training_runs"
# (model, scenario seed): the committed models' flips on FollowRandom-v0
FLIPS = [("res_sac_fr_ofv_s1/best_model.zip", 46), ("res_sac_fr_of_s0/final_model.zip", 18),
         ("res_sac_fr_of_s0/final_model.zip", 37), ("res_sac_fr_of_s0/best_model.zip", 1)]


def nmpc_factory(name: str, max_tilt: float | None):
    """``env -> NMPCPolicy``: the NMPC base ``name`` (``training.config.NMPC_BASES``) with an optional tilt
    limit [rad]."""
    offset_free, weights = NMPC_BASES[name]

    def make(env):
        kw = {"max_tilt": max_tilt}
        if weights is not None:
            kw["weights"] = weights
        return NMPCPolicy.from_env(env, NMPCConfig(disturbance_observer=offset_free), **kw)

    return make


def agent_factory(model: Path, max_tilt: float | None):
    """``env -> AgentPolicy`` whose base NMPC (the one it was trained on) gets ``max_tilt`` (``None``: as trained)."""
    base_name = TrainConfig.load(model.parent / "config.json").residual.base

    def make(env):
        base = nmpc_factory(base_name, max_tilt)(env) if max_tilt is not None else None
        return AgentPolicy(model, env, base=base)

    return make


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--degrees", type=float, default=45.0, help="tilt limit [deg] (default: %(default)s)")
    parser.add_argument("--seeds", type=int, default=50, help="scenario seeds 0..n-1 (default: %(default)s)")
    parser.add_argument("--skip-flips", action="store_true", help="only part 1")
    args = parser.parse_args()
    limit = float(np.radians(args.degrees))

    print(f"{ENV_ID}, seeds 0-{args.seeds - 1}, tilt limit {args.degrees:g} deg")
    print(f"{'policy':>34} {'in view':>8} {'dist err':>8} {'violations':>10} {'ended early':>11}")
    for name in ("nmpc", "nmpc_offset_free_view"):
        for max_tilt in (None, limit):
            label = name if max_tilt is None else f"{name} + tilt limit"
            eps = evaluate(nmpc_factory(name, max_tilt), [ENV_ID], range(args.seeds), label=label,
                           progress=True)
            print(f"{label:>34} {iqm(np.array([e.in_view_fraction for e in eps])):8.3f} "
                  f"{iqm(np.array([e.distance_error for e in eps])):8.3f} "
                  f"{iqm(np.array([e.constraint_violation_fraction for e in eps])):10.4f} "
                  f"{sum(e.termination_reason != '' for e in eps):11d}")
    if args.skip_flips:
        return
    print("\nflipped residual episodes, base without / with the tilt limit")
    for model, seed in FLIPS:
        for max_tilt in (None, limit):
            (e,) = evaluate(agent_factory(RUNS / model, max_tilt), [ENV_ID], [seed])
            print(f"{model:>36} seed {seed:2d} {'limit' if max_tilt else 'as trained':>10}: "
                  f"{e.termination_reason or 'flew the episode'} at step {e.steps}, in view {e.in_view_fraction:.3f}, "
                  f"distance error {e.distance_error:.2f} m")


if __name__ == "__main__":
    main()
