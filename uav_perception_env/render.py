"""Matplotlib rendering: 3D trajectories with the camera direction (like fig. 5.1)."""

from __future__ import annotations

import numpy as np

from .camera import Camera
from .geometry import rotate


class TrajectoryRenderer:
    """Records positions during an episode and draws them on demand."""

    def __init__(self, camera: Camera, arrow_every: int = 10, arrow_length: float = 0.5) -> None:
        self.camera = camera
        self.arrow_every = arrow_every
        self.arrow_length = arrow_length
        self._fig = None
        self.reset()

    def reset(self) -> None:
        self.uav: list[np.ndarray] = []
        self.camera_axis: list[np.ndarray] = []
        self.target: list[np.ndarray] = []
        self.obstacles: list[np.ndarray] = []
        self.reference: list[np.ndarray] = []

    def record(self, state: np.ndarray, target: np.ndarray, obstacles: np.ndarray,
               reference: np.ndarray | None) -> None:
        self.uav.append(state[:3].copy())
        axis_body = self.camera.optical_axis_body
        self.camera_axis.append(np.array(rotate(*state[3:7], *axis_body)))
        self.target.append(np.asarray(target, float).copy())
        self.obstacles.append(np.asarray(obstacles, float).copy())
        if reference is not None:
            self.reference.append(np.asarray(reference, float).copy())

    def _figure(self):
        import matplotlib

        if self._fig is None:
            import matplotlib.pyplot as plt

            if matplotlib.get_backend().lower() == "agg":
                self._fig = plt.figure(figsize=(6, 5), dpi=80)
            else:
                plt.ion()
                self._fig = plt.figure(figsize=(6, 5), dpi=80)
        return self._fig

    def draw(self, mode: str):
        fig = self._figure()
        fig.clf()
        ax = fig.add_subplot(projection="3d")
        draw_trajectories(ax, np.array(self.uav), np.array(self.camera_axis), np.array(self.target),
                          self.obstacles, np.array(self.reference) if self.reference else None,
                          self.arrow_every, self.arrow_length)
        fig.canvas.draw()
        if mode == "rgb_array":
            return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        import matplotlib.pyplot as plt

        plt.pause(0.001)
        return None

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None


def draw_trajectories(ax, uav: np.ndarray, camera_axis: np.ndarray, target: np.ndarray, obstacles: list,
                      reference: np.ndarray | None = None, arrow_every: int = 10, arrow_length: float = 0.5) -> None:
    """UAV (pink), target (green), obstacles (black), reference (blue), camera axis (grey)."""
    if len(uav):
        ax.plot(*uav.T, color="tab:pink", label="UAV")
        idx = np.arange(0, len(uav), arrow_every)
        tips = uav[idx] + arrow_length * camera_axis[idx]
        for p, q in zip(uav[idx], tips, strict=True):
            ax.plot(*np.stack([p, q]).T, color="grey", linewidth=0.8)
    if len(target):
        ax.plot(*target.T, color="tab:green", label="target")
    if obstacles and len(obstacles[0]):
        obs = np.array(obstacles)
        for l in range(obs.shape[1]):
            ax.plot(*obs[:, l].T, color="black", linestyle="--", label="obstacle" if l == 0 else None)
    if reference is not None and len(reference):
        ax.plot(*reference.T, color="tab:blue", linestyle=":", label="reference")
    _equal_limits(ax, [uav, target, reference] + [np.asarray(o) for o in obstacles])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=8)


def _equal_limits(ax, arrays: list, min_half_span: float = 1.0) -> None:
    """Equal scale on all axes, so turns and tilts look like they are."""
    points = [np.asarray(a).reshape(-1, 3) for a in arrays if a is not None and np.size(a)]
    if not points:
        return
    pts = np.concatenate(points)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return
    center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    half = max(0.5 * float(np.max(pts.max(axis=0) - pts.min(axis=0))), min_half_span)
    ax.set_xlim(center[0] - half, center[0] + half)
    ax.set_ylim(center[1] - half, center[1] + half)
    ax.set_zlim(center[2] - half, center[2] + half)
    ax.set_box_aspect((1, 1, 1))
