"""The thesis-style figures carry what they promise: d_min circles at the closest approach, time
marks on every body, equal 3D axes, the rotor bounds, one line style per rotor."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.patches import Circle

from controllers import plotting
from controllers.rollout import EpisodeRecord
from uav_perception_env import Camera, get_platform


@pytest.fixture
def figures(monkeypatch):
    """The figures the plotting functions would save, kept open."""
    kept = []
    monkeypatch.setattr(plotting, "_save", lambda fig, path: kept.append(fig))
    yield kept
    for fig in kept:
        plt.close(fig)


def crossing_record(steps: int = 400, dt: float = 0.015) -> EpisodeRecord:
    """The UAV flies along x while an obstacle crosses its path along y, 1.2 s behind it."""
    t = dt * np.arange(1, steps + 1)
    uav = np.stack([t, np.zeros_like(t), np.zeros_like(t)], axis=1)
    obstacle = np.stack([np.full_like(t, 3.0), 3.0 - t + 1.8, np.zeros_like(t)], axis=1)  # at (3, 0) at t = 4.8
    rec = EpisodeRecord(dt=dt)
    for k in range(steps):
        rec.positions.append(uav[k])
        rec.quaternions.append(np.array([1.0, 0.0, 0.0, 0.0]))
        rec.velocities.append(np.array([1.0, 0.0, 0.0]))
        rec.rotor_rates.append(np.full(4, 60.0) + np.array([0.0, 0.0, 1.0, 1.0]) * np.sin(t[k]))
        rec.target.append(uav[k] + np.array([1.5, 0.0, 0.0]))
        rec.obstacles.append(obstacle[k][None, :])
        rec.reference.append(np.full(3, np.nan))
        rec.obstacle_distances.append(np.array([np.linalg.norm(obstacle[k] - uav[k])]))
        rec.target_distance.append(1.5)
    return rec


def test_top_view_draws_d_min_at_each_closest_approach_and_time_marks(figures, tmp_path):
    rec = crossing_record()
    plotting.trajectory_2d(rec, Camera(), tmp_path / "t.png", "fig. 5.4: test", d_min=1.0, mark_every=2.0)
    ax = figures[0].axes[0]
    assert ax.get_title() == "fig. 5.4: test"
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(circles) == 2  # the target and the obstacle
    distances = np.array(rec.obstacle_distances)[:, 0]
    k = int(np.argmin(distances))
    obstacle_circle = [c for c in circles if not np.allclose(c.center, rec.target[0][:2])]
    np.testing.assert_allclose([c.radius for c in circles], 1.0)
    np.testing.assert_allclose(obstacle_circle[0].center, rec.obstacles[k][0, :2])
    labels = {text.get_text() for text in ax.texts}
    assert {"2", "4", "6"} <= labels  # seconds, at t = 2, 4, 6 s
    assert f"closest: {distances[k]:.2f} m at {(k + 1) * rec.dt:.1f} s" in labels


def test_3d_trajectory_has_equal_axes(figures, tmp_path):
    plotting.trajectory_3d(crossing_record(), Camera(), tmp_path / "t.png", "fig. 5.4: test")
    ax = figures[0].axes[0]
    spans = [np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0])


def test_rotor_rates_show_the_bounds_and_tell_the_rotors_apart(figures, tmp_path):
    platform = get_platform("quad_x")
    plotting.rotor_rates(crossing_record(), tmp_path / "r.png", platform, "fig. 5.6: test")
    rates, accelerations = figures[0].axes
    assert rates.get_title() == "fig. 5.6: test"
    levels = {round(float(line.get_ydata()[0]), 6) for line in rates.lines if len(set(line.get_ydata())) == 1}
    assert {platform.omega_min, platform.omega_max} <= levels
    levels = {round(float(line.get_ydata()[0]), 6) for line in accelerations.lines if len(set(line.get_ydata())) == 1}
    assert {platform.omega_dot_min, platform.omega_dot_max} <= levels
    rotors = [line for line in rates.lines if line.get_label().startswith("rotor")]
    styles = {(line.get_linestyle(), line.get_linewidth(), line.get_color()) for line in rotors}
    assert len(rotors) == 4 and len(styles) == 4
    for ax in (rates, accelerations):
        assert "[" in ax.get_ylabel()
    assert accelerations.get_xlabel() == "t [s]"
