"""Named, weighted reward terms; the reward is their sum (``info["reward_terms"]``)."""

from __future__ import annotations

from dataclasses import astuple, dataclass, fields

import numpy as np

from .errors import require, require_number


@dataclass(frozen=True)
class RewardWeights:
    """Weight of each term. Per step, with d the target distance, d* the desired one:

    - ``tracking``: -w ||p - p_ref(t)|| (zero without a reference trajectory)
    - ``target_distance``: -w |d - d*| (follow tasks)
    - ``target_in_view``: +w if the target is inside the FoV
    - ``centering``: -w (1 - cos beta_tgt) (eq. 4.23 in spirit)
    - ``obstacle_proximity``: -w sum_l max(0, d_min - d_l) / d_min (target included)
    - ``control_effort``: -w mean_k (Omega_dot_k / Omega_dot_max)^2
    - ``alive``: +w every step the episode goes on
    - ``termination``: -w on the step that terminates (collision, crash, out of arena)
    """

    tracking: float = 1.0
    target_distance: float = 0.5
    target_in_view: float = 0.5
    centering: float = 0.5
    obstacle_proximity: float = 5.0
    control_effort: float = 0.05
    alive: float = 1.0
    termination: float = 50.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            require_number(value, f"RewardWeights.{f.name}")
            require(np.isfinite(value) and value >= 0, f"RewardWeights.{f.name}", "finite and >= 0", value)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def as_array(self) -> np.ndarray:
        return np.array(astuple(self), dtype=np.float64)


REWARD_TERMS = RewardWeights.names()
