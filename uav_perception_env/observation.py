"""Observation vector layout: named slices over one flat float32 vector, defined once here.

Everything a controller needs to decide, so the NMPC and a learned agent see the same
information. All world-frame vectors are expressed in W; relative positions are
``other - own``. :data:`FIELD_SPECS` is the one place a field is declared: its size, unit,
meaning, bounds and observation noise. The compiled kernels take their offsets from
:meth:`ObservationLayout.offsets`, the observation space its bounds from :attr:`FieldSpec.bounds`,
the simulator its noise from :attr:`FieldSpec.noise`, and the env docstring its table from
:func:`markdown_table`.

Under ``sensing="camera"`` (:mod:`~uav_perception_env.sensing`) the target fields hold the
Kalman filter's estimate, and two fields follow ``target_camera``: ``target_visible`` and
``target_time_since_seen``. They are absent under ``"ideal"``, so the ideal layout (and every
policy trained on it) is unchanged.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from .state import GAMMA_START, state_size


@dataclass(frozen=True)
class FieldSpec:
    """One observation field.

    Attributes:
        name: key in :meth:`ObservationLayout.unpack`.
        size: entries, as a function of (K rotors, L_max obstacles, P preview times).
        size_text: the size as documented ("3", "K", "L_max x 3").
        unit: physical unit (``"-"`` for flags).
        meaning: one line.
        bounds: ``"position"``, ``"speed"``, ``"body_rate"``, ``"unit"`` ([-1, 1]), ``"rotor"``
            ([Omega_min, Omega_max]), ``"flag"`` ([0, 1]), ``"time"`` ([0, MAX_OBSERVED_TIME]) or
            ``"relative"`` (the arena's diameter); see :func:`~uav_perception_env.spaces.observation_space`.
        noise: ``"position"`` or ``"velocity"`` (:class:`~uav_perception_env.realism.Realism`'s
            observation noise applies), or ``None``.
        camera_only: present only under camera sensing.
        rows3: reshaped to (..., n, 3) by :meth:`ObservationLayout.unpack`.
        flag: the flag field whose entries say which of this field's entries hold a measurement (one flag
            per group of ``size / flag size`` entries: ``obstacle_mask`` per obstacle, ``has_reference``), or
            ``None``: padding is no measurement and gets no noise (:meth:`ObservationLayout.noise_plan`).
    """

    name: str
    size: object
    size_text: str
    unit: str
    meaning: str
    bounds: str
    noise: str | None = None
    camera_only: bool = False
    rows3: bool = False
    flag: str | None = None


FIELD_SPECS: tuple[FieldSpec, ...] = (
    FieldSpec("position", lambda k, l, p: 3, "3", "m", "own CoM position p", "position", "position"),
    FieldSpec("quaternion", lambda k, l, p: 4, "4", "-", "own attitude q (w, x, y, z), body to world", "unit"),
    FieldSpec("velocity", lambda k, l, p: 3, "3", "m/s", "own velocity v", "speed", "velocity"),
    FieldSpec("body_rates", lambda k, l, p: 3, "3", "rad/s", "own body rates omega", "body_rate"),
    FieldSpec("rotor_rates", lambda k, l, p: k, "K", "Hz", "rotor rates Omega_k", "rotor"),
    FieldSpec("target_rel_position", lambda k, l, p: 3, "3", "m",
              "p_tgt - p (camera sensing: the filter's estimate)", "relative", "position"),
    FieldSpec("target_velocity", lambda k, l, p: 3, "3", "m/s",
              "target velocity (camera sensing: the filter's estimate)", "speed", "velocity"),
    FieldSpec("target_camera", lambda k, l, p: 3, "3", "m",
              "target in the camera frame p^C_tgt (camera sensing: of the estimate)", "relative"),
    FieldSpec("target_visible", lambda k, l, p: 1, "1", "-",
              "1 if a target measurement reached the filter this step", "flag", camera_only=True),
    FieldSpec("target_time_since_seen", lambda k, l, p: 1, "1", "s",
              "age of the newest measurement in the filter (capture to now)", "time", camera_only=True),
    FieldSpec("obstacle_rel_positions", lambda k, l, p: 3 * l, "L_max x 3", "m",
              "p_obs_l - p (zero where masked)", "relative", "position", rows3=True, flag="obstacle_mask"),
    FieldSpec("obstacle_velocities", lambda k, l, p: 3 * l, "L_max x 3", "m/s",
              "obstacle velocities (zero where masked)", "speed", "velocity", rows3=True, flag="obstacle_mask"),
    FieldSpec("obstacle_mask", lambda k, l, p: l, "L_max", "-", "1 for a present obstacle, 0 for padding", "flag"),
    FieldSpec("reference_rel_positions", lambda k, l, p: 3 * p, "P x 3", "m",
              "p_ref(t + tau_j) - p for the preview times (zero without reference)", "relative", "position",
              rows3=True, flag="has_reference"),
    FieldSpec("reference_velocity", lambda k, l, p: 3, "3", "m/s", "v_ref(t)", "speed"),
    FieldSpec("has_reference", lambda k, l, p: 1, "1", "-", "1 if the scenario has a reference trajectory", "flag"),
    FieldSpec("time", lambda k, l, p: 1, "1", "s", "time since reset", "time"),
)
FIELD_NAMES: tuple[str, ...] = tuple(spec.name for spec in FIELD_SPECS)
NOISE_INDEX, NOISE_FLAG, NOISE_STD = 0, 1, 2  # rows of ObservationLayout.noise_plan
"""Every field in vector order; ``FIELD_NAMES.index(name)`` indexes :meth:`ObservationLayout.offsets`."""


def field_index(name: str) -> int:
    """Index of field ``name`` in :data:`FIELD_NAMES` (the kernels' offset table)."""
    return FIELD_NAMES.index(name)


def markdown_table(camera_sensing: bool = True) -> str:
    """The fields as a markdown table (size, unit, meaning), for docstrings and docs."""
    lines = ["| field | size | unit | meaning |", "|---|---|---|---|"]
    for spec in FIELD_SPECS:
        if spec.camera_only and not camera_sensing:
            continue
        note = " (camera sensing only)" if spec.camera_only else ""
        lines.append(f"| {spec.name} | {spec.size_text} | {spec.unit} | {spec.meaning}{note} |")
    return "\n".join(lines)


@dataclass(frozen=True)
class ObservationLayout:
    """Slices of each field for a platform with ``num_rotors`` rotors.

    ``camera_sensing`` adds the camera-only fields (:data:`FIELD_SPECS`).
    """

    num_rotors: int
    max_obstacles: int
    preview_times: tuple[float, ...]
    camera_sensing: bool = False

    def __getstate__(self) -> dict:
        """The fields only: the cached properties are rebuilt after unpickling (the specs hold lambdas)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @functools.cached_property
    def specs(self) -> tuple[FieldSpec, ...]:
        """The specs of the fields present, in vector order."""
        return tuple(s for s in FIELD_SPECS if self.camera_sensing or not s.camera_only)

    @functools.cached_property
    def fields(self) -> dict[str, int]:
        """Field names and sizes, in vector order."""
        k, l_max, n_prev = self.num_rotors, self.max_obstacles, len(self.preview_times)
        return {s.name: s.size(k, l_max, n_prev) for s in self.specs}

    @functools.cached_property
    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, size in self.fields.items():
            out[name] = slice(start, start + size)
            start += size
        return out

    @functools.cached_property
    def size(self) -> int:
        return sum(self.fields.values())

    def offset(self, name: str) -> int:
        return self.slices[name].start

    def offsets(self) -> np.ndarray:
        """Start of every field of :data:`FIELD_NAMES` (int64), -1 for a field not present: the
        kernels' offset table (they write a field at ``offsets[field_index(name)]``)."""
        sl = self.slices
        return np.array([sl[name].start if name in sl else -1 for name in FIELD_NAMES], dtype=np.int64)

    def noise_std(self, position_std: float, velocity_std: float) -> np.ndarray:
        """Per-entry std of the observation noise (float64, ``size``) from the fields' noise kinds."""
        std = np.zeros(self.size)
        by_kind = {"position": position_std, "velocity": velocity_std, None: 0.0}
        for spec, sl in zip(self.specs, self.slices.values(), strict=True):
            std[sl] = by_kind[spec.noise]
        return std

    def noise_plan(self, std: np.ndarray) -> np.ndarray:
        """The kernels' observation noise (float64, (3, n)): for each of the n entries with a std > 0 (``std``, as
        :meth:`noise_std` gives it), in vector order, its index (row ``NOISE_INDEX``), the index of the flag
        entry that says it holds a measurement this step or -1 (``NOISE_FLAG``, :attr:`FieldSpec.flag`), and its
        std (``NOISE_STD``). The kernel walks the n entries only, one normal draw each whose flag is not 0."""
        flag = np.full(self.size, -1.0)
        for spec, sl in zip(self.specs, self.slices.values(), strict=True):
            if spec.flag is not None and sl.stop > sl.start:
                flags = self.slices[spec.flag]
                group = (sl.stop - sl.start) // (flags.stop - flags.start)
                flag[sl] = flags.start + np.arange(sl.stop - sl.start) // group
        entries = np.flatnonzero(np.asarray(std) > 0.0)
        plan = np.empty((3, entries.size))
        plan[NOISE_INDEX], plan[NOISE_FLAG], plan[NOISE_STD] = entries, flag[entries], np.asarray(std)[entries]
        return plan

    def own_state(self, obs: np.ndarray) -> np.ndarray:
        """The plant state x = (p, q, v, omega, gamma) the observation carries (float64, n_x).

        The quaternion is renormalised and gamma_k = Omega_k^2 (eq. 4.7's rotor state).
        """
        obs = np.asarray(obs, dtype=np.float64)
        sl = self.slices
        x = np.empty(state_size(self.num_rotors))
        x[0:3] = obs[sl["position"]]
        q = obs[sl["quaternion"]]
        x[3:7] = q / max(float(np.linalg.norm(q)), 1e-12)
        x[7:10] = obs[sl["velocity"]]
        x[10:13] = obs[sl["body_rates"]]
        x[GAMMA_START:] = obs[sl["rotor_rates"]] ** 2
        return x

    def unpack(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Split an observation (or a batch, leading axes kept) into named arrays."""
        obs = np.asarray(obs)
        out = {}
        for spec, sl in zip(self.specs, self.slices.values(), strict=True):
            value = obs[..., sl]
            if spec.rows3:
                value = value.reshape(obs.shape[:-1] + (-1, 3))
            out[spec.name] = value
        return out
