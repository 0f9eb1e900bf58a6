"""A flyable envelope for the NMPC's plan and for the measured state (fallback ladder, :mod:`controllers.policy`).

A QP that "solves" can still return a plan that flies away: under a large model error the
plan's own prediction leaves the region where the platform's limits hold (section 4.1.3,
|v_j| <= v_max, |omega_j| <= omega_max) and tilts past what the follow tasks need. The
thesis's OCP keeps those limits as constraints on x_1..x_N; the checks here read the same
limits, relaxed by factors, on the plan (x_1..x_N) and on the measured state x_0, so that the
ladder acts even when every QP reports ``solved``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from uav_perception_env.errors import ConfigError
from uav_perception_env.platform import Platform
from uav_perception_env.state import QUAT, RATE, VEL


def cos_tilt(x: np.ndarray) -> np.ndarray:
    """cos of the tilt from level, R_33(q) = 1 - 2 (q_x^2 + q_y^2), of states x (..., n_x)."""
    q2 = np.square(x[..., QUAT])
    return 1.0 - 2.0 * (q2[..., 1] + q2[..., 2]) / np.maximum(np.sum(q2, axis=-1), 1e-12)


def _cos_tilt_scalar(q: list[float]) -> float:
    """:func:`cos_tilt` of one quaternion given as floats (the same operations in the same order)."""
    q2 = [a * a for a in q]
    return 1.0 - 2.0 * (q2[1] + q2[2]) / max(((q2[0] + q2[1]) + q2[2]) + q2[3], 1e-12)


@dataclass(frozen=True)
class Envelope:
    """A box on per-axis speed and body rate (as multiples of the platform's limits) and a tilt limit.

    Attributes:
        speed_factor: |v_j| <= speed_factor * v_max.
        body_rate_factor: |omega_j| <= body_rate_factor * omega_max.
        max_tilt: tilt from level <= max_tilt [rad], in (0, pi].
    """

    speed_factor: float
    body_rate_factor: float
    max_tilt: float

    def __post_init__(self) -> None:
        for name in ("speed_factor", "body_rate_factor"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"Envelope.{name} must be finite and > 0 (got {v!r})")
        if not (np.isfinite(self.max_tilt) and 0 < self.max_tilt <= np.pi):
            raise ConfigError(f"Envelope.max_tilt must be in (0, pi] rad (got {self.max_tilt!r})")

    @cached_property
    def _cos_limit(self) -> float:
        """cos(max_tilt) plus a round-off margin: a state with cos_tilt above it is within the tilt limit."""
        return float(np.cos(self.max_tilt)) + 1e-12

    def violation(self, platform: Platform, x: np.ndarray) -> str:
        """'' if every state of x (n_x,) or (M, n_x) is inside, else which bound the first violation breaks."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 1:  # one state (the measured x_0): its few entries as Python floats, no array calls
            v = x.tolist()
            if not math.isfinite(sum(v)):
                return self.verdict(platform, None)
            peak = [abs(a) for a in v[VEL.start:RATE.stop]]
            c: float | None = _cos_tilt_scalar(v[QUAT])
        else:
            if not np.isfinite(x).all():
                return self.verdict(platform, None)
            # per-axis maxima of |v| and |omega| in one reduction (VEL and RATE are adjacent)
            peak = np.abs(x[:, VEL.start:RATE.stop]).max(axis=0).tolist()
            c = None
        n_v = VEL.stop - VEL.start
        return self.verdict(platform, (max(peak[:n_v]), max(peak[n_v:]), c), x)

    def verdict(self, platform: Platform, peaks: tuple[float, float, float | None] | None,
                x: np.ndarray | None = None) -> str:
        """:meth:`violation` from the states' peaks (max |v_j|, max |omega_j|, min cos tilt), ``None`` for a
        non-finite state (:meth:`controllers.glue.ObservationGlue.plan_peaks`); a cos of ``None`` is taken from x."""
        if peaks is None:
            return "non-finite state"
        speed, rate, c = peaks
        if speed > self.speed_factor * platform.max_speed:
            return f"speed {speed:.2f} m/s > {self.speed_factor * platform.max_speed:.2f}"
        if rate > self.body_rate_factor * platform.max_body_rate:
            return f"body rate {rate:.2f} rad/s > {self.body_rate_factor * platform.max_body_rate:.2f}"
        # the tilt's arccos only near or past the limit (its cosine, arccos decreasing, with a round-off margin)
        c = float(cos_tilt(x).min()) if c is None else c
        if c < self._cos_limit:
            tilt = float(np.arccos(min(max(c, -1.0), 1.0)))
            if tilt > self.max_tilt:
                return f"tilt {np.degrees(tilt):.0f} deg > {np.degrees(self.max_tilt):.0f}"
        return ""


@dataclass(frozen=True)
class ArenaCheck:
    """The arena box, which the OCP does not know (eq. 3.13-3.17 have no position limit), as a check on states.

    A state (p, v) is inside when its stopping point p_j + v_j |v_j| / (2 a_b) lies, on every axis j, at least
    ``margin`` inside the arena (``Scenario.arena_low`` .. ``arena_high``): braking at ``deceleration`` from it
    ends in the arena. Measured in docs/nmpc.md ("Arena exits"): the follower's plan, chasing the target back
    into view, ran at 4-5 m/s towards the wall with every QP ``solved`` and left the arena in its own
    prediction 56 steps before the UAV did.

    Attributes:
        deceleration: a_b [m/s^2], > 0: what the ``recover`` rung's braking reaches (``GeometricBaseline.brake``
            commands at most 4 m/s^2 horizontally; the attitude change comes first, hence less).
        margin: [m], >= 0.
    """

    deceleration: float = 2.0
    margin: float = 0.5

    def __post_init__(self) -> None:
        if not (isinstance(self.deceleration, int | float) and math.isfinite(self.deceleration)
                and self.deceleration > 0):
            raise ConfigError(f"ArenaCheck.deceleration must be finite and > 0 m/s^2 (got {self.deceleration!r})")
        if not (isinstance(self.margin, int | float) and math.isfinite(self.margin) and self.margin >= 0):
            raise ConfigError(f"ArenaCheck.margin must be finite and >= 0 m (got {self.margin!r})")

    def violation(self, low: np.ndarray, high: np.ndarray, x: np.ndarray) -> str:
        """'' if the stopping point of every state of x (n_x,) or (M, n_x) is inside the arena ``low`` ..
        ``high`` (3,) less the margin, else the first one outside."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        v = x[:, VEL]
        stop = x[:, :3] + v * np.abs(v) / (2.0 * self.deceleration)
        if not np.isfinite(stop).all():
            return "non-finite state"
        outside = (stop < np.asarray(low) + self.margin) | (stop > np.asarray(high) - self.margin)
        if not outside.any():
            return ""
        node, axis = (int(i) for i in np.argwhere(outside)[0])
        return f"stopping point {'xyz'[axis]} = {stop[node, axis]:.2f} m outside the arena (node {node})"


@dataclass(frozen=True)
class PlanCheck:
    """Where the ladder acts on a solved QP (thresholds measured in docs/nmpc.md, "Robustness").

    Attributes:
        plan: the envelope of the predicted states x_k..x_N, k = ceil(N * plan_from); a plan outside it is
            rejected like a failed QP (the broken bound in ``last_info["plan_check"]``).
        plan_from: where along the horizon the plan check starts, in [0, 1). The first nodes carry
            what x_0 makes unavoidable (a measured body rate past the limit keeps rising while the
            rotors slew: 1.3 rad/s measured gave 1.68 rad/s at x_2, back to 1.2 at x_5); a diverging
            plan leaves the envelope at its end (FollowObstaclesRandom-v0 seed 15: predicted tilt at
            x_N 46-59 degrees from step 207 on, measured 7-12 degrees).
        state: the envelope of the measured state x_0; outside it, or after a rejected plan, the
            policy flies the recovery rung (level and brake) ...
        recovered: ... until the measured state is back inside this (tighter) envelope and a plan
            passes the check.
        arena: an :class:`ArenaCheck` on the same plan nodes and on x_0 (a plan or a measured state that cannot
            stop inside the arena sends the ladder to ``recover`` too); ``None`` (default): no arena check,
            the ladder of the committed tables.
        enabled: ``False`` turns all the checks off (the ladder of the thesis's NMPC policy).
    """

    plan: Envelope = Envelope(speed_factor=1.2, body_rate_factor=1.5, max_tilt=np.radians(50.0))
    state: Envelope = Envelope(speed_factor=1.2, body_rate_factor=3.0, max_tilt=np.radians(60.0))
    recovered: Envelope = Envelope(speed_factor=0.3, body_rate_factor=1.0, max_tilt=np.radians(15.0))
    plan_from: float = 0.5
    arena: ArenaCheck | None = None
    enabled: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.plan_from, int | float) and 0 <= self.plan_from < 1):
            raise ConfigError(f"PlanCheck.plan_from must be in [0, 1) (got {self.plan_from!r})")
        if not (self.arena is None or isinstance(self.arena, ArenaCheck)):
            raise ConfigError(f"PlanCheck.arena must be None or an ArenaCheck (got {self.arena!r})")

    def first_node(self, horizon: int) -> int:
        """k = max(1, ceil(N * plan_from)): the first checked node of x_0..x_N."""
        return max(1, int(np.ceil(horizon * self.plan_from)))
