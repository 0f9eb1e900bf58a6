"""Camera-limited sensing of the target: the measurement model and a constant-velocity Kalman filter.

Under ``sensing="ideal"`` (default) the observation carries the target's exact relative position
and velocity. Under ``sensing="camera"`` (or a :class:`Sensing`) the onboard camera measures the
target only while it is inside the camera's FoV (eq. 4.16-4.19) and within ``max_range`` (the UVDAR
sensor the thesis cites localises up to about 15 m), and a Kalman filter on the target's world
position and velocity turns the measurements into what the observation carries. Everything runs
inside the compiled step; the functions below compile with numba (see :mod:`~uav_perception_env.kernels`).

Measurement of the relative position r = p_tgt - p (distance d = ||r||, line of sight u = r / d)::

    z = r + d sigma_b (n_1 e_1 + n_2 e_2) + d sigma_r n_3 u,   n_i ~ N(0, 1)

with e_1, e_2 orthonormal and perpendicular to u: a bearing error of std ``bearing_std`` [rad]
in every image direction (small angles) and a range error of ``range_std`` times the distance.
A measurement is lost with probability ``dropout`` and reaches the filter ``latency`` control
periods after it was taken. The filter's measurement covariance is the same model at the
measured vector: R = (sigma_b d_z)^2 I + ((sigma_r d_z)^2 - (sigma_b d_z)^2) u_z u_z^T.

Filter (state p_tgt, v_tgt in W; T the control period; white-acceleration process noise of
spectral density q = ``process_noise``)::

    predict:  p <- p + T v,  P <- F P F^T + q [[T^3/3, T^2/2], [T^2/2, T]] (x) I_3
    update:   y = p_own + z taken tau = latency T ago, y ~ H x with H = [I, -tau I]

(the delayed measurement referred to the current state through the constant-velocity model;
the process noise over the delay is neglected). The episode starts with the target acquired:
at reset the filter is initialised from one measurement (same noise model, any distance or
direction) with velocity 0 and std ``initial_velocity_std``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._numba_cache import inlined
from .errors import ConfigError, require
from .rng import gaussian_next, uniform

SENSING_MODES = ("ideal", "camera")
MAX_LATENCY = 20  # control periods; the delay line has latency + 1 slots per world


@dataclass(frozen=True)
class Sensing:
    """The camera's target sensor (camera sensing; ``sensing="ideal"`` has none).

    Attributes:
        max_range: largest distance at which the target is measured [m] (UVDAR: about 15 m).
        bearing_std: std of the bearing error in each image direction [rad].
        range_std: std of the range error as a fraction of the distance [-].
        dropout: probability that a measurement in view is lost [-], in [0, 1).
        latency: control periods between taking a measurement and its use, an int in [0, 20].
        process_noise: q, spectral density of the target's white acceleration [m^2/s^3].
        initial_velocity_std: std of the initial velocity estimate (velocity 0) [m/s].

    The FoV is the env's camera's.
    """

    max_range: float = 15.0
    bearing_std: float = 0.01
    range_std: float = 0.05
    dropout: float = 0.05
    latency: int = 1
    process_noise: float = 0.5
    initial_velocity_std: float = 1.0

    def __post_init__(self) -> None:
        for name in ("max_range", "process_noise", "initial_velocity_std"):
            value = getattr(self, name)
            require(_real(value) and np.isfinite(value) and value > 0, f"Sensing.{name}", "a finite number > 0",
                    value)
        for name in ("bearing_std", "range_std"):
            value = getattr(self, name)
            require(_real(value) and np.isfinite(value) and value >= 0, f"Sensing.{name}", "a finite number >= 0",
                    value)
        require(_real(self.dropout) and 0.0 <= self.dropout < 1.0, "Sensing.dropout", "a number in [0, 1)",
                self.dropout)
        require(isinstance(self.latency, int | np.integer) and not isinstance(self.latency, bool)
                and 0 <= self.latency <= MAX_LATENCY, "Sensing.latency",
                f"an int in [0, {MAX_LATENCY}] control periods", self.latency)

    def as_array(self, noise: bool) -> np.ndarray:
        """The kernels' sensor row (``S_*``); ``noise``: the realism's observation noise is on."""
        row = np.zeros(SENSOR_SIZE)
        row[S_CAMERA] = 1.0
        row[S_MAX_RANGE], row[S_BEARING], row[S_RANGE] = self.max_range, self.bearing_std, self.range_std
        row[S_DROPOUT], row[S_LATENCY], row[S_Q] = self.dropout, self.latency, self.process_noise
        row[S_V0] = self.initial_velocity_std
        row[S_NOISE] = 1.0 if noise else 0.0
        return row


def _real(value: object) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def resolve_sensing(value: str | Sensing | dict | None) -> Sensing | None:
    """``"ideal"``/``None`` -> None, ``"camera"`` -> ``Sensing()``, a dict -> ``Sensing(**dict)``."""
    if value is None or (isinstance(value, str) and value == "ideal"):
        return None
    if isinstance(value, Sensing):
        return value
    if isinstance(value, str) and value == "camera":
        return Sensing()
    if isinstance(value, dict):
        try:
            return Sensing(**value)
        except TypeError as exc:
            raise ConfigError(f"sensing: {exc}") from exc
    raise ConfigError(f"sensing must be one of {SENSING_MODES}, a Sensing or a dict of its fields (got {value!r})")


def ideal_sensor_row(noise: bool) -> np.ndarray:
    """The sensor row of ideal sensing (``S_CAMERA`` = 0)."""
    row = np.zeros(SENSOR_SIZE)
    row[S_NOISE] = 1.0 if noise else 0.0
    return row


# sensor row
S_CAMERA, S_MAX_RANGE, S_BEARING, S_RANGE, S_DROPOUT, S_LATENCY, S_Q, S_V0, S_NOISE = range(9)
SENSOR_SIZE = 9
# per-world filter row: estimate (p, v), covariance P (6 x 6 row-major), steps since the last
# measurement arrived, whether one arrived this step, then the delay line's slots
F_X, F_P, F_SINCE, F_VISIBLE, F_SLOTS = 0, 6, 42, 43, 44
SLOT_VALID, SLOT_Y, SLOT_R = 0, 1, 4  # slot: valid, y (3), R (xx, xy, xz, yy, yz, zz)
SLOT_SIZE = 10
KF_SCRATCH = 36  # G (6 x 3), then K (6 x 3)
_SYM = ((0, 1, 2), (1, 3, 4), (2, 4, 5))  # R's entry (a, c) in the packed 6


def filter_size(sensing: Sensing | None) -> int:
    """Columns of the per-world filter row."""
    return F_SLOTS + SLOT_SIZE * ((0 if sensing is None else sensing.latency) + 1)


@inlined
def measure(rng, b, px, py, pz, rx, ry, rz, sensor, filt, slot):
    """Write a measurement of r = (rx, ry, rz), taken from own position p, into ``filt[b, slot:]``:
    y = p + z in W and its covariance R (see module)."""
    d = math.sqrt(rx * rx + ry * ry + rz * rz)
    if d < 1e-9:
        ux, uy, uz = 0.0, 0.0, 1.0
    else:
        ux, uy, uz = rx / d, ry / d, rz / d
    # e1 = u x (the world axis least aligned with u), normalised; e2 = u x e1
    if abs(ux) <= abs(uy) and abs(ux) <= abs(uz):
        ax, ay, az = 1.0, 0.0, 0.0
    elif abs(uy) <= abs(uz):
        ax, ay, az = 0.0, 1.0, 0.0
    else:
        ax, ay, az = 0.0, 0.0, 1.0
    e1x, e1y, e1z = uy * az - uz * ay, uz * ax - ux * az, ux * ay - uy * ax
    n1 = math.sqrt(e1x * e1x + e1y * e1y + e1z * e1z)
    e1x, e1y, e1z = e1x / n1, e1y / n1, e1z / n1
    e2x, e2y, e2z = uy * e1z - uz * e1y, uz * e1x - ux * e1z, ux * e1y - uy * e1x
    g1, state = gaussian_next(rng[b])
    g2, state = gaussian_next(state)
    g3, state = gaussian_next(state)
    rng[b] = state
    sb = d * sensor[S_BEARING]
    sr = d * sensor[S_RANGE]
    zx = rx + sb * (g1 * e1x + g2 * e2x) + sr * g3 * ux
    zy = ry + sb * (g1 * e1y + g2 * e2y) + sr * g3 * uy
    zz = rz + sb * (g1 * e1z + g2 * e2z) + sr * g3 * uz
    filt[b, slot + SLOT_VALID] = 1.0
    filt[b, slot + SLOT_Y] = px + zx
    filt[b, slot + SLOT_Y + 1] = py + zy
    filt[b, slot + SLOT_Y + 2] = pz + zz
    dz = math.sqrt(zx * zx + zy * zy + zz * zz)
    if dz < 1e-9:
        wx, wy, wz = 0.0, 0.0, 1.0
    else:
        wx, wy, wz = zx / dz, zy / dz, zz / dz
    vb = (dz * sensor[S_BEARING]) ** 2
    vr = (dz * sensor[S_RANGE]) ** 2
    floor = 1e-12  # keeps S invertible with zero noise stds
    r0 = slot + SLOT_R
    filt[b, r0] = vb + (vr - vb) * wx * wx + floor
    filt[b, r0 + 1] = (vr - vb) * wx * wy
    filt[b, r0 + 2] = (vr - vb) * wx * wz
    filt[b, r0 + 3] = vb + (vr - vb) * wy * wy + floor
    filt[b, r0 + 4] = (vr - vb) * wy * wz
    filt[b, r0 + 5] = vb + (vr - vb) * wz * wz + floor


@inlined
def in_view(cx, cy, cz, tan_h, tan_v, max_range):
    """The sensor can measure a target at camera point (cx, cy, cz): inside the FoV and the range."""
    return (cz > 0.0 and abs(cx) <= tan_h * cz and abs(cy) <= tan_v * cz
            and cx * cx + cy * cy + cz * cz <= max_range * max_range)


@inlined
def dropped(rng, b, sensor):
    """A measurement in view is lost (probability ``S_DROPOUT``; no draw when it is 0)."""
    return sensor[S_DROPOUT] > 0.0 and uniform(rng, b) < sensor[S_DROPOUT]


@inlined
def kf_init(b, filt, slot, sensor):
    """Estimate (position y, velocity 0) and covariance from the measurement in ``filt[b, slot:]``."""
    for i in range(F_SINCE):
        filt[b, i] = 0.0
    for a in range(3):
        filt[b, F_X + a] = filt[b, slot + SLOT_Y + a]
    for a in range(3):
        for c in range(3):
            filt[b, F_P + 6 * a + c] = filt[b, slot + SLOT_R + _SYM[a][c]]
        filt[b, F_P + 6 * (3 + a) + 3 + a] = sensor[S_V0] * sensor[S_V0]


@inlined
def kf_predict(b, filt, period, q):
    """One control period of the constant-velocity model (see module).

    With P = [[A, B], [B^T, C]] (A, C symmetric): A <- A + T (B + B^T) + T^2 C, B <- B + T C, C unchanged,
    then + Q; the upper triangle is computed (each entry read once) and mirrored, so P stays symmetric.
    """
    for a in range(3):
        filt[b, F_X + a] += period * filt[b, F_X + 3 + a]
    q11 = q * period * period * period / 3.0
    q12 = q * period * period / 2.0
    q22 = q * period
    p0 = F_P
    for a in range(3):
        for c in range(3):  # B (row a, column 3 + c): B + T C
            filt[b, p0 + 6 * a + 3 + c] += period * filt[b, p0 + 6 * (3 + a) + 3 + c]
        filt[b, p0 + 6 * a + 3 + a] += q12
        filt[b, p0 + 6 * (3 + a) + 3 + a] += q22
    for a in range(3):
        for c in range(a, 3):  # A + T B^T + T (B + T C), with the updated B
            v = (filt[b, p0 + 6 * a + c] + period * filt[b, p0 + 6 * (3 + a) + c]
                 + period * filt[b, p0 + 6 * a + 3 + c])
            if c == a:
                v += q11
            filt[b, p0 + 6 * a + c] = v
            filt[b, p0 + 6 * c + a] = v
    for a in range(3):
        for c in range(3):  # the lower-left block is B^T
            filt[b, p0 + 6 * (3 + c) + a] = filt[b, p0 + 6 * a + 3 + c]


@inlined
def kf_update(b, filt, slot, tau, kf):
    """Update with the measurement y in ``filt[b, slot:]`` taken tau ago (H = [I, -tau I]); ``kf`` is
    scratch of ``KF_SCRATCH`` entries."""
    p0 = F_P
    # G = P H^T (6 x 3), S = H P H^T + R, K = G S^-1
    for i in range(6):
        for a in range(3):
            kf[3 * i + a] = filt[b, p0 + 6 * i + a] - tau * filt[b, p0 + 6 * i + 3 + a]
    s00 = kf[0] - tau * kf[9] + filt[b, slot + SLOT_R]
    s01 = kf[1] - tau * kf[10] + filt[b, slot + SLOT_R + 1]
    s02 = kf[2] - tau * kf[11] + filt[b, slot + SLOT_R + 2]
    s11 = kf[4] - tau * kf[13] + filt[b, slot + SLOT_R + 3]
    s12 = kf[5] - tau * kf[14] + filt[b, slot + SLOT_R + 4]
    s22 = kf[8] - tau * kf[17] + filt[b, slot + SLOT_R + 5]
    c00 = s11 * s22 - s12 * s12
    c01 = s02 * s12 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    c11 = s00 * s22 - s02 * s02
    c12 = s01 * s02 - s00 * s12
    c22 = s00 * s11 - s01 * s01
    inv_det = 1.0 / (s00 * c00 + s01 * c01 + s02 * c02)
    i00, i01, i02 = c00 * inv_det, c01 * inv_det, c02 * inv_det
    i11, i12, i22 = c11 * inv_det, c12 * inv_det, c22 * inv_det
    for i in range(6):
        g0, g1, g2 = kf[3 * i], kf[3 * i + 1], kf[3 * i + 2]
        kf[18 + 3 * i] = g0 * i00 + g1 * i01 + g2 * i02
        kf[18 + 3 * i + 1] = g0 * i01 + g1 * i11 + g2 * i12
        kf[18 + 3 * i + 2] = g0 * i02 + g1 * i12 + g2 * i22
    nu0 = filt[b, slot + SLOT_Y] - (filt[b, F_X] - tau * filt[b, F_X + 3])
    nu1 = filt[b, slot + SLOT_Y + 1] - (filt[b, F_X + 1] - tau * filt[b, F_X + 4])
    nu2 = filt[b, slot + SLOT_Y + 2] - (filt[b, F_X + 2] - tau * filt[b, F_X + 5])
    for i in range(6):
        filt[b, F_X + i] += kf[18 + 3 * i] * nu0 + kf[18 + 3 * i + 1] * nu1 + kf[18 + 3 * i + 2] * nu2
    # P <- P - K G^T (symmetric: the upper triangle, mirrored)
    for i in range(6):
        k0, k1, k2 = kf[18 + 3 * i], kf[18 + 3 * i + 1], kf[18 + 3 * i + 2]
        for j in range(i, 6):
            v = filt[b, p0 + 6 * i + j] - (k0 * kf[3 * j] + k1 * kf[3 * j + 1] + k2 * kf[3 * j + 2])
            filt[b, p0 + 6 * i + j] = v
            filt[b, p0 + 6 * j + i] = v
