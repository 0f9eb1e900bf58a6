"""Pinhole camera on the vehicle (section 4.3).

Camera frame C: z along the optical axis, x right, y down. ``q_cb`` rotates camera
coordinates into the body frame: p^B = R(q_cb) p^C + O_C^B. The scalar functions below
compile with numba and build CasADi expressions (same source as the simulator).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._numba_cache import inlined
from .errors import ConfigError, require
from .geometry import rotate, rotate_inverse

THESIS_CAMERA_OFFSET = (0.1, 0.0, 0.0)  # m, O_C^B, section 5.2
THESIS_CAMERA_QUATERNION = (0.5, -0.5, 0.5, -0.5)  # q_C^B, section 5.2
THESIS_FOV = np.pi / 2.0  # rad, theta_h = theta_v


@dataclass(frozen=True, eq=False)
class Camera:
    """Pinhole camera mounted on the body.

    Attributes:
        offset: O_C^B, camera origin in the body frame [m].
        quaternion: q_C^B (w, x, y, z), camera-to-body rotation.
        fov_horizontal, fov_vertical: theta_h, theta_v [rad], in (0, pi).
    """

    offset: np.ndarray = THESIS_CAMERA_OFFSET
    quaternion: np.ndarray = THESIS_CAMERA_QUATERNION
    fov_horizontal: float = THESIS_FOV
    fov_vertical: float = THESIS_FOV

    def __post_init__(self) -> None:
        offset = np.array(self.offset, dtype=np.float64)
        require(offset.shape == (3,) and bool(np.all(np.isfinite(offset))), "Camera.offset",
                "a finite 3-vector", self.offset)
        quat = np.array(self.quaternion, dtype=np.float64)
        if quat.shape != (4,) or not np.all(np.isfinite(quat)):
            raise ConfigError(f"Camera.quaternion must be a finite 4-vector (got {self.quaternion!r})")
        require(abs(np.linalg.norm(quat) - 1.0) < 1e-6, "Camera.quaternion", "a unit quaternion",
                float(np.linalg.norm(quat)))
        for name in ("fov_horizontal", "fov_vertical"):
            value = getattr(self, name)
            require(0.0 < value < np.pi, f"Camera.{name}", "in (0, pi) rad", value)
        offset.setflags(write=False)
        quat.setflags(write=False)
        object.__setattr__(self, "offset", offset)
        object.__setattr__(self, "quaternion", quat)

    @property
    def tan_half_fov(self) -> tuple[float, float]:
        """(tan(theta_h / 2), tan(theta_v / 2))."""
        return float(np.tan(self.fov_horizontal / 2.0)), float(np.tan(self.fov_vertical / 2.0))

    @property
    def optical_axis_body(self) -> np.ndarray:
        """Camera z-axis expressed in the body frame."""
        return np.array(rotate(*self.quaternion, 0.0, 0.0, 1.0))


@inlined
def point_in_camera(px, py, pz, qw, qx, qy, qz, tx, ty, tz, cam_q, cam_offset):
    """World point t expressed in the camera frame, p^C (inverse of section 4.3.1's formula)."""
    bx, by, bz = rotate_inverse(qw, qx, qy, qz, tx - px, ty - py, tz - pz)
    return rotate_inverse(cam_q[0], cam_q[1], cam_q[2], cam_q[3],
                          bx - cam_offset[0], by - cam_offset[1], bz - cam_offset[2])


@inlined
def fov_linear_residuals(cx, cy, cz, tan_h, tan_v):
    """Linear FoV constraint values g <= 0 (eq. 4.19): (h-, h+, v-, v+)."""
    return (-tan_h * cz - cx, -tan_h * cz + cx, -tan_v * cz - cy, -tan_v * cz + cy)


@inlined
def in_field_of_view(cx, cy, cz, tan_h, tan_v):
    """True if the camera point is in front of the camera and inside both FoV angles (4.16-4.19)."""
    return cz > 0.0 and abs(cx) <= tan_h * cz and abs(cy) <= tan_v * cz


@inlined
def cos_beta_numeric(cx, cy, cz):
    """cos(beta_tgt) = z^C / ||p^C|| (eq. 4.22); 1 at zero distance by convention."""
    n = (cx * cx + cy * cy + cz * cz) ** 0.5
    if n < 1e-12:
        return 1.0
    return cz / n
