"""Figures of NMPC rollouts in the style of the thesis's chapter 5 (matplotlib, Agg backend)."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uav_perception_env.camera import Camera  # noqa: E402
from uav_perception_env.geometry import rotate  # noqa: E402

from .rollout import EpisodeRecord  # noqa: E402


def camera_directions(rec: EpisodeRecord, camera: Camera) -> np.ndarray:
    """Camera optical axis in the world frame at every step, (T, 3)."""
    axis = camera.optical_axis_body
    return np.array([rotate(*q, *axis) for q in np.asarray(rec.quaternions)])


def trajectory_3d(rec: EpisodeRecord, camera: Camera, path: Path, title: str, every: int = 20) -> None:
    """Fig. 5.1/5.4/5.7: UAV, target (and obstacles, reference) in 3D with camera directions."""
    a = rec.arrays()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    p, t = a["positions"], a["target"]
    ax.plot(*p.T, color="tab:pink", label="UAV")
    ax.plot(*t.T, color="tab:green", label="target")
    for j in range(a["obstacles"].shape[1] if a["obstacles"].ndim == 3 else 0):
        ax.plot(*a["obstacles"][:, j].T, color="tab:red", lw=1, label="obstacle" if j == 0 else None)
    if np.any(np.isfinite(a["reference"])):
        ax.plot(*a["reference"][::every].T, ".", color="tab:blue", ms=3, label="reference")
    d = camera_directions(rec, camera)
    for k in range(0, len(p), every):
        seg = np.stack([p[k], p[k] + 0.5 * d[k]])
        ax.plot(*seg.T, color="grey", lw=0.8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title)
    ax.legend(loc="upper left")
    _save(fig, path)


def trajectory_2d(rec: EpisodeRecord, camera: Camera, path: Path, title: str, every: int = 20,
                  d_min: float | None = None) -> None:
    """Fig. 5.2: top view with camera directions (and d_min circles around the obstacles' end)."""
    a = rec.arrays()
    fig, ax = plt.subplots(figsize=(6.5, 6))
    p, t = a["positions"], a["target"]
    ax.plot(p[:, 0], p[:, 1], color="tab:pink", label="UAV")
    ax.plot(t[:, 0], t[:, 1], color="tab:green", label="target")
    if a["obstacles"].ndim == 3:
        for j in range(a["obstacles"].shape[1]):
            ax.plot(a["obstacles"][:, j, 0], a["obstacles"][:, j, 1], color="tab:red", lw=1,
                    label="obstacle" if j == 0 else None)
    if np.any(np.isfinite(a["reference"])):
        ax.plot(a["reference"][::every, 0], a["reference"][::every, 1], ".", color="tab:blue", ms=3, label="reference")
    d = camera_directions(rec, camera)
    for k in range(0, len(p), every):
        ax.plot([p[k, 0], p[k, 0] + 0.4 * d[k, 0]], [p[k, 1], p[k, 1] + 0.4 * d[k, 1]], color="grey", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend()
    _save(fig, path)


def slacks(rec: EpisodeRecord, path: Path, title: str) -> None:
    """Fig. 5.3: FoV and obstacle slacks of the first predicted stage over time."""
    s = rec.arrays()["slacks"]
    tt = rec.dt * np.arange(1, len(s) + 1)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    names = rec.slack_names or [f"s_{j}" for j in range(s.shape[1] if s.ndim == 2 else 0)]
    for j in range(s.shape[1] if s.ndim == 2 else 0):
        ax.plot(tt, s[:, j], label=names[j])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("slack")
    ax.set_title(title)
    ax.legend()
    _save(fig, path)


def distances(rec: EpisodeRecord, path: Path, d_min: float) -> None:
    """Fig. 5.5: distances to the obstacles and the target, with d_min."""
    a = rec.arrays()
    tt = rec.dt * np.arange(1, len(a["target_distance"]) + 1)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(tt, a["target_distance"], label="target")
    od = a["obstacle_distances"]
    for j in range(od.shape[1] if od.ndim == 2 else 0):
        if np.any(np.isfinite(od[:, j])):
            ax.plot(tt, od[:, j], label=f"obstacle {j + 1}")
    ax.axhline(d_min, color="k", ls="--", lw=1, label="d_min")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_ylim(0, max(6.0, 1.2 * d_min))
    ax.legend()
    _save(fig, path)


def rotor_rates(rec: EpisodeRecord, path: Path) -> None:
    """Fig. 5.6: Omega_k and Omega_dot_k over time."""
    om = rec.arrays()["rotor_rates"]
    tt = rec.dt * np.arange(1, len(om) + 1)
    omd = np.gradient(om, rec.dt, axis=0) if len(om) > 1 else np.zeros_like(om)
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for k in range(om.shape[1]):
        axes[0].plot(tt, om[:, k], label=f"rotor {k + 1}")
        axes[1].plot(tt, omd[:, k])
    axes[0].set_ylabel("Omega [Hz]")
    axes[1].set_ylabel("Omega_dot [Hz/s]")
    axes[1].set_xlabel("t [s]")
    axes[0].legend(ncol=3, fontsize=8)
    _save(fig, path)


def state_vs_reference(rec: EpisodeRecord, path: Path) -> None:
    """Fig. 5.8: position and velocity against the reference, with the N/2 and N predictions."""
    a = rec.arrays()
    n = len(a["positions"])
    tt = rec.dt * np.arange(1, n + 1)
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    scen = rec.scenario
    ref_p = ref_v = None
    if scen is not None and scen.reference is not None:
        ref_p, ref_v, _ = scen.reference.state(tt)
    ph, pf = a["pred_half"], a["pred_full"]
    n_half = None
    for i, lab in enumerate("xyz"):
        ax = axes[i, 0]
        ax.plot(tt, a["positions"][:, i], label="state")
        if ref_p is not None:
            ax.plot(tt, ref_p[:, i], "--", label="reference")
        if len(ph):
            n_half = n_half or 25
            ax.plot(tt + n_half * rec.dt, ph[:, i], lw=0.8, label="prediction N/2")
            ax.plot(tt + 2 * n_half * rec.dt, pf[:, i], lw=0.8, label="prediction N")
        ax.set_ylabel(f"p_{lab} [m]")
        ax = axes[i, 1]
        ax.plot(tt, a["velocities"][:, i], label="state")
        if ref_v is not None:
            ax.plot(tt, ref_v[:, i], "--", label="reference")
        if len(ph):
            ax.plot(tt + n_half * rec.dt, ph[:, 7 + i], lw=0.8, label="prediction N/2")
            ax.plot(tt + 2 * n_half * rec.dt, pf[:, 7 + i], lw=0.8, label="prediction N")
        ax.set_ylabel(f"v_{lab} [m/s]")
    axes[0, 0].legend(fontsize=8)
    axes[2, 0].set_xlabel("t [s]")
    axes[2, 1].set_xlabel("t [s]")
    _save(fig, path)


def write_metrics(out: Path, metrics: dict, title: str) -> None:
    """metrics.json and metrics.md in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=str))
    lines = [f"# {title}", "", "| metric | value |", "|---|---|"]

    def flat(prefix, d):
        for k, v in d.items():
            if isinstance(v, dict):
                flat(f"{prefix}{k}.", v)
            else:
                lines.append(f"| {prefix}{k} | {v:.4g} |" if isinstance(v, float) else f"| {prefix}{k} | {v} |")

    flat("", metrics)
    (out / "metrics.md").write_text("\n".join(lines) + "\n")


def _save(fig, path: Path) -> None:
    """Write a figure as PNG and close it."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
