"""Named platform presets: the thesis's cross quad (table 5.1) and three more.

Select by name with :func:`get_platform` (``"quad_x"``, ``"quad_plus"``, ``"hexa"``,
``"tilted_hexa"``) or pass a :class:`~uav_perception_env.platform.Platform`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .named import resolve_named
from .platform import Platform

# Table 5.1 (Bicego et al., 2020).
THESIS_MASS = 1.042  # kg
THESIS_THRUST_COEFFICIENT = 5.95e-4  # N / Hz^2
THESIS_DRAG_COEFFICIENT = 1e-5  # N m / Hz^2
THESIS_ARM_LENGTH = 0.23  # m
THESIS_INERTIA_DIAG = (0.015, 0.015, 0.070)  # kg m^2


def _ring(num: int, radius: float, phase: float) -> np.ndarray:
    angles = phase + 2.0 * np.pi * np.arange(num) / num
    return np.stack([radius * np.cos(angles), radius * np.sin(angles), np.zeros(num)], axis=1)


def quad_x() -> Platform:
    """Cross quadrotor of the thesis, table 5.1 (rotor 1 front-left, CCW)."""
    d = THESIS_ARM_LENGTH / np.sqrt(2.0)
    positions = d * np.array([[1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [-1.0, -1.0, 0.0], [-1.0, 1.0, 0.0]])
    return Platform(
        name="quad_x",
        mass=THESIS_MASS,
        inertia=np.diag(THESIS_INERTIA_DIAG),
        rotor_positions=positions,
        rotor_axes=np.tile([0.0, 0.0, 1.0], (4, 1)),
        spin_directions=np.array([1.0, -1.0, 1.0, -1.0]),
        thrust_coefficient=THESIS_THRUST_COEFFICIENT,
        drag_coefficient=THESIS_DRAG_COEFFICIENT,
    )


def quad_plus() -> Platform:
    """Plus quadrotor: the thesis quad with arms on the body axes (fig. 4.1b)."""
    return quad_x().with_changes(
        name="quad_plus",
        rotor_positions=_ring(4, THESIS_ARM_LENGTH, 0.0),
    )


HEXA_MASS = 1.5  # kg
HEXA_ARM_LENGTH = 0.3  # m
HEXA_INERTIA_DIAG = (0.03, 0.03, 0.06)  # kg m^2


def hexa() -> Platform:
    """Flat (coplanar, under-actuated) hexarotor with alternating spin directions."""
    return Platform(
        name="hexa",
        mass=HEXA_MASS,
        inertia=np.diag(HEXA_INERTIA_DIAG),
        rotor_positions=_ring(6, HEXA_ARM_LENGTH, np.pi / 6.0),
        rotor_axes=np.tile([0.0, 0.0, 1.0], (6, 1)),
        spin_directions=np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0]),
        thrust_coefficient=THESIS_THRUST_COEFFICIENT,
        drag_coefficient=THESIS_DRAG_COEFFICIENT,
    )


TILT_ANGLE = np.deg2rad(20.0)  # rad, alternating tilt about each arm (Franchi et al., 2018)


def tilted_hexa() -> Platform:
    """Fully-actuated hexarotor: each rotor tilted by +-20 deg about its arm (rank [F_c; M_c] = 6)."""
    positions = _ring(6, HEXA_ARM_LENGTH, np.pi / 6.0)
    axes = []
    for k, p in enumerate(positions):
        arm = p / np.linalg.norm(p)
        tilt = TILT_ANGLE * (1.0 if k % 2 == 0 else -1.0)
        # Rotate e3 about the arm direction by the tilt angle (Rodrigues).
        e3 = np.array([0.0, 0.0, 1.0])
        axis = e3 * np.cos(tilt) + np.cross(arm, e3) * np.sin(tilt)
        axes.append(axis / np.linalg.norm(axis))
    return hexa().with_changes(name="tilted_hexa", rotor_axes=np.array(axes))


PRESETS: dict[str, Callable[[], Platform]] = {
    "quad_x": quad_x,
    "quad_plus": quad_plus,
    "hexa": hexa,
    "tilted_hexa": tilted_hexa,
}


def get_platform(platform: str | Platform) -> Platform:
    """Return a preset by name, or ``platform`` itself if it already is a :class:`Platform`."""
    return resolve_named(platform, Platform, "platform", PRESETS)
