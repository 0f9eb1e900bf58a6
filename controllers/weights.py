"""Least-squares weights W, W_N of the NMPC objective (eq. 4.29) as named presets (chapter 5)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from uav_perception_env.errors import ConfigError
from uav_perception_env.named import resolve_named


@dataclass(frozen=True)
class NMPCWeights:
    """Diagonal of W (eq. 4.29); W_N uses the same values without the slack entries (eq. 4.28).

    Attributes:
        position, velocity, acceleration: w_p, w_v, w_a (tracking of p, v, a = v_dot).
        target_distance: w_tgt-dist on d_tgt - d~_tgt (eq. 4.26).
        centering: w_tgt on cos(beta_tgt) - 1 (eq. 4.23).
        centering_rate: w_tgt-dot on d/dt cos(beta_tgt) (eq. 4.24).
        fov_horizontal, fov_vertical: w_tgt_h, w_tgt_v on the FoV slacks (eq. 4.21).
        obstacle: w_obs on every obstacle slack, the target's included (eq. 4.14).
        kinematic: weight on the speed and body-rate slacks (soft limits, not in the thesis, which keeps
            them hard: see ``OCPOptions.kinematic_constraints``); the slacks are fractions of the limit,
            so 1e5 prices a 1 % excess like a 0.1 m FoV slack.
        terminal_velocity: w_v of the terminal node N (W_N, eq. 4.28-4.29) where it differs from ``velocity``;
            ``None``: ``velocity`` (the thesis's W_N, the stage weights without the slack entries). Not in the
            thesis: the follower's horizon (N dt = 0.75 s) is shorter than its stopping time, and with
            W_N = W its plans end at d_min from the target still closing at 3.4-3.7 m/s; under mismatch the
            randomized follow ids then collide with the target (docs/nmpc.md, "Terminal velocity weight").
            A runtime weight: the velocity entry of c_N (:meth:`~controllers.ocp.PerceptionOCP.cost_parameters`).
        control_regularisation: weight on (gamma_dot / u_scale)^2, not in the thesis; a small value
            keeps the QP strictly convex in the rotor inputs whose effect the outputs do not see
            (e.g. u_{N-1}); at 1e-2 it costs 5e-3 at |gamma_dot| = u_scale, far below the other terms.

    The weights named in ``RUNTIME_WEIGHTS`` are runtime parameters of the generated solver (per stage:
    :meth:`controllers.rti.RTISolver.set_cost_parameters`); those in ``COMPILED_WEIGHTS`` (w_p, w_a, the
    kinematic slack weight and the control regularisation) are compiled into it as constants.
    """

    position: float
    velocity: float
    acceleration: float
    target_distance: float
    centering: float
    centering_rate: float
    fov_horizontal: float
    fov_vertical: float
    obstacle: float
    control_regularisation: float = 1e-2
    kinematic: float = 1e7
    terminal_velocity: float | None = None

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name == "terminal_velocity" and value is None:
                continue
            if not (isinstance(value, int | float) and np.isfinite(value) and value >= 0):
                raise ConfigError(f"NMPCWeights.{name} must be finite and >= 0 (got {value!r})")

    def with_changes(self, **changes: float) -> NMPCWeights:
        return replace(self, **changes)


FOLLOWER_TERMINAL_VELOCITY = 10.0
"""w_v of the follower's terminal node (``NMPCWeights.terminal_velocity``, opt-in), measured in docs/nmpc.md,
"Terminal velocity weight" (FollowRandom-v0 seeds 252 and 273: 2 and 10 tried)."""


def follower() -> NMPCWeights:
    """Section 5.2: follow the target, no reference (w_p = 0, v~ = a~ = 0), the thesis's W_N. The opt-in fix for
    the head-on target of the randomized follow ids is
    ``follower().with_changes(terminal_velocity=FOLLOWER_TERMINAL_VELOCITY)`` (docs/nmpc.md, "Terminal velocity
    weight")."""
    return NMPCWeights(position=0.0, velocity=0.1, acceleration=0.1, target_distance=2.0, centering=10.0,
                       centering_rate=10.0, fov_horizontal=1e3, fov_vertical=1e3, obstacle=1e4)


def tracking() -> NMPCWeights:
    """Section 5.3: track a reference trajectory while keeping the target in view."""
    return NMPCWeights(position=1.0, velocity=0.1, acceleration=0.005, target_distance=0.0, centering=10.0,
                       centering_rate=1.0, fov_horizontal=1e3, fov_vertical=1e3, obstacle=1e4)


def follower_view() -> NMPCWeights:
    """The follower weights with w_tgt = 40 (thesis: 10) on the centering term (eq. 4.23); not a thesis value.

    For the offset-free NMPC on the follow tasks under model mismatch. Chosen on held-out scenarios
    (FollowRandom-v0 seeds 100-119, ``python bench/weight_sweep.py``): with the follower weights
    the offset-free NMPC kept the target in view 0.900 of the time (IQM), with these 0.980, at a
    distance error of 0.73 m instead of 0.80 m and with half the constraint violations.
    """
    return follower().with_changes(centering=40.0)


RUNTIME_WEIGHTS = ("target_distance", "centering", "centering_rate", "velocity", "fov_horizontal", "fov_vertical",
                   "obstacle")
"""The weights that are runtime parameters of the generated solver, in the order of the cost-parameter vector c."""
COMPILED_WEIGHTS = ("position", "acceleration", "kinematic", "control_regularisation")
"""The weights compiled into the generated solver as constants (a change needs a new NMPC)."""


WEIGHT_PRESETS = {"follower": follower, "follower_view": follower_view, "tracking": tracking}


def task_preset(task: str) -> str:
    """The thesis preset of a scenario task: ``"tracking"`` for ``"track"``, else ``"follower"``."""
    return "tracking" if task == "track" else "follower"


def get_weights(weights: str | NMPCWeights) -> NMPCWeights:
    """A preset by name (``"follower"``, ``"follower_view"``, ``"tracking"``) or the given weights."""
    return resolve_named(weights, NMPCWeights, "weights", WEIGHT_PRESETS)
