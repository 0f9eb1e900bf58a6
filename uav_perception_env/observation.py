"""Observation vector layout: named slices over one flat float32 vector.

Everything a controller needs to decide, so the NMPC and a learned agent see the same
information. All world-frame vectors are expressed in W; relative positions are
``other - own``.

======================  ============  ==============================================  ======
field                   size          meaning                                         unit
======================  ============  ==============================================  ======
position                3             own CoM position p                              m
quaternion              4             own attitude q (w, x, y, z), body to world      -
velocity                3             own velocity v                                  m/s
body_rates              3             own body rates omega                            rad/s
rotor_rates             K             rotor rates Omega_k                             Hz
target_rel_position     3             p_tgt - p                                       m
target_velocity         3             target velocity                                 m/s
target_camera           3             target in the camera frame p^C_tgt              m
obstacle_rel_positions  L_max x 3     p_obs_l - p (zero where masked)                 m
obstacle_velocities     L_max x 3     obstacle velocities (zero where masked)         m/s
obstacle_mask           L_max         1 for a present obstacle, 0 for padding         -
reference_rel_positions P x 3         p_ref(t + tau_j) - p for the preview times      m
reference_velocity      3             v_ref(t)                                        m/s
has_reference           1             1 if the scenario has a reference trajectory    -
time                    1             time since reset                                s
======================  ============  ==============================================  ======
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .state import GAMMA_START, state_size


@dataclass(frozen=True)
class ObservationLayout:
    """Slices of each field for a platform with ``num_rotors`` rotors."""

    num_rotors: int
    max_obstacles: int
    preview_times: tuple[float, ...]

    @property
    def fields(self) -> dict[str, int]:
        """Field names and sizes, in vector order."""
        k, l_max, n_prev = self.num_rotors, self.max_obstacles, len(self.preview_times)
        return {
            "position": 3,
            "quaternion": 4,
            "velocity": 3,
            "body_rates": 3,
            "rotor_rates": k,
            "target_rel_position": 3,
            "target_velocity": 3,
            "target_camera": 3,
            "obstacle_rel_positions": 3 * l_max,
            "obstacle_velocities": 3 * l_max,
            "obstacle_mask": l_max,
            "reference_rel_positions": 3 * n_prev,
            "reference_velocity": 3,
            "has_reference": 1,
            "time": 1,
        }

    @property
    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, size in self.fields.items():
            out[name] = slice(start, start + size)
            start += size
        return out

    @property
    def size(self) -> int:
        return sum(self.fields.values())

    def offset(self, name: str) -> int:
        return self.slices[name].start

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
        for name, sl in self.slices.items():
            value = obs[..., sl]
            if name.startswith("obstacle_rel") or name.startswith("obstacle_vel") or name.startswith(
                "reference_rel"
            ):
                value = value.reshape(obs.shape[:-1] + (-1, 3))
            out[name] = value
        return out
