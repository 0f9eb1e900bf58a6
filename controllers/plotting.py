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
from uav_perception_env.platform import Platform  # noqa: E402
from uav_perception_env.render import COLORS, equal_limits  # noqa: E402

from .rollout import EpisodeRecord  # noqa: E402

LINESTYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)))
"""One line style per rotor, so rotors whose curves coincide stay distinguishable."""


def camera_directions(rec: EpisodeRecord, camera: Camera) -> np.ndarray:
    """Camera optical axis in the world frame at every step, (T, 3)."""
    axis = camera.optical_axis_body
    return np.array([rotate(*q, *axis) for q in np.asarray(rec.quaternions)])


def _obstacle_tracks(a: dict) -> list[np.ndarray]:
    """Each obstacle's (T, 3) positions (absent slots dropped)."""
    obs = a["obstacles"]
    if obs.ndim != 3:
        return []
    return [obs[:, j] for j in range(obs.shape[1]) if np.any(np.isfinite(obs[:, j]))]


def _mark_indices(rec: EpisodeRecord, n: int, mark_every: float) -> np.ndarray:
    """Steps at t = mark_every, 2 mark_every, ... (step k is time (k + 1) dt)."""
    stride = max(int(round(mark_every / rec.dt)), 1)
    return np.arange(stride - 1, n, stride)


def trajectory_3d(rec: EpisodeRecord, camera: Camera, path: Path, title: str, every: int = 20) -> None:
    """Fig. 5.1/5.4/5.7: UAV, target (and obstacles, reference) in 3D with camera directions, equal axes."""
    a = rec.arrays()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    p, t = a["positions"], a["target"]
    ax.plot(*p.T, color=COLORS["uav"], label="UAV")
    ax.plot(*t.T, color=COLORS["target"], label="target")
    tracks = _obstacle_tracks(a)
    for j, o in enumerate(tracks):
        ax.plot(*o.T, color=COLORS["obstacle"], lw=1, label="obstacle" if j == 0 else None)
    ref = a["reference"]
    if np.any(np.isfinite(ref)):
        ax.plot(*ref[::every].T, ".", color=COLORS["reference"], ms=3, label="reference")
    d = camera_directions(rec, camera)
    for k in range(0, len(p), every):
        seg = np.stack([p[k], p[k] + 0.5 * d[k]])
        ax.plot(*seg.T, color=COLORS["camera"], lw=0.8, label="camera axis" if k == 0 else None)
    equal_limits(ax, [p, t, ref, *tracks])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title)
    ax.legend(loc="upper left")
    _save(fig, path)


def trajectory_2d(rec: EpisodeRecord, camera: Camera, path: Path, title: str, every: int = 20,
                  d_min: float | None = None, mark_every: float = 2.0) -> None:
    """Fig. 5.2/5.4/5.7 top view: camera directions, time marks and each body's closest approach.

    Every body is marked at t = ``mark_every``, 2 ``mark_every``, ... s (numbered in seconds), so
    crossing paths can be told from meetings; around the target and each obstacle a circle of radius
    ``d_min`` (eq. 4.8; default: the scenario's) at the moment of its closest approach, with the UAV
    there (x).
    """
    a = rec.arrays()
    d_min = rec.scenario.d_min if d_min is None and rec.scenario is not None else d_min
    fig, ax = plt.subplots(figsize=(7, 6.5))
    p, t = a["positions"], a["target"]
    marks = _mark_indices(rec, len(p), mark_every)
    ax.plot(p[:, 0], p[:, 1], color=COLORS["uav"], label="UAV")
    ax.plot(t[:, 0], t[:, 1], color=COLORS["target"], label="target")
    tracks = _obstacle_tracks(a)
    for j, o in enumerate(tracks):
        ax.plot(o[:, 0], o[:, 1], color=COLORS["obstacle"], lw=1, label="obstacle" if j == 0 else None)
    ref = a["reference"]
    if np.any(np.isfinite(ref)):
        ax.plot(ref[::every, 0], ref[::every, 1], ".", color=COLORS["reference"], ms=3, label="reference")
    d = camera_directions(rec, camera)
    for k in range(0, len(p), every):
        ax.plot([p[k, 0], p[k, 0] + 0.4 * d[k, 0]], [p[k, 1], p[k, 1] + 0.4 * d[k, 1]], color=COLORS["camera"],
                lw=0.8, label="camera axis" if k == 0 else None)
    for body, color in [(p, COLORS["uav"]), (t, COLORS["target"])] + [(o, COLORS["obstacle"]) for o in tracks]:
        ax.plot(body[marks, 0], body[marks, 1], "o", color=color, ms=4, mec="k", mew=0.5)
        last = np.full(2, np.inf)
        for k in marks:  # numbered where the body has moved since its last number (a hovering target: once)
            if np.all(np.isfinite(body[k, :2])) and np.linalg.norm(body[k, :2] - last) > 0.3:
                ax.annotate(f"{(k + 1) * rec.dt:.0f}", body[k, :2], xytext=(3, 3), textcoords="offset points",
                            fontsize=7, color=color)
                last = body[k, :2]
    ax.plot([], [], "o", color="w", mec="k", mew=0.5, ms=4, label=f"time marks, every {mark_every:g} s")
    od = a["obstacle_distances"]
    bodies = [(t, a["target_distance"], COLORS["target"])]  # the target is an obstacle too (section 4.3.5)
    if od.ndim == 2:
        bodies += [(o, od[:, j], COLORS["obstacle"]) for j, o in enumerate(tracks)]
    for i, (body, distance, color) in enumerate(bodies if d_min and len(p) else []):
        dist = np.where(np.isfinite(distance), distance, np.inf)
        k = int(np.argmin(dist))
        ax.add_patch(plt.Circle(body[k, :2], d_min, fill=False, ls="--", color=color, lw=1,
                                label=f"d_min = {d_min:g} m at closest approach" if i == 0 else None))
        ax.plot(*p[k, :2], "x", color=COLORS["uav"], ms=8, mew=2)
        ax.annotate(f"closest: {dist[k]:.2f} m at {(k + 1) * rec.dt:.1f} s", body[k, :2], xytext=(6, -12),
                    textcoords="offset points", fontsize=8, color=color)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="best")
    _save(fig, path)


def slacks(rec: EpisodeRecord, path: Path, title: str) -> None:
    """Fig. 5.3: FoV and obstacle slacks of the first predicted stage over time."""
    s = rec.arrays()["slacks"]
    tt = rec.dt * np.arange(1, len(s) + 1)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    names = rec.slack_names or [f"s_{j}" for j in range(s.shape[1] if s.ndim == 2 else 0)]
    for j in range(s.shape[1] if s.ndim == 2 else 0):
        ax.plot(tt, s[:, j], label=names[j], ls=LINESTYLES[(j // 10) % len(LINESTYLES)])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("slack [m, m/s, rad/s]")
    ax.set_title(title)
    ax.legend(fontsize=8, ncol=2)
    _save(fig, path)


def distances(rec: EpisodeRecord, path: Path, d_min: float, title: str = "distances") -> None:
    """Fig. 5.5: distances to the obstacles and the target, with d_min."""
    a = rec.arrays()
    tt = rec.dt * np.arange(1, len(a["target_distance"]) + 1)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(tt, a["target_distance"], color=COLORS["target"], label="target")
    od = a["obstacle_distances"]
    for j in range(od.shape[1] if od.ndim == 2 else 0):
        if np.any(np.isfinite(od[:, j])):
            ax.plot(tt, od[:, j], color=COLORS["obstacle"], ls=LINESTYLES[j % len(LINESTYLES)],
                    label=f"obstacle {j + 1}")
    ax.axhline(d_min, color="k", ls="--", lw=1, label="d_min")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_ylim(0, max(6.0, 1.2 * d_min))
    ax.set_title(title)
    ax.legend()
    _save(fig, path)


def rotor_rates(rec: EpisodeRecord, path: Path, platform: Platform | None = None,
                title: str = "rotor rates") -> None:
    """Fig. 5.6: Omega_k and Omega_dot_k over time, with the platform's bounds (eq. 4.23-4.24)."""
    om = rec.arrays()["rotor_rates"]
    tt = rec.dt * np.arange(1, len(om) + 1)
    omd = np.gradient(om, rec.dt, axis=0) if len(om) > 1 else np.zeros_like(om)
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    widths = np.linspace(3.5, 1.0, om.shape[1]) if om.ndim == 2 and om.shape[1] > 1 else [1.4]
    for k in range(om.shape[1]):
        # wide lines under narrow ones, each dashed its own way: rotors on the same curve stay visible
        style = {"color": f"C{k}", "ls": LINESTYLES[k % len(LINESTYLES)], "lw": widths[k], "alpha": 0.85}
        axes[0].plot(tt, om[:, k], label=f"rotor {k + 1}", **style)
        axes[1].plot(tt, omd[:, k], **style)
    if platform is not None:
        for ax, (lo, hi) in zip(axes, [(platform.omega_min, platform.omega_max),
                                       (platform.omega_dot_min, platform.omega_dot_max)], strict=True):
            for value in (lo, hi):
                ax.axhline(value, color="k", ls="--", lw=0.9)
        axes[0].plot([], [], color="k", ls="--", lw=0.9, label="bounds")
    axes[0].set_ylabel("Omega [Hz]")
    axes[1].set_ylabel("Omega_dot [Hz/s]")
    axes[1].set_xlabel("t [s]")
    axes[0].set_title(title)
    axes[0].legend(ncol=3, fontsize=8, loc="lower right")
    _save(fig, path)


def state_vs_reference(rec: EpisodeRecord, path: Path, title: str = "state vs reference") -> None:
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
    fig.suptitle(title)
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
