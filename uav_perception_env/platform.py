"""The multirotor platform: one frozen dataclass and the allocation it implies.

Conventions (docs/design.md): rotor ``k`` spins at ``Omega_k >= 0`` Hz, produces thrust
``f_k = c_f Omega_k^2 z_k`` along its unit axis ``z_k`` and drag torque
``tau_k = -sigma_k c_tau Omega_k^2 z_k`` (``sigma_k = +1`` for CCW, ``-1`` for CW).
With ``gamma_k = Omega_k^2`` the body force and torque are ``F_c gamma`` and ``M_c gamma``
(eq. 4.4-4.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numba
import numpy as np
from numpy.linalg import _umath_linalg

from .errors import ConfigError, require, require_number

GRAVITY = 9.81  # m/s^2, table 5.1
SCALAR_FIELDS = ("mass", "thrust_coefficient", "drag_coefficient", "omega_min", "omega_max", "omega_dot_min",
                 "omega_dot_max", "max_speed", "max_body_rate", "gravity")


def _frozen_array(value: object, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a numeric array of shape {shape} (got {value!r})") from exc
    ok = arr.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, arr.shape, strict=True))
    if not ok:
        raise ConfigError(f"{name} must have shape {shape} (got {arr.shape})")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite (got {arr.tolist()})")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Platform:
    """A generic multirotor with ``K >= 4`` rotors of arbitrary position and axis.

    Attributes:
        name: Human-readable identifier.
        mass: Total mass m [kg].
        inertia: Inertia J about the CoM in the body frame [kg m^2], (3, 3), SPD.
        rotor_positions: p_k^B, rotor hub positions in the body frame [m], (K, 3).
        rotor_axes: z_k^B, unit thrust axes in the body frame, (K, 3).
        spin_directions: sigma_k in {+1 (CCW), -1 (CW)}, (K,).
        thrust_coefficient: c_f [N/Hz^2].
        drag_coefficient: c_tau [N m/Hz^2].
        omega_min, omega_max: rotor-rate bounds [Hz] (section 4.1.3, 16 and 110).
        omega_dot_min, omega_dot_max: rotor-acceleration bounds [Hz/s] (-180, 180).
        max_speed: bound on |v| [m/s] (10).
        max_body_rate: bound on |omega| per axis [rad/s] (1).
        gravity: g [m/s^2].
    """

    name: str
    mass: float
    inertia: np.ndarray
    rotor_positions: np.ndarray
    rotor_axes: np.ndarray
    spin_directions: np.ndarray
    thrust_coefficient: float
    drag_coefficient: float
    omega_min: float = 16.0
    omega_max: float = 110.0
    omega_dot_min: float = -180.0
    omega_dot_max: float = 180.0
    max_speed: float = 10.0
    max_body_rate: float = 1.0
    gravity: float = GRAVITY
    axis_tolerance: float = field(default=1e-6, repr=False)

    def __post_init__(self) -> None:
        positions = _frozen_array(self.rotor_positions, "Platform.rotor_positions", (None, 3))
        k = positions.shape[0]
        require(k >= 4, "Platform.rotor_positions", "a (K, 3) array with K >= 4 rotors", k)
        object.__setattr__(self, "rotor_positions", positions)
        axes = _frozen_array(self.rotor_axes, "Platform.rotor_axes", (k, 3))
        norms = np.linalg.norm(axes, axis=1)
        require(
            bool(np.all(np.abs(norms - 1.0) <= self.axis_tolerance)),
            "Platform.rotor_axes", "unit vectors (norm 1 within 1e-6)", norms.round(6).tolist(),
        )
        object.__setattr__(self, "rotor_axes", axes)
        sigma = _frozen_array(self.spin_directions, "Platform.spin_directions", (k,))
        require(bool(np.all(np.isin(sigma, (-1.0, 1.0)))), "Platform.spin_directions",
                "+1 (CCW) or -1 (CW) for every rotor", sigma.tolist())
        object.__setattr__(self, "spin_directions", sigma)
        inertia = _frozen_array(self.inertia, "Platform.inertia", (3, 3))
        require(bool(np.allclose(inertia, inertia.T, atol=1e-12)), "Platform.inertia", "symmetric",
                inertia.tolist())
        require(bool(np.all(np.linalg.eigvalsh(inertia) > 0)), "Platform.inertia",
                "positive definite", np.linalg.eigvalsh(inertia).tolist())
        object.__setattr__(self, "inertia", inertia)
        for name in SCALAR_FIELDS:
            require_number(getattr(self, name), f"Platform.{name}")
        for name in ("mass", "thrust_coefficient", "gravity", "max_speed", "max_body_rate"):
            value = getattr(self, name)
            require(np.isfinite(value) and value > 0, f"Platform.{name}", "finite and > 0", value)
        require(np.isfinite(self.drag_coefficient) and self.drag_coefficient >= 0,
                "Platform.drag_coefficient", "finite and >= 0", self.drag_coefficient)
        require(np.isfinite(self.omega_min) and self.omega_min > 0, "Platform.omega_min",
                "finite and > 0 (rotors never stop or reverse, section 4.1.3)", self.omega_min)
        require(np.isfinite(self.omega_max) and self.omega_max > self.omega_min, "Platform.omega_max",
                f"finite and > omega_min = {self.omega_min}", self.omega_max)
        # A motor has a finite acceleration: an inf bound would put inf into the first step's rotor input.
        require(np.isfinite(self.omega_dot_min) and self.omega_dot_min < 0, "Platform.omega_dot_min",
                "finite and < 0 Hz/s", self.omega_dot_min)
        require(np.isfinite(self.omega_dot_max) and self.omega_dot_max > 0, "Platform.omega_dot_max",
                "finite and > 0 Hz/s", self.omega_dot_max)
        gamma = self.hover_gamma  # raises if the platform cannot hover
        assert gamma.shape == (k,)

    @property
    def num_rotors(self) -> int:
        """K, the number of rotors."""
        return int(self.rotor_positions.shape[0])

    @cached_property
    def force_matrix(self) -> np.ndarray:
        """F_c in R^{3 x K}: body force per unit gamma (eq. 4.4, sigma folded into the drag)."""
        out = (self.thrust_coefficient * self.rotor_axes).T.copy()
        out.setflags(write=False)
        return out

    @cached_property
    def _moment_arms(self) -> np.ndarray:
        """p_k x z_k (K, 3): thrust moment per unit thrust, a function of the geometry only."""
        return np.cross(self.rotor_positions, self.rotor_axes)

    @cached_property
    def _drag_torques(self) -> np.ndarray:
        """-sigma_k c_tau z_k (K, 3): drag torque per unit gamma."""
        return -(self.spin_directions * self.drag_coefficient)[:, None] * self.rotor_axes

    @cached_property
    def torque_matrix(self) -> np.ndarray:
        """M_c in R^{3 x K}: body torque per unit gamma (eq. 4.5)."""
        out = (self.thrust_coefficient * self._moment_arms + self._drag_torques).T.copy()
        out.setflags(write=False)
        return out

    @cached_property
    def allocation_matrix(self) -> np.ndarray:
        """[F_c; M_c] in R^{6 x K}; rank 6 means fully actuated."""
        out = np.vstack([self.force_matrix, self.torque_matrix])
        out.setflags(write=False)
        return out

    @cached_property
    def inertia_inv(self) -> np.ndarray:
        """J^{-1}."""
        out = np.linalg.inv(self.inertia)
        out.setflags(write=False)
        return out

    @property
    def is_fully_actuated(self) -> bool:
        """True when force and torque can be set independently (rank [F_c; M_c] = 6)."""
        return int(np.linalg.matrix_rank(self.allocation_matrix)) == 6

    @cached_property
    def hover_gamma(self) -> np.ndarray:
        """Minimum-norm gamma = Omega^2 that hovers level (F_c gamma = m g e3, M_c gamma = 0).

        Raises:
            ConfigError: if no such gamma exists within [omega_min^2, omega_max^2].
        """
        gamma = hover_gammas(self.allocation_matrix[None], np.array([self.mass * self.gravity]), self.omega_min,
                             self.omega_max)[0]
        gamma.setflags(write=False)
        return gamma

    @property
    def hover_omega(self) -> np.ndarray:
        """Rotor rates [Hz] at level hover, sqrt(hover_gamma)."""
        return np.sqrt(self.hover_gamma)

    def scaled(self, *, mass: float, inertia: float, thrust: float) -> Platform:
        """A copy with m, J and c_f multiplied by these factors (a plant perturbation, see
        :meth:`~uav_perception_env.realism.Realism.sample_platform`), as ``with_changes`` builds it:
        :meth:`scaled_many` with one row.

        Raises:
            ConfigError: for a factor that is not finite and > 0, or a plant that cannot hover.
        """
        for name, factor in (("mass", mass), ("inertia", inertia), ("thrust", thrust)):
            require_number(factor, f"Platform.scaled({name}=...)")
        return self.scaled_many(np.array([[mass, inertia, thrust]], dtype=np.float64))[0]

    def scaled_many(self, factors: np.ndarray) -> list[Platform]:
        """Copies with m, J and c_f multiplied by the rows (mass, inertia, thrust) of ``factors`` (W, 3),
        as ``with_changes`` builds them, bit for bit: :meth:`scaled_batch`'s plants.

        Raises:
            ConfigError: for a factor that is not finite and > 0, or a plant that cannot hover.
        """
        return self.scaled_batch(factors).plants

    def scaled_batch(self, factors: np.ndarray) -> ScaledPlants:
        """:meth:`scaled_many`'s plants with the stacked arrays they are views of: their derived matrices and
        hover rates are computed for all rows at once (a vector env draws one plant per episode, several per step).

        Positive factors keep every property ``__post_init__`` checks except the hover's feasibility,
        which is checked; the rest is not checked again. The geometry's terms of M_c are shared with this
        platform; each plant's arrays are read-only views of the batch's.

        Raises:
            ConfigError: for a factor that is not finite and > 0, or a plant that cannot hover.
        """
        factors = np.asarray(factors, dtype=np.float64)
        require(factors.ndim == 2 and factors.shape[1] == 3, "Platform.scaled_many(factors)",
                "a (W, 3) array of (mass, inertia, thrust) factors", factors.shape)
        bad = ~(np.isfinite(factors) & (factors > 0))
        if bad.any():  # the first column with a bad factor, its first one
            col = int(np.flatnonzero(bad.any(axis=0))[0])
            require(False, f"Platform.scaled({('mass', 'inertia', 'thrust')[col]}=...)", "finite and > 0",
                    float(factors[bad[:, col], col][0]))
        # Each operation as the nominal platform's properties do it on one plant, elementwise (compiled without
        # fastmath): the same bits. J^-1 by NumPy's own gufunc (LAPACK's gesv, as np.linalg.inv).
        num, k = factors.shape[0], self.num_rotors
        mass, thrust, inertia = np.empty(num), np.empty(num), np.empty((num, 3, 3))
        allocation = np.empty((num, 6, k))
        _scale_plants(factors, self.mass, self.inertia, self.thrust_coefficient, self.rotor_axes, self._moment_arms,
                      self._drag_torques, mass, inertia, thrust, allocation)
        with np.errstate(call=_inverse_failed, invalid="call", over="ignore", divide="ignore", under="ignore"):
            inertia_inv = _umath_linalg.inv(inertia, signature="d->d")
        force, torque = allocation[:, :3], allocation[:, 3:]
        gamma = hover_gammas(allocation, mass * self.gravity, self.omega_min, self.omega_max)
        arrays = {"inertia": inertia, "force_matrix": force, "torque_matrix": torque, "allocation_matrix": allocation,
                  "inertia_inv": inertia_inv, "hover_gamma": gamma}
        for arr in arrays.values():
            arr.setflags(write=False)
        shared = {name: getattr(self, name) for name in _SHARED_WHEN_SCALED}
        names = tuple(arrays)
        plants = []
        for m, c, *rows in zip(mass.tolist(), thrust.tolist(), *arrays.values(), strict=True):
            plant = object.__new__(Platform)
            plant.__dict__.update(shared)
            plant.__dict__.update(zip(names, rows, strict=True), mass=m, thrust_coefficient=c)
            plants.append(plant)
        return ScaledPlants(plants, mass, self.gravity, inertia, inertia_inv, force, torque, gamma)

    def with_changes(self, **changes: object) -> Platform:
        """A copy with some fields replaced (validated again), e.g. a perturbed mass."""
        values = {f: getattr(self, f) for f in self.__dataclass_fields__}
        values.update(changes)
        return Platform(**values)


@dataclass(frozen=True)
class ScaledPlants:
    """The plants of :meth:`Platform.scaled_batch` (W of them) and the stacked arrays their fields are views of
    (read-only): mass (W,), gravity (the nominal platform's), J and J^-1 (W, 3, 3), F_c and M_c (W, 3, K) and the
    hover gamma (W, K)."""

    plants: list[Platform]
    mass: np.ndarray
    gravity: float
    inertia: np.ndarray
    inertia_inv: np.ndarray
    force_matrix: np.ndarray
    torque_matrix: np.ndarray
    hover_gamma: np.ndarray


def hover_gammas(allocation: np.ndarray, weight: np.ndarray, omega_min: float, omega_max: float) -> np.ndarray:
    """Minimum-norm hover gamma of each plant of a stack: ``allocation[w] @ gamma[w] = (0, 0, weight[w], 0, 0, 0)``
    (``allocation`` (W, 6, K) = [F_c; M_c], ``weight`` (W,) = m g), solved as ``np.linalg.lstsq(allocation[w],
    wrench, rcond=None)`` solves it (LAPACK's gelsd), bit for bit, in one call for the stack.

    Raises:
        ConfigError: for the first plant whose wrench has no solution or whose hover rates leave
            [omega_min, omega_max].
    """
    num, rows, cols = allocation.shape
    wrench = np.zeros((num, rows, 1))
    wrench[:, 2, 0] = weight
    # np.linalg.lstsq is this gufunc for one matrix (numpy/linalg/_linalg.py), with its rcond=None.
    with np.errstate(call=_lstsq_failed, invalid="call", over="ignore", divide="ignore", under="ignore"):
        gamma = _umath_linalg.lstsq(allocation, wrench, np.finfo(np.float64).eps * max(rows, cols),
                                    signature="ddd->ddid")[0][..., 0]
    residual, bad_residual, bad_range = _hover_checks(allocation, gamma, weight, omega_min**2, omega_max**2)
    if bad_residual >= 0:
        raise ConfigError(
            "Platform allocation must be able to hover level: [F_c; M_c] gamma = (0, 0, m g, 0, 0, 0) "
            f"has no solution (residual {residual:.3g} N); check rotor_axes, spin_directions and "
            "rotor_positions"
        )
    if bad_range >= 0:
        raise ConfigError(
            "Platform hover rotor rates must lie in [omega_min, omega_max] = "
            f"[{omega_min}, {omega_max}] Hz (got {np.sqrt(np.maximum(gamma[bad_range], 0)).round(2).tolist()}); "
            "check mass and thrust_coefficient"
        )
    return gamma


@numba.njit(cache=True, nogil=True)
def _hover_checks(allocation, gamma, weight, gamma_low, gamma_high):
    """The first plant whose hover wrench is not met (residual norm > 1e-8 m g), its residual, and the first whose
    gamma leaves [gamma_low, gamma_high] by more than 1e-9 (-1: none). Only tests: a residual of a solvable plant is
    round-off, eight orders below the bound."""
    bad_residual, bad_range, residual = -1, -1, 0.0
    for w in range(allocation.shape[0]):
        total = 0.0
        for r in range(allocation.shape[1]):
            e = -weight[w] if r == 2 else 0.0
            for k in range(allocation.shape[2]):
                e += allocation[w, r, k] * gamma[w, k]
            total += e * e
        if bad_residual < 0 and math.sqrt(total) > 1e-8 * weight[w]:
            bad_residual, residual = w, math.sqrt(total)
        for k in range(gamma.shape[1]):
            if bad_range < 0 and (gamma[w, k] < gamma_low - 1e-9 or gamma[w, k] > gamma_high + 1e-9):
                bad_range = w
    return residual, bad_residual, bad_range


@numba.njit(cache=True, nogil=True)
def _scale_plants(factors, mass0, inertia0, thrust0, axes, arms, drag, mass, inertia, thrust, allocation):
    """Plant w of ``factors[w]`` = (mass, inertia, thrust) factors: m, J, c_f scaled, and [F_c; M_c] (6, K) with
    F_c = c_f z_k^T, M_c = c_f (p_k x z_k)^T + drag^T (:attr:`Platform.force_matrix`, :attr:`Platform.torque_matrix`),
    each entry by the same operations as the properties: the same bits."""
    for w in range(factors.shape[0]):
        mass[w] = mass0 * factors[w, 0]
        c = thrust0 * factors[w, 2]
        thrust[w] = c
        for r in range(3):
            for q in range(3):
                inertia[w, r, q] = inertia0[r, q] * factors[w, 1]
        for k in range(axes.shape[0]):
            for a in range(3):
                allocation[w, a, k] = c * axes[k, a]
                allocation[w, 3 + a, k] = c * arms[k, a] + drag[k, a]


def _inverse_failed(err: str, flag: int) -> None:
    raise np.linalg.LinAlgError("Singular matrix (a scaled plant's inertia)")


def _lstsq_failed(err: str, flag: int) -> None:
    raise np.linalg.LinAlgError("SVD did not converge in Linear Least Squares (the hover rotor rates)")


SCALED_FIELDS = ("mass", "inertia", "thrust_coefficient")
# What a scaled plant (Platform.scaled) shares with its nominal platform: the fields it does not scale and
# the cached terms of the geometry alone.
_SHARED_WHEN_SCALED = (*(f for f in Platform.__dataclass_fields__ if f not in SCALED_FIELDS), "_moment_arms",
                       "_drag_torques")
