"""Sweeps of seeds and configs on Ray Tune (the optional ``ray`` extra: ``pip install -e .[ray]``).

Each trial is one :func:`training.train.train` run built from :func:`training.config.default_config`
with the trial's seed and grid values, written to ``<out>/<trial name>``; it reports the final
mean evaluation return. Trials take one CPU each, on a local Ray or a cluster
(:class:`training.distributed.RayOptions`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uav_perception_env.errors import ConfigError

from .distributed import RayOptions, import_ray, ray_session


def trial_name(seed: int, values: dict[str, Any]) -> str:
    """Directory name of a trial: ``seed0`` or ``seed0-ppo.learning_rate=0.0003``."""
    parts = [f"seed{seed}"] + [f"{k}={v}" for k, v in sorted(values.items())]
    return "-".join(parts)


def _run_trial(params: dict[str, Any]) -> dict[str, Any]:
    from .config import default_config
    from .train import learning_curve, train

    values = params["values"]
    overrides = {k.replace(".", "__"): v for k, v in {**params["fixed"], **values}.items()}
    out = Path(params["out"]) / trial_name(params["seed"], values)
    cfg = default_config(params["algo"], params["env_id"], residual=params["residual"], base=params["base"],
                         total_timesteps=params["timesteps"], seed=params["seed"], out=str(out), progress_bar=False,
                         **overrides)
    result = train(cfg)
    final_return = float("nan")
    if cfg.eval_freq > 0 and (out / "eval" / "evaluations.npz").exists():
        final_return = float(learning_curve(out)["mean"][-1])
    return {"seed": params["seed"], **values, "out": str(out), "final_eval_return": final_return,
            "wall_time": result.wall_time, "timesteps": result.timesteps}


def _tune_trial(params: dict[str, Any]) -> None:
    from ray import tune

    tune.report(_run_trial(params))


def run_sweep(algo: str, env_id: str, seeds: Sequence[int], timesteps: int, out: str | Path,
              grid: dict[str, Sequence[Any]] | None = None, residual: bool = False, base: str = "nmpc",
              ray_options: RayOptions | None = None, **fixed: Any) -> list[dict[str, Any]]:
    """Train every (seed, grid point) with Ray Tune; returns one result dict per trial.

    Args:
        algo, env_id, residual, base: as for :func:`training.config.default_config`.
        seeds: the seeds of the grid.
        timesteps: training steps per trial.
        out: parent directory of the trials.
        grid: config field path -> values, e.g. ``{"ppo.learning_rate": [1e-4, 3e-4]}``.
        ray_options: where Ray runs (default: ``$RAY_ADDRESS`` if set, else a local Ray on all CPUs);
            ignored if Ray is already initialised.
        fixed: further overrides for every trial (``eval_freq=...``).
    """
    import_ray()
    from ray import tune

    if not seeds:
        raise ConfigError("seeds must name at least one seed")
    grid = dict(grid or {})
    for key, values in grid.items():
        if not values:
            raise ConfigError(f"grid {key} must list at least one value")
    keys = sorted(grid)
    points = [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(grid[k] for k in keys))]
    from .config import default_config

    # Fail on a bad field or value before any trial starts.
    for point in points:
        default_config(algo, env_id, residual=residual, base=base, total_timesteps=timesteps,
                       **{k.replace(".", "__"): v for k, v in {**fixed, **point}.items()})
    param_space = {
        "algo": algo, "env_id": env_id, "residual": residual, "base": base, "timesteps": timesteps,
        "out": str(Path(out).resolve()), "fixed": dict(fixed),
        "seed": tune.grid_search(list(seeds)),
        "values": tune.grid_search(points),
    }
    with ray_session(ray_options or RayOptions()):
        trainable = tune.with_resources(_tune_trial, {"cpu": 1})
        tuner = tune.Tuner(trainable, param_space=param_space,
                           run_config=tune.RunConfig(storage_path=str(Path(out).resolve() / "_ray"), name="sweep",
                                                     verbose=0))
        results = tuner.fit()
        rows = []
        for r in results:
            if r.error is not None:
                raise RuntimeError(f"sweep trial failed: {r.error}")
            rows.append({k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in r.metrics.items()
                         if k in ("seed", "out", "final_eval_return", "wall_time", "timesteps") or k in keys})
        return sorted(rows, key=lambda row: (row["out"]))
