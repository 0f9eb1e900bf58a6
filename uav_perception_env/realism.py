"""Optional realism for robustness studies: model mismatch, wind, observation noise.

Everything is off in the thesis ids. Each episode draws its perturbation from the env's
``np_random``, so a seed fixes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .errors import require
from .platform import Platform, ScaledPlants
from .scenarios import unit_to_range

NUM_GUSTS = 3  # sinusoids per axis in the gust model


def _check_range(name: str, value: tuple[float, float], lo_allowed: float) -> None:
    require(np.shape(value) == (2,) and lo_allowed < value[0] <= value[1], f"Realism.{name}",
            f"a (low, high) pair with {lo_allowed} < low <= high", value)


@dataclass(frozen=True)
class Realism:
    """Perturbations of the plant relative to the nominal platform.

    Attributes:
        mass_scale: (low, high), uniform factor on the mass.
        inertia_scale: (low, high), uniform factor on J.
        thrust_scale: (low, high), uniform factor on c_f (and so on F_c, M_c's thrust part).
        wind_force: maximum magnitude of a constant horizontal wind force [N].
        gust_force: amplitude of gusts per axis [N]: a sum of sinusoids of random
            frequency in ``gust_frequency`` [Hz] and random phase.
        gust_frequency: (low, high) [Hz].
        position_noise: std of Gaussian noise on observed positions [m].
        velocity_noise: std of Gaussian noise on observed velocities [m/s].
    """

    mass_scale: tuple[float, float] = (1.0, 1.0)
    inertia_scale: tuple[float, float] = (1.0, 1.0)
    thrust_scale: tuple[float, float] = (1.0, 1.0)
    wind_force: float = 0.0
    gust_force: float = 0.0
    gust_frequency: tuple[float, float] = (0.1, 1.0)
    position_noise: float = 0.0
    velocity_noise: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mass_scale", "inertia_scale", "thrust_scale"):
            _check_range(name, getattr(self, name), 0.0)
        _check_range("gust_frequency", self.gust_frequency, 0.0)
        for name in ("wind_force", "gust_force", "position_noise", "velocity_noise"):
            value = getattr(self, name)
            require(np.isfinite(value) and value >= 0, f"Realism.{name}", "finite and >= 0", value)

    @property
    def plant_draws(self) -> int:
        """Unit draws per episode for the plant: its mass, inertia and thrust factors, if it is perturbed."""
        return 0 if self.mass_scale == self.inertia_scale == self.thrust_scale == (1.0, 1.0) else 3

    @property
    def wind_draws(self) -> int:
        """Unit draws per episode for the wind, after the plant's: the mean wind's heading and magnitude (if
        any), then the gusts' amplitudes, frequencies and phases (if any)."""
        return 2 * (self.wind_force > 0) + 3 * NUM_GUSTS * 3 * (self.gust_force > 0)

    def plants(self, platform: Platform, u: np.ndarray) -> list[Platform]:
        """The plants of W episodes from their unit draws ``u`` (W, plant_draws) (the nominal platform when
        nothing is perturbed): :meth:`~uav_perception_env.platform.Platform.scaled_many`."""
        if not self.plant_draws:
            return [platform] * u.shape[0]
        return self.scaled_plants(platform, u).plants

    def scaled_plants(self, platform: Platform, u: np.ndarray) -> ScaledPlants:
        """:meth:`plants` of a perturbed plant (``plant_draws`` > 0) with their stacked arrays
        (:meth:`~uav_perception_env.platform.Platform.scaled_batch`)."""
        low, high = np.array((self.mass_scale, self.inertia_scale, self.thrust_scale), dtype=np.float64).T
        return platform.scaled_batch(unit_to_range(u, low, high))

    def winds(self, u: np.ndarray) -> np.ndarray:
        """Wind parameters (W, 1 + 3 * NUM_GUSTS, 3) of W episodes from their unit draws ``u`` (W, wind_draws):
        per episode the mean force, then the gusts' amplitude, frequency and phase (:func:`_winds`)."""
        wind = np.zeros((u.shape[0], 1 + 3 * NUM_GUSTS, 3))
        _winds(np.ascontiguousarray(u, dtype=np.float64), self.wind_force, self.gust_force,
               *map(float, self.gust_frequency), wind)
        return wind

    def sample_platform(self, platform: Platform, rng: np.random.Generator) -> Platform:
        """The plant's platform for one episode (the nominal one when nothing is perturbed)."""
        return self.plants(platform, rng.random((1, self.plant_draws)))[0]

    def sample_wind(self, rng: np.random.Generator) -> np.ndarray:
        """Wind parameters (1 + 3 * NUM_GUSTS, 3) of one episode: mean force, then gust amplitude, frequency,
        phase."""
        return self.winds(rng.random((1, self.wind_draws)))[0]


@numba.njit(cache=True, nogil=True)
def _winds(u, wind_force, gust_force, frequency_low, frequency_high, wind):
    """:meth:`Realism.winds` into ``wind`` (zeros): the mean force from (heading, magnitude) draws if ``wind_force``
    > 0, then blocks of NUM_GUSTS x 3 amplitude, frequency and phase draws if ``gust_force`` > 0, each uniform as
    ``rng.uniform`` computes it (``low + (high - low) u``), compiled without fastmath (cos, sin: libm's, as NumPy's)."""
    g, two_pi = NUM_GUSTS, 2 * np.pi
    amplitude = gust_force / NUM_GUSTS
    for w in range(u.shape[0]):
        i = 0
        if wind_force > 0:
            heading = 0.0 + (two_pi - 0.0) * u[w, 0]
            magnitude = 0.0 + (wind_force - 0.0) * u[w, 1]
            wind[w, 0, 0], wind[w, 0, 1] = magnitude * math.cos(heading), magnitude * math.sin(heading)
            i = 2
        if gust_force > 0:
            for j in range(g):
                for a in range(3):
                    wind[w, 1 + j, a] = amplitude * (0.5 + (1.0 - 0.5) * u[w, i + j * 3 + a])
                    f = u[w, i + 3 * g + j * 3 + a]
                    wind[w, 1 + g + j, a] = frequency_low + (frequency_high - frequency_low) * f
                    wind[w, 1 + 2 * g + j, a] = 0.0 + (two_pi - 0.0) * u[w, i + 6 * g + j * 3 + a]


ROBUSTNESS = Realism(
    mass_scale=(0.85, 1.15),
    inertia_scale=(0.8, 1.2),
    thrust_scale=(0.9, 1.1),
    wind_force=1.0,
    gust_force=0.5,
    position_noise=0.01,
    velocity_noise=0.02,
)
"""The mismatch used by the randomized ids and the robustness benchmark."""
