"""Matplotlib rendering: 3D trajectories with the camera direction (like fig. 5.1).

The figure is built once per renderer; each frame moves the existing lines and markers to the
new data and redraws the canvas (no new axes or artists per frame). ``render_mode="human"``
needs an interactive matplotlib backend (a display and a GUI toolkit): without one it warns
once and shows nothing; with one it draws at most about ``HUMAN_FPS`` frames per simulated
second (every k-th control step), so that the window keeps up with the simulation.
"""

from __future__ import annotations

import warnings

import numpy as np

from .camera import Camera
from .geometry import rotate
from .simulator import CONTROL_PERIOD

COLORS = {"uav": "tab:pink", "target": "tab:green", "obstacle": "tab:red", "reference": "tab:blue",
          "camera": "grey"}
"""One colour per body, shared by the env's frames and the figures of ``controllers.plotting``."""

HUMAN_FPS = 20.0
"""The most frames per simulated second that ``render_mode="human"`` draws."""


class TrajectoryRenderer:
    """Records positions during an episode and draws them on demand.

    Args:
        camera: the UAV's camera (its optical axis is drawn every ``arrow_every`` steps).
        control_period: the env's step [s]; human mode draws every ``ceil(1 / (HUMAN_FPS dt))``-th step.
        arrow_every: steps between two drawn camera axes.
        arrow_length: drawn length of a camera axis [m].
    """

    def __init__(self, camera: Camera, control_period: float = CONTROL_PERIOD, arrow_every: int = 10,
                 arrow_length: float = 0.5) -> None:
        self.camera = camera
        self.control_period = control_period
        self.arrow_every = arrow_every
        self.arrow_length = arrow_length
        self.human_every = max(1, int(np.ceil(1.0 / (HUMAN_FPS * control_period) - 1e-9)))
        self._fig = None
        self._artists: dict = {}
        self._human_ok: bool | None = None
        self._drawn_at = -1
        self.reset()

    def reset(self) -> None:
        self.uav: list[np.ndarray] = []
        self.camera_axis: list[np.ndarray] = []
        self.target: list[np.ndarray] = []
        self.obstacles: list[np.ndarray] = []
        self.reference: list[np.ndarray] = []
        self._drawn_at = -1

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
        if self._fig is None:
            import matplotlib.pyplot as plt

            self._fig = plt.figure(figsize=(6, 5), dpi=100)
        return self._fig

    def _interactive(self) -> bool:
        """Whether human mode can show a window; warns once where it cannot."""
        if self._human_ok is None:
            import matplotlib

            canvas = self._figure().canvas
            self._human_ok = getattr(canvas, "required_interactive_framework", None) is not None
            if not self._human_ok:
                warnings.warn(f"render_mode='human' shows nothing: matplotlib's backend "
                              f"{matplotlib.get_backend()!r} is not interactive (no display, or no GUI "
                              f"toolkit such as tkinter or PyQt installed). Use render_mode='rgb_array' for "
                              f"frames (gymnasium.wrappers.RecordVideo), or set MPLBACKEND to a GUI backend.",
                              UserWarning, stacklevel=4)
        return self._human_ok

    def draw(self, mode: str):
        """The current frame: an (H, W, 3) uint8 array in ``"rgb_array"`` mode, ``None`` in ``"human"``."""
        if mode == "human":
            if not self._interactive():
                return None
            step = len(self.uav) - 1
            if self._drawn_at >= 0 and step - self._drawn_at < self.human_every:
                return None
            self._drawn_at = step
        fig = self._figure()
        self._update(fig)
        fig.canvas.draw()
        if mode == "rgb_array":
            return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        import matplotlib.pyplot as plt

        plt.pause(0.001)
        return None

    def _update(self, fig) -> None:
        """Move the figure's artists to the recorded data (created on the first frame)."""
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        uav, axes, target = np.array(self.uav), np.array(self.camera_axis), np.array(self.target)
        obstacles = np.array(self.obstacles) if self.obstacles and len(self.obstacles[0]) else np.zeros((0, 0, 3))
        reference = np.array(self.reference) if self.reference else np.zeros((0, 3))
        a = self._artists
        if not a or a["num_obstacles"] != obstacles.shape[1] or a["has_reference"] != bool(len(reference)):
            fig.clf()
            ax = fig.add_subplot(projection="3d")
            a.clear()
            a["ax"] = ax
            a["num_obstacles"], a["has_reference"] = obstacles.shape[1], bool(len(reference))
            a["uav"] = ax.plot([], [], [], color=COLORS["uav"], lw=1.5, label="UAV")[0]
            a["uav_now"] = ax.plot([], [], [], "o", color=COLORS["uav"], ms=7)[0]
            # one zero-length segment to start with: matplotlib cannot add an empty 3D collection
            a["camera"] = Line3DCollection([np.zeros((2, 3))], colors=COLORS["camera"], linewidths=0.8,
                                           label="camera axis")
            ax.add_collection3d(a["camera"])
            a["target"] = ax.plot([], [], [], color=COLORS["target"], lw=1.5, label="target")[0]
            a["target_now"] = ax.plot([], [], [], "o", color=COLORS["target"], ms=7)[0]
            a["obstacles"] = [ax.plot([], [], [], color=COLORS["obstacle"], lw=1.2,
                                      label="obstacle" if j == 0 else None)[0] for j in range(obstacles.shape[1])]
            a["obstacles_now"] = ax.plot([], [], [], "o", color=COLORS["obstacle"], ms=7)[0]
            a["reference"] = ax.plot([], [], [], ":", color=COLORS["reference"],
                                     label="reference" if len(reference) else None)[0]
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_zlabel("z [m]")
            ax.legend(loc="upper left", fontsize=9)
            a["title"] = ax.set_title("")
        ax = a["ax"]
        if len(uav):
            a["uav"].set_data_3d(*uav.T)
            a["uav_now"].set_data_3d(*uav[-1:].T)
            idx = np.arange(0, len(uav), self.arrow_every)
            a["camera"].set_segments(np.stack([uav[idx], uav[idx] + self.arrow_length * axes[idx]], axis=1))
        if len(target):
            a["target"].set_data_3d(*target.T)
            a["target_now"].set_data_3d(*target[-1:].T)
        for j, line in enumerate(a["obstacles"]):
            line.set_data_3d(*obstacles[:, j].T)
        if obstacles.shape[1]:
            a["obstacles_now"].set_data_3d(*obstacles[-1].T)
        if len(reference):
            a["reference"].set_data_3d(*reference.T)
        a["title"].set_text(f"t = {max(len(uav) - 1, 0) * self.control_period:.2f} s")
        equal_limits(ax, [uav, target, reference, obstacles])

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
            self._artists = {}


def equal_limits(ax, arrays: list, min_half_span: float = 1.0) -> None:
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
