"""``uavpe``: train, evaluate, benchmark and sweep from the command line.

Examples::

    uavpe train --algo ppo --env UAVPerception/Follow-v0 --timesteps 1500000 --seed 0 --out runs/ppo
    uavpe train --algo sac --residual --env UAVPerception/FollowObstacles-v0 --timesteps 200000 --seed 0 \\
        --out runs/x
    uavpe train --algo sac --nmpc-params --base nmpc_offset_free_view --env UAVPerception/FollowRandom-v0 \\
        --timesteps 24000 --seed 0 --out runs/params
    uavpe evaluate --policy runs/x/best_model.zip --env UAVPerception/FollowObstacles-v0 --seeds 0:10 \\
        --out runs/x/eval
    uavpe benchmark --policy nmpc --policy geometric --policy residual=runs/x --env UAVPerception/Follow-v0 \\
        --seeds 0:10 --out results/benchmark
    uavpe sweep --algo ppo --env UAVPerception/Follow-v0 --seeds 0,1 --timesteps 20000 --out runs/sweep
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from .config import ALGOS, BASE_POLICIES, parse_field
from .distributed import MissingExtraError

RAY_HELP = ("run on Ray: a new local Ray without ADDRESS (or the cluster in $RAY_ADDRESS if set), the cluster "
            "at ADDRESS ('auto', 'ray://head:10001', ...) with one")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``uavpe train: error: ...``, exit code 2), no usage dump."""

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def split_pair(text: str, metavar: str) -> tuple[str, str]:
    """``"LABEL=VALUE"`` -> ``("LABEL", "VALUE")``, both non-empty, else an ``ArgumentTypeError``."""
    label, sep, value = text.partition("=")
    if not sep or not label.strip() or not value.strip():
        raise argparse.ArgumentTypeError(f"must look like {metavar} (got {text!r})")
    return label.strip(), value.strip()


def _split_values(text: str) -> list[str]:
    """Comma-separated values; commas inside brackets or braces (JSON lists, objects) do not split."""
    items, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    return [item.strip() for item in items]


def _set_item(text: str) -> tuple[str, Any]:
    """``--set FIELD=VALUE``: the field path and its value, parsed by the field's type."""
    path, raw = split_pair(text, "FIELD=VALUE (e.g. sac.batch_size=128)")
    try:
        return path, parse_field(path, raw)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _grid_item(text: str) -> tuple[str, list[Any]]:
    """``--grid FIELD=V1,V2``: the field path and its values, each parsed by the field's type."""
    path, raw = split_pair(text, "FIELD=V1,V2 (e.g. ppo.learning_rate=1e-4,3e-4)")
    values = _split_values(raw)
    if any(not v for v in values):
        raise argparse.ArgumentTypeError(f"{path}: empty value in {raw!r}")
    try:
        return path, [parse_field(path, v) for v in values]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _run_item(text: str) -> tuple[str, str]:
    return split_pair(text, "LABEL=RUN_DIR")


def _pool_item(text: str) -> tuple[str, list[str]]:
    label, members = split_pair(text, "LABEL=P1,P2,...")
    return label, [m for m in _split_values(members) if m]


def _base_item(text: str) -> tuple[str, str]:
    return split_pair(text, "LABEL=BASE")


def _policy_item(text: str) -> tuple[str, str]:
    """``--policy LABEL=SPEC`` or ``--policy SPEC`` (labelled by itself)."""
    if "=" not in text:
        if not text.strip():
            raise argparse.ArgumentTypeError("must be SPEC or LABEL=SPEC (got '')")
        return text.strip(), text.strip()
    return split_pair(text, "SPEC or LABEL=SPEC")


def _seeds(text: str) -> list[int]:
    from .benchmark import parse_seeds

    try:
        return parse_seeds(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _json_object(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"must be a JSON object (got {text!r}: {exc})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object (got {text!r})")
    return value


def _count(minimum: int) -> Any:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum} (got {text!r})") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum} (got {text!r})")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def _unique(pairs: Sequence[tuple[str, Any]] | None, option: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs or []:
        if key in out:
            raise ValueError(f"{option} {key} is given twice")
        out[key] = value
    return out


def _version() -> str:
    try:
        return metadata.version("uav-perception-env")
    except metadata.PackageNotFoundError:
        return "unknown (not installed: pip install -e .)"


def _add_common_env(p: argparse.ArgumentParser, multiple: bool) -> None:
    if multiple:
        p.add_argument("--env", action="append", required=True, dest="envs",
                       help="env id (repeat for several), e.g. UAVPerception/Follow-v0")
    else:
        p.add_argument("--env", default="UAVPerception/Follow-v0", help="env id (default: %(default)s)")
    p.add_argument("--platform", default=None, help="platform preset (quad_x, quad_plus, hexa, tilted_hexa)")
    p.add_argument("--realism", default=None, help="'none' or 'robustness' (default: the id's)")
    p.add_argument("--env-kwargs", default=None, metavar="JSON", type=_json_object,
                   help='extra gym.make kwargs as JSON, e.g. \'{"max_obstacles": 4}\'')


def _env_kwargs(args: argparse.Namespace) -> dict:
    kw = dict(args.env_kwargs or {})
    if args.platform is not None:
        kw["platform"] = args.platform
    if args.realism is not None:
        kw["realism"] = args.realism
    return kw


def _add_ray(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS", help=RAY_HELP)
    p.add_argument("--num-cpus", type=_count(1), default=None,
                   help="CPUs of a new local Ray (default: all); not with a cluster")


def _add_batch(p: argparse.ArgumentParser) -> None:
    p.add_argument("--worlds", type=_count(1), default=None,
                   help="episodes an NMPC-based policy (an NMPC, a residual agent on one) plays at once, its NMPCs "
                        "in one batch; 1: one after another (default: min(seeds, 8)); the same episodes either way")
    p.add_argument("--threads", type=_count(1), default=None,
                   help="threads of that batch (default: one per CPU)")


def _ray_options(args: argparse.Namespace):
    from .distributed import RayOptions

    return RayOptions(address=args.ray or None, num_cpus=args.num_cpus)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uavpe", description="Train, evaluate and benchmark policies on the "
                     "uav-perception-env suite.")
    parser.add_argument("--version", action="version", version=f"uavpe {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train a PPO/SAC (or residual) agent", description="Train an agent; saves "
                       "final_model.zip, best_model.zip, the VecNormalize statistics, checkpoints, evaluations "
                       "and TensorBoard logs under --out.")
    t.add_argument("--algo", choices=ALGOS, default=None,
                   help="ppo, sac (stable-baselines3) or lean_ppo (training.lean_ppo: torch PPO over many batched "
                        "worlds, action history, asymmetric critic; pure RL) (default: sac with --residual, else ppo)")
    t.add_argument("--residual", action="store_true", help="train a residual agent on top of --base")
    t.add_argument("--nmpc-params", action="store_true",
                   help="train SAC whose action is the NMPC's parameter vector, held params.hold control steps "
                        "(training.params; --base nmpc_offset_free_view)")
    t.add_argument("--base", choices=BASE_POLICIES, default="nmpc",
                   help="residual base policy, or the NMPC of --nmpc-params (nmpc_offset_free_view) "
                        "(default: nmpc)")
    _add_common_env(t, multiple=False)
    t.add_argument("--timesteps", type=_count(1), default=200_000,
                   help="env steps over all worlds, at least one rollout (PPO: n_steps x n_envs), rounded up to "
                        "whole rollouts (default: %(default)s)")
    t.add_argument("--seed", type=_count(0), default=0, help="seed (default: %(default)s)")
    t.add_argument("--out", required=True, help="output directory")
    t.add_argument("--n-envs", type=_count(1), default=None, help="parallel worlds / workers (default: the config's)")
    t.add_argument("--eval-freq", type=_count(0), default=None, help="evaluate every N env steps, 0 disables")
    t.add_argument("--eval-episodes", type=_count(1), default=None, help="episodes per evaluation")
    t.add_argument("--hover-band", type=float, default=None, help="action band around hover (pure RL)")
    t.add_argument("--no-hover-band", action="store_true", help="act on the raw rotor commands (pure RL)")
    t.add_argument("--residual-scale", type=float, default=None, help="residual correction scale")
    t.add_argument("--max-episode-steps", type=_count(1), default=None, help="shorter episodes for training")
    t.add_argument("--init-model", default=None, metavar="ZIP",
                   help="start from this saved model and its normalisation statistics (fine-tuning; lean_ppo: also "
                        "its optimiser and return statistics if saved, refused if its sizes differ from the env's)")
    t.add_argument("--set", action="append", type=_set_item, metavar="FIELD=VALUE", dest="overrides",
                   help="override any config field, e.g. --set sac.batch_size=128 (repeatable)")
    t.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    t.add_argument("--curriculum", default=None, metavar="JSON",
                   help="lean_ppo only: train through training.curriculum.CurriculumConfig's stages and survival "
                        "reward, its fields as JSON ('{}': the defaults)")
    t.add_argument("--max-seconds", type=float, default=None,
                   help="lean_ppo only: stop after the first rollout past this wall time [s]")

    e = sub.add_parser("evaluate", help="evaluate one policy on seeded scenarios",
                       description="Evaluate one policy (a named one, see --policy, or a saved model) on the "
                       "seeded scenarios; writes episodes.csv and summary.{json,csv,md} under --out.")
    e.add_argument("--policy", required=True,
                   help="nmpc | nmpc_offset_free | nmpc_offset_free_view | nmpc_schedule | geometric | hover | "
                        "random | a model .zip/run dir (residual, pure RL or --nmpc-params)")
    _add_common_env(e, multiple=True)
    e.add_argument("--seeds", type=_seeds, default="0:10", help="'0:10', '0,3,7' (default: %(default)s)")
    e.add_argument("--out", required=True, help="output directory")
    e.add_argument("--max-steps", type=_count(1), default=None, help="cap episode length (quick checks)")
    _add_batch(e)

    b = sub.add_parser("benchmark", help="evaluate several policies on the same seeds, with intervals and plots",
                       description="Evaluate several policies on the same (env, seed) grid; writes episodes.csv, "
                       "summary.{json,csv,md} (IQM and 95 % stratified bootstrap CIs, differences to the "
                       "reference) and metrics.png under --out.")
    b.add_argument("--policy", action="append", required=True, dest="policies", type=_policy_item,
                   help="LABEL=SPEC or SPEC (repeat), SPEC as for evaluate")
    _add_common_env(b, multiple=True)
    b.add_argument("--seeds", type=_seeds, default="0:10", help="'0:10', '0,3,7' (default: %(default)s)")
    b.add_argument("--out", required=True, help="output directory")
    b.add_argument("--reference", default=None, help="label of the reference policy (default: nmpc if given)")
    b.add_argument("--run", action="append", default=None, metavar="LABEL=RUN_DIR", type=_run_item, dest="runs",
                   help="training run for learning_curves.png (repeat)")
    b.add_argument("--max-steps", type=_count(1), default=None, help="cap episode length (quick checks)")
    b.add_argument("--resamples", type=_count(1), default=2000, help="bootstrap resamples (default: %(default)s)")
    _add_batch(b)
    _add_ray(b)

    r = sub.add_parser("report", help="rebuild summary tables and plots from an episodes.csv",
                       description="Re-aggregate an episodes.csv written by evaluate/benchmark (no rollouts): "
                       "summary.{json,csv,md} and metrics.png under --out.")
    r.add_argument("--episodes", required=True, help="episodes.csv from evaluate or benchmark")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--reference", default=None, help="label of the reference policy (default: nmpc if present)")
    r.add_argument("--title", default="Benchmark", help="markdown title")
    r.add_argument("--resamples", type=_count(1), default=2000, help="bootstrap resamples (default: %(default)s)")
    r.add_argument("--pool", action="append", default=None, metavar="LABEL=P1,P2,...", type=_pool_item,
                   dest="pools", help="add a policy made of several policies' episodes (e.g. one config's training "
                   "seeds), repeatable")
    r.add_argument("--base", action="append", default=None, metavar="LABEL=BASE", type=_base_item, dest="bases",
                   help="the policy LABEL (e.g. a residual agent, or a --pool of them) acts on BASE: a table of "
                   "LABEL minus BASE on the same scenarios, repeatable (benchmark finds its agents' bases itself)")

    s = sub.add_parser("sweep", help="train over seeds/configs with Ray Tune (optional extra 'ray')",
                       description="Grid of seeds (and optional config values) trained with Ray Tune, one CPU per "
                       "trial, on a local Ray or a cluster (--ray); each trial is one `uavpe train` run under "
                       "--out.")
    s.add_argument("--algo", choices=ALGOS, default="ppo")
    s.add_argument("--residual", action="store_true")
    s.add_argument("--base", choices=BASE_POLICIES, default="nmpc")
    s.add_argument("--env", default="UAVPerception/Follow-v0")
    s.add_argument("--seeds", type=_seeds, default="0,1", help="seeds of the grid (default: %(default)s)")
    s.add_argument("--timesteps", type=_count(1), default=100_000)
    s.add_argument("--grid", action="append", metavar="FIELD=V1,V2", type=_grid_item, dest="grids",
                   help="grid over a config field, e.g. --grid ppo.learning_rate=1e-4,3e-4 (repeatable)")
    s.add_argument("--set", action="append", type=_set_item, metavar="FIELD=VALUE", dest="overrides",
                   help="override a config field in every trial (repeatable)")
    s.add_argument("--out", required=True)
    _add_ray(s)
    return parser


def _cmd_train(args: argparse.Namespace) -> int:
    from .config import default_config
    from .envs import env_spec_kwargs
    from .train import train

    algo = args.algo or ("sac" if args.residual or args.nmpc_params else "ppo")
    overrides = {k.replace(".", "__"): v for k, v in _unique(args.overrides, "--set").items()}
    flags = {"env__n_envs": args.n_envs, "eval_freq": args.eval_freq, "eval_episodes": args.eval_episodes,
             "env__hover_band": args.hover_band, "residual__scale": args.residual_scale,
             "env__max_episode_steps": args.max_episode_steps, "init_model": args.init_model}
    overrides.update({k: v for k, v in flags.items() if v is not None})
    if args.no_hover_band:
        overrides["env__hover_band"] = None
    overrides.update(total_timesteps=args.timesteps, seed=args.seed, out=args.out, progress_bar=not args.no_progress)
    if args.nmpc_params and args.residual:
        raise ValueError("--nmpc-params and --residual are two kinds of agent: give one")
    cfg = default_config(algo, args.env, residual=args.residual, base=args.base, params=args.nmpc_params, **overrides)
    cfg.env.env_kwargs.update(_env_kwargs(args))
    env_spec_kwargs(cfg.env.env_id, cfg.env.env_kwargs)
    if cfg.init_model is not None and not Path(cfg.init_model).is_file():
        raise ValueError(f"--init-model must be a saved model .zip (no file at {cfg.init_model})")
    if cfg.planned_timesteps != cfg.total_timesteps:
        print(f"training {cfg.planned_timesteps} env steps: {cfg.total_timesteps} rounded up to whole rollouts of "
              f"{cfg.rollout_steps}", file=sys.stderr)
    if cfg.algo != "lean_ppo" and (args.curriculum is not None or args.max_seconds is not None):
        raise ValueError("--curriculum and --max-seconds need --algo lean_ppo")
    if cfg.algo == "lean_ppo" and (args.curriculum is not None or args.max_seconds is not None):
        return _train_lean(cfg, args)
    result = train(cfg)
    print(f"saved {result.final_model} ({result.timesteps} steps, {result.wall_time:.0f} s)"
          + (f"; best {result.best_model}" if result.best_model else ""))
    return 0


def _train_lean(cfg, args: argparse.Namespace) -> int:
    """``uavpe train --algo lean_ppo`` with ``--curriculum`` and/or ``--max-seconds``."""
    from .curriculum import CurriculumConfig
    from .lean_ppo import train_lean_ppo

    curriculum = None
    if args.curriculum is not None:
        fields = json.loads(args.curriculum)
        if not isinstance(fields, dict):
            raise ValueError(f"--curriculum must be a JSON object of CurriculumConfig fields (got {args.curriculum!r})")
        try:
            curriculum = CurriculumConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()})
        except TypeError as err:
            raise ValueError(f"--curriculum: {err}") from err
    result = train_lean_ppo(cfg, max_seconds=args.max_seconds, curriculum=curriculum)
    print(f"saved {Path(cfg.out) / 'final_model.zip'} ({result.timesteps} steps, {result.wall_time:.0f} s)")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from .agents import check_policy_spec
    from .envs import env_spec_kwargs
    from .evaluate import evaluate, summarize
    from .report import summary_markdown, write_episodes_csv, write_summary

    check_policy_spec(args.policy)
    for env_id in args.envs:
        env_spec_kwargs(env_id, _env_kwargs(args))
    episodes = evaluate(args.policy, args.envs, args.seeds, env_kwargs=_env_kwargs(args),
                        max_steps=args.max_steps, progress=True, worlds=args.worlds, threads=args.threads)
    summary = summarize(episodes)
    out = Path(args.out)
    write_episodes_csv(episodes, out / "episodes.csv")
    write_summary(summary, out, title=f"Evaluation of {args.policy}")
    print(summary_markdown(summary, title=f"Evaluation of {args.policy}"))
    return 0


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from .benchmark import run_benchmark
    from .report import summary_markdown

    policies = _unique(args.policies, "--policy")
    runs = _unique(args.runs, "--run")
    if args.reference is not None and args.reference not in policies:
        raise ValueError(f"--reference must be one of the policy labels {list(policies)} (got {args.reference!r})")
    ray_options = _ray_options(args) if args.ray is not None else None
    if ray_options is None and args.num_cpus is not None:
        raise ValueError("--num-cpus is for a local Ray: give --ray too")
    if ray_options is not None and (args.worlds is not None or args.threads is not None):
        raise ValueError("--worlds and --threads batch the episodes in this process; with --ray each task plays its "
                         "seeds one after another on its CPU")
    _, summary = run_benchmark(policies, args.envs, args.seeds, args.out, reference=args.reference,
                               env_kwargs=_env_kwargs(args), run_dirs=runs or None, max_steps=args.max_steps,
                               n_resamples=args.resamples, ray_options=ray_options, worlds=args.worlds,
                               threads=args.threads)
    print(summary_markdown(summary))
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from .evaluate import episodes_from_rows, pool_policies, summarize
    from .report import plot_metric_bars, read_episodes_csv, summary_markdown, write_summary

    path = Path(args.episodes)
    if not path.is_file():
        raise ValueError(f"--episodes must be an episodes.csv file (no file at {path})")
    try:
        episodes = episodes_from_rows(read_episodes_csv(path))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"--episodes must be an episodes.csv written by evaluate or benchmark ({path}: "
                         f"{type(exc).__name__}: {exc})") from None
    for label, members in _unique(args.pools, "--pool").items():
        episodes += pool_policies(episodes, label, members)
    reference = args.reference
    if reference is None and any(e.policy == "nmpc" for e in episodes):
        reference = "nmpc"
    summary = summarize(episodes, reference=reference, n_resamples=args.resamples,
                        bases=_unique(args.bases, "--base"))
    write_summary(summary, args.out, title=args.title)
    plot_metric_bars(summary, Path(args.out) / "metrics.png")
    print(summary_markdown(summary, title=args.title))
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import run_sweep

    fixed = {k.replace(".", "__"): v for k, v in _unique(args.overrides, "--set").items()}
    results = run_sweep(args.algo, args.env, args.seeds, args.timesteps, args.out, grid=_unique(args.grids, "--grid"),
                        residual=args.residual, base=args.base, ray_options=_ray_options(args), **fixed)
    for r in results:
        print(json.dumps(r))
    return 0


COMMANDS = {"train": _cmd_train, "evaluate": _cmd_evaluate, "benchmark": _cmd_benchmark, "report": _cmd_report,
            "sweep": _cmd_sweep}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``uavpe`` console script.

    Bad input (an unknown field, a value of the wrong type or out of range, a missing file) ends
    with one line naming it and exit code 2; a missing optional dependency with one line and 1.
    """
    # Passive OpenMP waits (before torch loads): spinning threads stall small networks on a busy machine
    # (see training.lean_ppo).
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command in ("evaluate", "benchmark"):
        import torch

        torch.set_num_threads(1)  # one decision at a time: small MLPs gain nothing from threads
    try:
        return COMMANDS[args.command](args)
    except ValueError as exc:
        parser.exit(2, f"uavpe {args.command}: error: {exc}\n")
    except MissingExtraError as exc:
        parser.exit(1, f"uavpe {args.command}: error: {exc}\n")
    return 1


if __name__ == "__main__":
    sys.exit(main())
