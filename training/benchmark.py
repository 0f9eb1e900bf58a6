"""The benchmark: several policies, the same seeded scenarios, one table with intervals.

:func:`run_benchmark` evaluates every policy with :func:`training.evaluate.evaluate` on
the same (env, seed) grid and writes under ``out``: ``episodes.csv``, ``summary.{json,csv,md}``
and ``metrics.png``; with ``run_dirs``, ``learning_curves.png`` too. With ``ray_options`` the
episodes run as Ray tasks (each a policy on one env and a contiguous block of seeds, one CPU
each), on a local Ray or a cluster; every episode depends on its seed only, so the episodes
are those of the serial run (up to the measured compute times). Without Ray, an NMPC-based
policy plays ``worlds`` seeds at once with its NMPCs batched over ``threads``
(:func:`training.evaluate.run_episodes_batched`), again the same episodes; a Ray task plays its
block one episode after another on its one CPU.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uav_perception_env.errors import ConfigError

from .distributed import RayOptions, ray_session
from .evaluate import EpisodeMetrics, evaluate, summarize
from .report import plot_learning_curves, plot_metric_bars, write_episodes_csv, write_summary


def parse_seeds(text: str) -> list[int]:
    """``"0:10"`` (range), ``"0,3,7"`` or ``"5"`` -> list of seeds."""
    try:
        if ":" in text:
            lo, hi = (int(x) for x in text.split(":"))
            seeds = list(range(lo, hi))
        else:
            seeds = [int(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise ConfigError(f"seeds must look like '0:10', '0,3,7' or '5' (got {text!r})") from exc
    if not seeds or any(s < 0 for s in seeds):
        raise ConfigError(f"seeds must be a non-empty set of integers >= 0 (got {text!r})")
    return seeds


def check_inputs(policies: dict[str, str], env_ids: Sequence[str], seeds: Sequence[int],
                 reference: str | None = None, env_kwargs: dict[str, Any] | None = None,
                 run_dirs: dict[str, str | Path] | None = None) -> None:
    """Raise :class:`ConfigError` for anything :func:`run_benchmark` would fail on after its rollouts:
    an unknown policy or env id, a model path without its run, a reference that is not a policy
    label, a run directory without evaluations."""
    from .agents import check_policy_spec
    from .envs import env_spec_kwargs
    from .train import evaluations_path

    if not policies:
        raise ConfigError("policies must name at least one policy")
    if not env_ids:
        raise ConfigError("env_ids must name at least one env")
    if not seeds:
        raise ConfigError("seeds must name at least one seed")
    for label, spec in policies.items():
        if not label:
            raise ConfigError(f"policy labels must be non-empty (got {label!r} for {spec!r})")
        check_policy_spec(spec)
    for env_id in env_ids:
        env_spec_kwargs(env_id, env_kwargs)
    if reference is not None and reference not in policies:
        raise ConfigError(f"reference must be one of the policy labels {list(policies)} (got {reference!r})")
    for label, run_dir in (run_dirs or {}).items():
        evaluations_path(run_dir, what=f"run {label!r}")


def _evaluate_block(spec: str, env_id: str, seeds: list[int], label: str, env_kwargs: dict[str, Any] | None,
                    max_steps: int | None) -> list[EpisodeMetrics]:
    """One Ray task: ``spec`` on ``env_id`` for a block of seeds, on one CPU thread."""
    import torch

    torch.set_num_threads(1)
    return evaluate(spec, [env_id], seeds, label=label, env_kwargs=env_kwargs, max_steps=max_steps, worlds=1)


def evaluate_on_ray(policies: dict[str, str], env_ids: Sequence[str], seeds: Sequence[int],
                    ray_options: RayOptions, env_kwargs: dict[str, Any] | None = None,
                    max_steps: int | None = None, progress: bool = True) -> list[EpisodeMetrics]:
    """The episodes of every (policy, env, seed) as Ray tasks, in the serial order (policy, env, seed).

    Each (policy, env) pair's seeds are split into as many contiguous blocks as the Ray has CPUs
    (one task, one env and one policy per block). Model paths are made absolute for the workers.
    """
    from .agents import NAMED_POLICIES

    specs = {label: spec if spec in NAMED_POLICIES else str(Path(spec).resolve()) for label, spec in policies.items()}
    with ray_session(ray_options) as ray:
        n_blocks = max(1, min(len(seeds), int(ray.cluster_resources().get("CPU", 1))))
        task = ray.remote(num_cpus=1)(_evaluate_block)
        refs = [task.remote(spec, env_id, [int(s) for s in block], label, env_kwargs, max_steps)
                for label, spec in specs.items() for env_id in env_ids
                for block in np.array_split(np.asarray(seeds), n_blocks) if block.size]
        if progress:
            from tqdm.auto import tqdm

            pending = list(refs)
            with tqdm(total=len(refs), desc="benchmark (ray tasks)", leave=False) as bar:
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    bar.update(len(done))
        return [e for block in ray.get(refs) for e in block]


def benchmarked_bases(policies: dict[str, str]) -> dict[str, str]:
    """Label -> label of its base, for every agent of ``policies`` (label -> spec) whose base policy
    (:func:`training.agents.policy_base`: a residual agent's NMPC, an NMPC-parameter agent's) is benchmarked
    beside it as a named policy: the pairs of the summary's "minus its base" table."""
    from .agents import policy_base

    named = {spec: label for label, spec in policies.items()}
    bases = {}
    for label, spec in policies.items():
        base = policy_base(spec)
        if base is not None and base in named:
            bases[label] = named[base]
    return bases


def run_benchmark(policies: dict[str, str], env_ids: Sequence[str], seeds: Sequence[int], out: str | Path,
                  reference: str | None = None, env_kwargs: dict[str, Any] | None = None,
                  run_dirs: dict[str, str | Path] | None = None, max_steps: int | None = None,
                  n_resamples: int = 2000, progress: bool = True, title: str = "Benchmark",
                  notes: str = "", ray_options: RayOptions | None = None, worlds: int | None = None,
                  threads: int | None = None) -> tuple[list[EpisodeMetrics], dict[str, Any]]:
    """Evaluate, summarise and write everything; returns the episodes and the summary.

    The inputs are checked first (:func:`check_inputs`); ``ray_options``: run the episodes on Ray
    (:func:`evaluate_on_ray`) instead of in this process; ``worlds``, ``threads``: the batched
    evaluation of NMPC-based policies in this process (:func:`training.evaluate.evaluate`).
    """
    check_inputs(policies, env_ids, seeds, reference, env_kwargs, run_dirs)
    out = Path(out)
    episodes: list[EpisodeMetrics] = []
    if ray_options is not None:
        episodes = evaluate_on_ray(policies, env_ids, seeds, ray_options, env_kwargs, max_steps, progress)
    else:
        for label, spec in policies.items():
            episodes += evaluate(spec, env_ids, seeds, label=label, env_kwargs=env_kwargs, max_steps=max_steps,
                                 progress=progress, worlds=worlds, threads=threads)
    if reference is None and "nmpc" in policies:
        reference = "nmpc"
    summary = summarize(episodes, reference=reference, n_resamples=n_resamples, bases=benchmarked_bases(policies))
    write_episodes_csv(episodes, out / "episodes.csv")
    write_summary(summary, out, title=title, notes=notes)
    plot_metric_bars(summary, out / "metrics.png")
    if run_dirs:
        # On one env, the non-learned policies' benchmark returns are the reference lines.
        from .agents import NAMED_POLICIES

        refs = {label: summary["policies"][label]["return"].point for label, spec in policies.items()
                if spec in NAMED_POLICIES and spec != "random"} if len(env_ids) == 1 else None
        plot_learning_curves(run_dirs, out / "learning_curves.png", references=refs)
    return episodes, summary
