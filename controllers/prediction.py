"""Stage parameters over the horizon from an observation (section 4.2: predicted obstacles).

Target and obstacles are extrapolated at constant velocity from the observed relative
positions and velocities (default), or read from the episode's known paths (the
scenario of the reset info). The reference p~, v~, a~ comes from the scenario's reference
path, or, without a scenario, from the observation's preview (interpolated, then extended at
the reference velocity).
"""

from __future__ import annotations

import functools

import numpy as np

from uav_perception_env.errors import ConfigError
from uav_perception_env.observation import ObservationLayout
from uav_perception_env.scenarios import Scenario

from .ocp import ParameterLayout

PREDICTIONS = ("constant_velocity", "known")
PARKED_DISTANCE = 1e3  # m, where an absent obstacle slot is placed


def horizon_parameters(fields: dict[str, np.ndarray], layout: ParameterLayout, horizon: int, dt: float, *,
                       d_target: float, d_min: float, prediction: str = "constant_velocity",
                       scenario: Scenario | None = None, preview_times: tuple[float, ...] = (0.0, 0.25, 0.5),
                       model_error: np.ndarray | None = None) -> np.ndarray:
    """Parameters p_0..p_N, shape (N + 1, n_p), from an unpacked observation ``fields``.

    ``model_error``: the model's error terms (:class:`~controllers.disturbance.ModelErrorObserver`), held over
    the horizon; ``None`` leaves them zero (the nominal model).
    """
    if prediction not in PREDICTIONS:
        raise ConfigError(f"prediction must be one of {PREDICTIONS} (got {prediction!r})")
    if prediction == "known" and scenario is None:
        raise ConfigError("prediction='known' needs the episode's scenario (pass reset info to NMPCPolicy.reset)")
    taus = _taus(horizon, dt)
    t = float(fields["time"][0])
    own = np.asarray(fields["position"], dtype=float)
    # every column is affine in tau here: p_i = base + tau_i * rate (constant velocity; a fixed value adds
    # tau * 0, exactly), built on (n_p,) vectors and broadcast once; the known paths and the reference
    # overwrite their columns below
    base, rate = np.zeros(layout.size), np.zeros(layout.size)
    if prediction != "known":
        vel = np.asarray(fields["target_velocity"], dtype=float)
        base[layout.target_position] = own + fields["target_rel_position"]
        rate[layout.target_position] = vel
        base[layout.target_velocity] = vel
    rel = np.asarray(fields["obstacle_rel_positions"], dtype=float)
    vel = np.asarray(fields["obstacle_velocities"], dtype=float)
    mask = (np.asarray(fields["obstacle_mask"], dtype=float) > 0.5).tolist()
    for j in range(layout.num_obstacles):
        sl = slice(layout.obstacles.start + 3 * j, layout.obstacles.start + 3 * j + 3)
        if j < len(mask) and mask[j]:
            base[sl] = own + rel[j]
            rate[sl] = vel[j]
        else:
            base[sl] = own + PARKED_DISTANCE * (1.0 + j)
    base[layout.reference_position] = own
    base[layout.target_distance] = d_target
    base[layout.d_min] = d_min
    if model_error is not None:
        base[layout.model_error] = np.asarray(model_error, dtype=float)
    ps = base + taus[:, None] * rate
    if prediction == "known":
        ps[:, layout.target_position], ps[:, layout.target_velocity], _ = scenario.target.state(t + taus)
        for j, path in enumerate(scenario.obstacles[: min(len(mask), layout.num_obstacles)]):
            if mask[j]:
                start = layout.obstacles.start + 3 * j
                ps[:, start:start + 3] = path.state(t + taus)[0]
    if scenario is not None and scenario.reference is not None:
        p, v, a = scenario.reference.state(t + taus)
        ps[:, layout.reference_position] = p
        ps[:, layout.reference_velocity] = v
        ps[:, layout.reference_acceleration] = a
    elif float(fields["has_reference"][0]) > 0.5:
        pts = own[None, :] + np.asarray(fields["reference_rel_positions"], dtype=float)
        ref_v = np.asarray(fields["reference_velocity"], dtype=float)
        pt = np.asarray(preview_times, dtype=float)
        for i in range(3):
            ps[:, layout.reference_position.start + i] = np.interp(taus, pt, pts[:, i])
        beyond = taus > pt[-1]
        ps[beyond, layout.reference_position] = pts[-1] + (taus[beyond] - pt[-1])[:, None] * ref_v[None, :]
        ps[:, layout.reference_velocity] = ref_v[None, :]
    return ps


@functools.lru_cache(maxsize=16)
def _taus(horizon: int, dt: float) -> np.ndarray:
    """tau_i = i dt, i = 0..N (read-only, cached per horizon and dt)."""
    taus = dt * np.arange(horizon + 1)
    taus.flags.writeable = False
    return taus


def unpack(layout: ObservationLayout, obs: np.ndarray) -> dict[str, np.ndarray]:
    """Named fields of one observation as float64 arrays."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.shape != (layout.size,):
        raise ValueError(f"observation must have shape ({layout.size},) (got {obs.shape})")
    return layout.unpack(obs)
