"""The benchmark: several policies, the same seeded scenarios, one table with intervals.

:func:`run_benchmark` evaluates every policy with :func:`training.evaluate.evaluate` on
the same (env, seed) grid and writes under ``out``: ``episodes.csv``, ``summary.{json,csv,md}``
and ``metrics.png``; with ``run_dirs``, ``learning_curves.png`` too.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .evaluate import EpisodeMetrics, evaluate, summarize
from .report import plot_learning_curves, plot_metric_bars, write_episodes_csv, write_summary


def parse_policy_specs(specs: Sequence[str]) -> dict[str, str]:
    """``["nmpc", "sac=runs/x/best_model.zip"]`` -> ``{"nmpc": "nmpc", "sac": "runs/x/best_model.zip"}``."""
    out: dict[str, str] = {}
    for s in specs:
        label, _, spec = s.partition("=")
        if not spec:
            label, spec = s, s
        if not label or label in out:
            raise ValueError(f"policy labels must be non-empty and unique (got {s!r})")
        out[label] = spec
    if not out:
        raise ValueError("policy: give at least one policy spec")
    return out


def parse_seeds(text: str) -> list[int]:
    """``"0:10"`` (range), ``"0,3,7"`` or ``"5"`` -> list of seeds."""
    try:
        if ":" in text:
            lo, hi = (int(x) for x in text.split(":"))
            seeds = list(range(lo, hi))
        else:
            seeds = [int(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise ValueError(f"seeds must look like '0:10', '0,3,7' or '5' (got {text!r})") from exc
    if not seeds or any(s < 0 for s in seeds):
        raise ValueError(f"seeds must be a non-empty set of integers >= 0 (got {text!r})")
    return seeds


def run_benchmark(policies: dict[str, str], env_ids: Sequence[str], seeds: Sequence[int], out: str | Path,
                  reference: str | None = None, env_kwargs: dict[str, Any] | None = None,
                  run_dirs: dict[str, str | Path] | None = None, max_steps: int | None = None,
                  n_resamples: int = 2000, progress: bool = True, title: str = "Benchmark",
                  notes: str = "") -> tuple[list[EpisodeMetrics], dict[str, Any]]:
    """Evaluate, summarise and write everything; returns the episodes and the summary."""
    out = Path(out)
    episodes: list[EpisodeMetrics] = []
    for label, spec in policies.items():
        episodes += evaluate(spec, env_ids, seeds, label=label, env_kwargs=env_kwargs, max_steps=max_steps,
                             progress=progress)
    if reference is None and "nmpc" in policies:
        reference = "nmpc"
    summary = summarize(episodes, reference=reference, n_resamples=n_resamples)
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
