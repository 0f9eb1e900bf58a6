"""Motion of the target, the obstacles and the reference: one representation for all.

A :class:`BodyPath` is a piecewise cubic Hermite curve through knots (t_j, p_j, v_j),
extrapolated at constant velocity before the first and after the last knot. It covers the
motion models the scenarios need: static, constant velocity, and smooth waypoint flight
(a multirotor flying its own path, with C^1 velocity). Its state over the NMPC horizon is
known exactly (``predict``) or can be extrapolated at constant velocity from the observed
position and velocity (the default prediction, section 4.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ._numba_cache import inlined
from .errors import ConfigError, require


@dataclass(frozen=True, eq=False)
class BodyPath:
    """Piecewise cubic Hermite trajectory.

    Attributes:
        times: knot times t_j [s], strictly increasing, (M,).
        positions: p_j [m], (M, 3).
        velocities: v_j [m/s], (M, 3).
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    def __post_init__(self) -> None:
        times = np.atleast_1d(np.array(self.times, dtype=np.float64))
        pos = np.array(self.positions, dtype=np.float64).reshape(-1, 3) if np.size(self.positions) else None
        vel = np.array(self.velocities, dtype=np.float64).reshape(-1, 3) if np.size(self.velocities) else None
        require(times.ndim == 1 and times.size >= 1, "BodyPath.times", "a non-empty 1-D array", self.times)
        if pos is None or pos.shape != (times.size, 3):
            raise ConfigError(f"BodyPath.positions must have shape ({times.size}, 3) (got {np.shape(self.positions)})")
        if vel is None or vel.shape != (times.size, 3):
            raise ConfigError(
                f"BodyPath.velocities must have shape ({times.size}, 3) (got {np.shape(self.velocities)})"
            )
        for name, arr in (("times", times), ("positions", pos), ("velocities", vel)):
            require(bool(np.all(np.isfinite(arr))), f"BodyPath.{name}", "finite", arr.tolist())
        require(bool(np.all(np.diff(times) > 0)), "BodyPath.times", "strictly increasing", times.tolist())
        for name, arr in (("times", times), ("positions", pos), ("velocities", vel)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def num_knots(self) -> int:
        return int(self.times.size)

    @classmethod
    def from_valid_arrays(cls, times: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> BodyPath:
        """A path from arrays that already satisfy ``__post_init__``'s checks (float64, shapes (M,), (M, 3),
        (M, 3), finite, strictly increasing times), without checking them again: the randomized
        scenarios build one per body at every reset from knots of a validated path. The arrays are made
        read-only."""
        for arr in (times, positions, velocities):
            arr.setflags(write=False)
        return cls.from_read_only_arrays(times, positions, velocities)

    @classmethod
    def from_read_only_arrays(cls, times: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> BodyPath:
        """:meth:`from_valid_arrays` of arrays that are read-only already (views of a read-only array are)."""
        path = object.__new__(cls)
        path.__dict__.update(times=times, positions=positions, velocities=velocities)
        return path

    def state(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at time(s) ``t``: arrays of shape (..., 3)."""
        t = np.asarray(t, dtype=np.float64)
        out = np.empty(t.shape + (9,))
        _path_states(self.times[None, None], self.positions[None, None], self.velocities[None, None],
                     self.num_knots, t.reshape(-1), out.reshape(-1, 9))
        return out[..., 0:3], out[..., 3:6], out[..., 6:9]

    def shifted(self, offset: np.ndarray) -> BodyPath:
        """The same path translated by ``offset`` [m]."""
        return BodyPath(self.times, self.positions + np.asarray(offset, dtype=float), self.velocities)


@inlined
def path_state(times, positions, velocities, b, j, m, t, out):
    """Write (p, v, a) at time t of path j of world b into out[0:9] (numba-compilable).

    ``times`` (B, NB, M), ``positions``/``velocities`` (B, NB, M, 3) hold padded knots; the
    path has ``m`` of them. Scalar indexing only, so no array views in compiled loops.
    """
    if t <= times[b, j, 0] or m == 1:
        dt = t - times[b, j, 0]
        for i in range(3):
            out[i] = positions[b, j, 0, i] + velocities[b, j, 0, i] * dt
            out[3 + i] = velocities[b, j, 0, i]
            out[6 + i] = 0.0
        return
    if t >= times[b, j, m - 1]:
        dt = t - times[b, j, m - 1]
        for i in range(3):
            out[i] = positions[b, j, m - 1, i] + velocities[b, j, m - 1, i] * dt
            out[3 + i] = velocities[b, j, m - 1, i]
            out[6 + i] = 0.0
        return
    k = 0
    while times[b, j, k + 1] < t:
        k += 1
    h = times[b, j, k + 1] - times[b, j, k]
    s = (t - times[b, j, k]) / h
    s2 = s * s
    s3 = s2 * s
    h00 = 2.0 * s3 - 3.0 * s2 + 1.0
    h10 = s3 - 2.0 * s2 + s
    h01 = -2.0 * s3 + 3.0 * s2
    h11 = s3 - s2
    d00 = (6.0 * s2 - 6.0 * s) / h
    d10 = 3.0 * s2 - 4.0 * s + 1.0
    d01 = (-6.0 * s2 + 6.0 * s) / h
    d11 = 3.0 * s2 - 2.0 * s
    a00 = (12.0 * s - 6.0) / (h * h)
    a10 = (6.0 * s - 4.0) / h
    a01 = (-12.0 * s + 6.0) / (h * h)
    a11 = (6.0 * s - 2.0) / h
    for i in range(3):
        p0 = positions[b, j, k, i]
        p1 = positions[b, j, k + 1, i]
        v0 = velocities[b, j, k, i]
        v1 = velocities[b, j, k + 1, i]
        out[i] = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
        out[3 + i] = d00 * p0 + d10 * v0 + d01 * p1 + d11 * v1
        out[6 + i] = a00 * p0 + a10 * v0 + a01 * p1 + a11 * v1


@numba.njit(cache=True)
def _path_states(times, positions, velocities, m, ts, out):
    """:func:`path_state` at every time of ``ts`` into the rows of ``out``, compiled without fastmath, so that
    every operation rounds as the plain Python function does (equal to it bit for bit, by test)."""
    for i in range(ts.shape[0]):
        path_state(times, positions, velocities, 0, 0, m, ts[i], out[i])


def static(position) -> BodyPath:
    """A body at rest at ``position``."""
    return BodyPath([0.0], [position], [[0.0, 0.0, 0.0]])


def constant_velocity(position, velocity, t0: float = 0.0) -> BodyPath:
    """A body at ``position`` at time ``t0`` moving with constant ``velocity``."""
    return BodyPath([t0], [position], [velocity])


def waypoints(points, times, *, end_velocity_zero: bool = True) -> BodyPath:
    """Smooth flight through ``points`` at ``times`` (Catmull-Rom velocities).

    Starts and (by default) ends at rest, so the body hovers after the last waypoint,
    like a multirotor flying its own path.
    """
    pts = np.array(points, dtype=np.float64).reshape(-1, 3)
    ts = np.array(times, dtype=np.float64).reshape(-1)
    if pts.shape[0] != ts.size:
        raise ConfigError(f"waypoints: points ({pts.shape[0]}) and times ({ts.size}) must have the same length")
    require(ts.size >= 2, "waypoints.times", "at least two waypoints", ts.tolist())
    require(bool(np.all(np.diff(ts) > 0)), "waypoints.times", "strictly increasing", ts.tolist())
    vel = np.zeros_like(pts)
    for j in range(1, ts.size - 1):
        vel[j] = (pts[j + 1] - pts[j - 1]) / (ts[j + 1] - ts[j - 1])
    if not end_velocity_zero:
        vel[-1] = (pts[-1] - pts[-2]) / (ts[-1] - ts[-2])
    return BodyPath(ts, pts, vel)
