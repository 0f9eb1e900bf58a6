"""Write evaluation results as CSV, JSON and markdown, and plot them.

- :func:`write_episodes_csv`: one row per (policy, env, seed) episode.
- :func:`write_summary`: ``summary.json`` (every interval), ``summary.csv`` (long format) and
  ``summary.md`` (one table per metric group, ``IQM [low, high]``, plus the differences to
  the reference policy, marked ``*`` where the 95 % interval excludes zero).
- :func:`plot_metric_bars`: one panel per metric, a bar per policy with its interval.
- :func:`plot_learning_curves`: evaluation return over training steps from ``eval/evaluations.npz``.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from .evaluate import METRICS, EpisodeMetrics, Interval

TABLE_METRICS = ("success", "terminated", "collision", "in_view_fraction", "min_obstacle_distance", "tracking_error",
                 "distance_error", "distance_error_late", "control_effort", "constraint_violation_fraction", "return",
                 "compute_ms")


def write_episodes_csv(episodes: Sequence[EpisodeMetrics], path: str | Path) -> Path:
    """Per-episode metrics, one row each."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [e.as_row() for e in episodes]
    if not rows:
        raise ValueError("episodes must not be empty")
    for row in rows:
        row.pop("terminated")  # derived from termination_reason
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def read_episodes_csv(path: str | Path) -> list[dict[str, Any]]:
    with Path(path).open() as f:
        return list(csv.DictReader(f))


def _fmt(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if math.isinf(x):
        return "inf"
    return f"{x:.{digits}g}" if abs(x) >= 1e3 else f"{x:.{digits}f}"


def format_interval(iv: Interval, digits: int = 3) -> str:
    if iv.n == 0 or math.isnan(iv.point):
        return "n/a"
    if iv.n == 1:  # one value: no interval
        return _fmt(iv.point, digits)
    return f"{_fmt(iv.point, digits)} [{_fmt(iv.low, digits)}, {_fmt(iv.high, digits)}]"


def _json_ready(summary: dict[str, Any]) -> dict[str, Any]:
    def conv(v: Any) -> Any:
        if isinstance(v, Interval):
            return {k: (None if isinstance(x, float) and not math.isfinite(x) else x) for k, x in asdict(v).items()}
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [conv(x) for x in v]
        return v

    return conv(summary)


def summary_markdown(summary: dict[str, Any], title: str = "Benchmark", notes: str = "") -> str:
    """Markdown tables of a :func:`training.evaluate.summarize` result."""
    lines = [f"# {title}", ""]
    if notes:
        lines += [notes, ""]
    lines += [f"Envs: {', '.join(summary['envs'])}. Seeds: {summary['seeds'][0]}..{summary['seeds'][-1]} "
              f"({len(summary['seeds'])} per env). Cells: aggregate [95 % stratified bootstrap CI]; rates "
              "(success, terminated, collision) are means, the rest interquartile means.", ""]
    metrics = [m for m in TABLE_METRICS if any(summary["policies"][p][m].n > 0 for p in summary["policies"])]
    header = "| policy | " + " | ".join(metrics) + " |"
    lines += [header, "|" + "---|" * (len(metrics) + 1)]
    for p, ivs in summary["policies"].items():
        lines.append(f"| {p} | " + " | ".join(format_interval(ivs[m]) for m in metrics) + " |")
    if summary.get("differences"):
        lines += ["", f"Paired differences to `{summary['reference']}` (policy - reference, same env and seed; "
                  "`*`: the 95 % interval excludes 0):", "",
                  header, "|" + "---|" * (len(metrics) + 1)]
        for p, ivs in summary["differences"].items():
            cells = [format_interval(ivs[m]) + (" *" if ivs[m].excludes_zero() else "")
                     for m in metrics]
            lines.append(f"| {p} | " + " | ".join(cells) + " |")
    if summary.get("base_differences"):
        lines += ["", "Paired differences to each policy's base, minus its base (policy - base, same env and seed; "
                  "`*`: the 95 % interval excludes 0):", "",
                  "| policy | base | " + " | ".join(metrics) + " |", "|" + "---|" * (len(metrics) + 2)]
        for p, ivs in summary["base_differences"].items():
            cells = [format_interval(ivs[m]) + (" *" if ivs[m].excludes_zero() else "")
                     for m in metrics]
            lines.append(f"| {p} | {summary['bases'][p]} | " + " | ".join(cells) + " |")
    lines += ["", "Metrics:", ""]
    lines += [f"- `{m}`: {METRICS[m][2]} ({'higher' if METRICS[m][1] else 'lower'} is better)" for m in metrics]
    return "\n".join(lines) + "\n"


def write_summary(summary: dict[str, Any], out_dir: str | Path, title: str = "Benchmark",
                  notes: str = "") -> dict[str, Path]:
    """``summary.json``, ``summary.csv`` and ``summary.md`` under ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "summary.json", "csv": out / "summary.csv", "md": out / "summary.md"}
    paths["json"].write_text(json.dumps(_json_ready(summary), indent=2, sort_keys=True))
    with paths["csv"].open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["kind", "policy", "metric", "aggregate", "point", "low", "high", "n", "versus"])
        bases, reference = summary.get("bases", {}), summary.get("reference") or ""
        for kind, name in (("policies", "policy"), ("differences", "difference"),
                           ("base_differences", "base_difference")):
            for p, ivs in summary.get(kind, {}).items():
                versus = bases[p] if kind == "base_differences" else reference if kind == "differences" else ""
                for m, iv in ivs.items():
                    w.writerow([name, p, m, METRICS[m][0], iv.point, iv.low, iv.high, iv.n, versus])
    paths["md"].write_text(summary_markdown(summary, title, notes))
    return paths


def plot_metric_bars(summary: dict[str, Any], path: str | Path, metrics: Sequence[str] | None = None) -> Path:
    """A panel per metric: one bar per policy with its 95 % interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    policies = list(summary["policies"])
    metrics = [m for m in (metrics or TABLE_METRICS)
               if any(summary["policies"][p][m].n > 0 and np.isfinite(summary["policies"][p][m].point)
                      for p in policies)]
    cols = min(4, len(metrics))
    rows = int(math.ceil(len(metrics) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.8 * rows), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, m in zip(axes.flat, metrics, strict=False):
        ivs = [summary["policies"][p][m] for p in policies]
        pts = np.array([iv.point for iv in ivs], dtype=float)
        lo = np.array([iv.low for iv in ivs], dtype=float)
        hi = np.array([iv.high for iv in ivs], dtype=float)
        finite = np.isfinite(pts)
        pts_f = np.where(finite, pts, 0.0)
        err = np.vstack([np.where(finite, pts - lo, 0.0), np.where(finite, hi - pts, 0.0)])
        ax.bar(range(len(policies)), pts_f, yerr=err, capsize=3,
               color=[colors[i % len(colors)] for i in range(len(policies))])
        ax.set_xticks(range(len(policies)))
        ax.set_xticklabels(policies, rotation=35, ha="right", fontsize=7)
        ax.set_title(f"{m} ({METRICS[m][0]})", fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
    for ax in list(axes.flat)[len(metrics):]:
        ax.axis("off")
    return _save(fig, path)


def plot_learning_curves(run_dirs: dict[str, str | Path], path: str | Path,
                         references: dict[str, float] | None = None) -> Path:
    """Evaluation return (mean +- std over evaluation episodes) against training steps, one line per run;
    ``references`` (label -> return) are drawn as dashed horizontal lines (e.g. the NMPC's)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .train import learning_curve

    if not run_dirs:
        raise ValueError("run_dirs must name at least one run directory")
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    for label, d in run_dirs.items():
        c = learning_curve(d)
        ax.plot(c["timesteps"], c["mean"], label=label)
        ax.fill_between(c["timesteps"], c["mean"] - c["std"], c["mean"] + c["std"], alpha=0.2)
    for i, (label, value) in enumerate((references or {}).items()):
        ax.axhline(value, ls="--", lw=1, color=f"C{(i + len(run_dirs)) % 10}", label=label)
    ax.set_xlabel("env steps")
    ax.set_ylabel("evaluation return")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    """Write a figure as PNG (creating the folder) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
