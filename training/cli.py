"""``uavpe``: train, evaluate, benchmark and sweep from the command line.

Examples::

    uavpe train --algo ppo --env UAVPerception/Follow-v0 --timesteps 1500000 --seed 0 --out runs/ppo
    uavpe train --algo sac --residual --env UAVPerception/FollowObstacles-v0 --timesteps 200000 --seed 0 \\
        --out runs/x
    uavpe evaluate --policy runs/x/best_model.zip --env UAVPerception/FollowObstacles-v0 --seeds 0:10 \\
        --out runs/x/eval
    uavpe benchmark --policy nmpc --policy geometric --policy residual=runs/x --env UAVPerception/Follow-v0 \\
        --seeds 0:10 --out results/benchmark
    uavpe sweep --algo ppo --env UAVPerception/Follow-v0 --seeds 0,1 --timesteps 20000 --out runs/sweep
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from .config import ALGOS, BASE_POLICIES


def _add_common_env(p: argparse.ArgumentParser, multiple: bool) -> None:
    if multiple:
        p.add_argument("--env", action="append", required=True, dest="envs",
                       help="env id (repeat for several), e.g. UAVPerception/Follow-v0")
    else:
        p.add_argument("--env", default="UAVPerception/Follow-v0", help="env id (default: %(default)s)")
    p.add_argument("--platform", default=None, help="platform preset (quad_x, quad_plus, hexa, tilted_hexa)")
    p.add_argument("--realism", default=None, help="'none' or 'robustness' (default: the id's)")
    p.add_argument("--env-kwargs", default=None, metavar="JSON",
                   help='extra gym.make kwargs as JSON, e.g. \'{"max_obstacles": 4}\'')


def _env_kwargs(args: argparse.Namespace) -> dict:
    kw = {}
    if args.env_kwargs is not None:
        try:
            kw = json.loads(args.env_kwargs)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--env-kwargs must be a JSON object (got {args.env_kwargs!r}): {exc}") from exc
        if not isinstance(kw, dict):
            raise ValueError(f"--env-kwargs must be a JSON object (got {args.env_kwargs!r})")
    if args.platform is not None:
        kw["platform"] = args.platform
    if args.realism is not None:
        kw["realism"] = args.realism
    return kw


def _parse_set(values: Sequence[str] | None) -> dict:
    out = {}
    for item in values or []:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set must look like field.path=value (got {item!r})")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        out[key.replace(".", "__")] = value
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="uavpe", description="Train, evaluate and benchmark policies on the "
                                     "uav-perception-env suite.")
    sub = parser.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train a PPO/SAC (or residual) agent", description="Train an agent; saves "
                       "final_model.zip, best_model.zip, the VecNormalize statistics, checkpoints, evaluations "
                       "and TensorBoard logs under --out.")
    t.add_argument("--algo", choices=ALGOS, default=None, help="algorithm (default: sac with --residual, else ppo)")
    t.add_argument("--residual", action="store_true", help="train a residual agent on top of --base")
    t.add_argument("--base", choices=BASE_POLICIES, default="nmpc", help="residual base policy (default: nmpc)")
    _add_common_env(t, multiple=False)
    t.add_argument("--timesteps", type=int, default=200_000, help="total env steps (default: %(default)s)")
    t.add_argument("--seed", type=int, default=0, help="seed (default: %(default)s)")
    t.add_argument("--out", required=True, help="output directory")
    t.add_argument("--n-envs", type=int, default=None, help="parallel worlds / workers (default: the config's)")
    t.add_argument("--eval-freq", type=int, default=None, help="evaluate every N env steps, 0 disables")
    t.add_argument("--eval-episodes", type=int, default=None, help="episodes per evaluation")
    t.add_argument("--hover-band", type=float, default=None, help="action band around hover (pure RL)")
    t.add_argument("--no-hover-band", action="store_true", help="act on the raw rotor commands (pure RL)")
    t.add_argument("--residual-scale", type=float, default=None, help="residual correction scale")
    t.add_argument("--max-episode-steps", type=int, default=None, help="shorter episodes for training")
    t.add_argument("--init-model", default=None, metavar="ZIP",
                   help="start from this saved model and its normalisation statistics (fine-tuning)")
    t.add_argument("--set", action="append", metavar="FIELD=VALUE",
                   help="override any config field, e.g. --set sac.batch_size=128 (repeatable)")
    t.add_argument("--no-progress", action="store_true", help="hide the progress bar")

    e = sub.add_parser("evaluate", help="evaluate one policy on seeded scenarios",
                       description="Evaluate one policy (a named one, see --policy, or a saved model) on the "
                       "seeded scenarios; writes episodes.csv and summary.{json,csv,md} under --out.")
    e.add_argument("--policy", required=True,
                   help="nmpc | nmpc_offset_free | nmpc_offset_free_view | geometric | hover | random | "
                        "a model .zip/run dir")
    _add_common_env(e, multiple=True)
    e.add_argument("--seeds", default="0:10", help="'0:10', '0,3,7' (default: %(default)s)")
    e.add_argument("--out", required=True, help="output directory")
    e.add_argument("--max-steps", type=int, default=None, help="cap episode length (quick checks)")

    b = sub.add_parser("benchmark", help="evaluate several policies on the same seeds, with intervals and plots",
                       description="Evaluate several policies on the same (env, seed) grid; writes episodes.csv, "
                       "summary.{json,csv,md} (IQM and 95%% stratified bootstrap CIs, differences to the "
                       "reference) and metrics.png under --out.")
    b.add_argument("--policy", action="append", required=True, dest="policies",
                   help="LABEL=SPEC or SPEC (repeat), SPEC as for evaluate")
    _add_common_env(b, multiple=True)
    b.add_argument("--seeds", default="0:10", help="'0:10', '0,3,7' (default: %(default)s)")
    b.add_argument("--out", required=True, help="output directory")
    b.add_argument("--reference", default=None, help="label of the reference policy (default: nmpc if given)")
    b.add_argument("--run", action="append", default=None, metavar="LABEL=RUN_DIR",
                   help="training run for learning_curves.png (repeat)")
    b.add_argument("--max-steps", type=int, default=None, help="cap episode length (quick checks)")
    b.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples (default: %(default)s)")

    r = sub.add_parser("report", help="rebuild summary tables and plots from an episodes.csv",
                       description="Re-aggregate an episodes.csv written by evaluate/benchmark (no rollouts): "
                       "summary.{json,csv,md} and metrics.png under --out.")
    r.add_argument("--episodes", required=True, help="episodes.csv from evaluate or benchmark")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--reference", default=None, help="label of the reference policy (default: nmpc if present)")
    r.add_argument("--title", default="Benchmark", help="markdown title")
    r.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples (default: %(default)s)")
    r.add_argument("--pool", action="append", default=[], metavar="LABEL=P1,P2,...",
                   help="add a policy made of several policies' episodes (e.g. one config's training seeds), "
                        "repeatable")

    s = sub.add_parser("sweep", help="train over seeds/configs with Ray Tune (optional extra 'ray')",
                       description="Grid of seeds (and optional config values) trained with Ray Tune; each trial "
                       "is one `uavpe train` run under --out.")
    s.add_argument("--algo", choices=ALGOS, default="ppo")
    s.add_argument("--residual", action="store_true")
    s.add_argument("--base", choices=BASE_POLICIES, default="nmpc")
    s.add_argument("--env", default="UAVPerception/Follow-v0")
    s.add_argument("--seeds", default="0,1", help="seeds of the grid (default: %(default)s)")
    s.add_argument("--timesteps", type=int, default=100_000)
    s.add_argument("--grid", action="append", metavar="FIELD=V1,V2",
                   help="grid over a config field, e.g. --grid ppo.learning_rate=1e-4,3e-4 (repeatable)")
    s.add_argument("--num-cpus", type=int, default=2, help="CPUs Ray may use (default: %(default)s)")
    s.add_argument("--out", required=True)
    return parser


def _cmd_train(args: argparse.Namespace) -> int:
    from .config import default_config
    from .train import train

    algo = args.algo or ("sac" if args.residual else "ppo")
    overrides = _parse_set(args.set)
    overrides.update(total_timesteps=args.timesteps, seed=args.seed, out=args.out,
                     progress_bar=not args.no_progress)
    if args.n_envs is not None:
        overrides["env__n_envs"] = args.n_envs
    if args.eval_freq is not None:
        overrides["eval_freq"] = args.eval_freq
    if args.eval_episodes is not None:
        overrides["eval_episodes"] = args.eval_episodes
    if args.no_hover_band:
        overrides["env__hover_band"] = None
    elif args.hover_band is not None:
        overrides["env__hover_band"] = args.hover_band
    if args.residual_scale is not None:
        overrides["residual__scale"] = args.residual_scale
    if args.max_episode_steps is not None:
        overrides["env__max_episode_steps"] = args.max_episode_steps
    if args.init_model is not None:
        overrides["init_model"] = args.init_model
    cfg = default_config(algo, args.env, residual=args.residual, base=args.base, **overrides)
    cfg.env.env_kwargs.update(_env_kwargs(args))
    from .envs import env_spec_kwargs

    env_spec_kwargs(cfg.env.env_id)
    result = train(cfg)
    print(f"saved {result.final_model} ({result.timesteps} steps, {result.wall_time:.0f} s)"
          + (f"; best {result.best_model}" if result.best_model else ""))
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from .benchmark import parse_seeds
    from .evaluate import evaluate, summarize
    from .report import summary_markdown, write_episodes_csv, write_summary

    episodes = evaluate(args.policy, args.envs, parse_seeds(args.seeds), env_kwargs=_env_kwargs(args),
                        max_steps=args.max_steps, progress=True)
    summary = summarize(episodes)
    out = Path(args.out)
    write_episodes_csv(episodes, out / "episodes.csv")
    write_summary(summary, out, title=f"Evaluation of {args.policy}")
    print(summary_markdown(summary, title=f"Evaluation of {args.policy}"))
    return 0


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from .benchmark import parse_policy_specs, parse_seeds, run_benchmark
    from .report import summary_markdown

    runs = {}
    for item in args.run or []:
        label, sep, d = item.partition("=")
        if not sep:
            raise ValueError(f"--run must look like LABEL=RUN_DIR (got {item!r})")
        runs[label] = d
    policies = parse_policy_specs(args.policies)
    if args.reference is not None and args.reference not in policies:
        raise ValueError(f"--reference must be one of the policy labels {list(policies)} (got {args.reference!r})")
    _, summary = run_benchmark(policies, args.envs, parse_seeds(args.seeds), args.out, reference=args.reference,
                               env_kwargs=_env_kwargs(args), run_dirs=runs or None, max_steps=args.max_steps,
                               n_resamples=args.resamples)
    print(summary_markdown(summary))
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from .evaluate import episodes_from_rows, pool_policies, summarize
    from .report import plot_metric_bars, read_episodes_csv, summary_markdown, write_summary

    path = Path(args.episodes)
    if not path.is_file():
        raise ValueError(f"--episodes must be an episodes.csv file (no file at {path})")
    episodes = episodes_from_rows(read_episodes_csv(path))
    for spec in args.pool:
        label, sep, members = spec.partition("=")
        if not sep or not label:
            raise ValueError(f"--pool must look like LABEL=P1,P2 (got {spec!r})")
        episodes += pool_policies(episodes, label, [m for m in members.split(",") if m])
    reference = args.reference
    if reference is None and any(e.policy == "nmpc" for e in episodes):
        reference = "nmpc"
    summary = summarize(episodes, reference=reference, n_resamples=args.resamples)
    write_summary(summary, args.out, title=args.title)
    plot_metric_bars(summary, Path(args.out) / "metrics.png")
    print(summary_markdown(summary, title=args.title))
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .benchmark import parse_seeds
    from .sweep import run_sweep

    grid = {}
    for item in args.grid or []:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ValueError(f"--grid must look like field.path=v1,v2 (got {item!r})")
        grid[key] = [json.loads(v) if v.strip()[:1] in "-0123456789[{tfn\"" else v for v in raw.split(",")]
    results = run_sweep(args.algo, args.env, parse_seeds(args.seeds), args.timesteps, args.out, grid=grid,
                        residual=args.residual, base=args.base, num_cpus=args.num_cpus)
    for r in results:
        print(json.dumps(r))
    return 0


COMMANDS = {"train": _cmd_train, "evaluate": _cmd_evaluate, "benchmark": _cmd_benchmark, "report": _cmd_report,
            "sweep": _cmd_sweep}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``uavpe`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command in ("evaluate", "benchmark"):
        import torch

        torch.set_num_threads(1)  # one decision at a time: small MLPs gain nothing from threads
    try:
        return COMMANDS[args.command](args)
    except ValueError as exc:
        parser.exit(2, f"uavpe {args.command}: error: {exc}\n")
    return 1


if __name__ == "__main__":
    sys.exit(main())
