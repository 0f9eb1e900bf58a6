"""The perception-aware OCP (eq. 3.13-3.17 with 4.6-4.7, 4.15, 4.19-4.29) in CasADi.

Decision variables per shooting node i = 0..N-1: the state x_i (n_x) and
w_i = (u_i, s_i), the rotor input u = gamma_dot (K) and the slacks
s = (s_tgt_h, s_tgt_v, s_obs_0 = target, s_obs_1..L) (eq. 4.12-4.13, 4.20), plus s_v, s_omega
for soft speed and body-rate limits (``kinematic_constraints="soft"``); node N has x_N only.

Stage parameters p_i (:class:`ParameterLayout`): target position and velocity, the L obstacle
positions, the reference p~, v~, a~, the desired target distance and d_min.

Cost parameters c_i (n_c = ``len(RUNTIME_WEIGHTS)``, per stage i = 0..N): the weights of W (eq. 4.29)
named in :data:`~controllers.weights.RUNTIME_WEIGHTS`, in that order, so that a new weight costs no
code generation; the other weights (:data:`~controllers.weights.COMPILED_WEIGHTS`) are constants of
the generated code. The terminal node reads only the output weights of c_N.

Everything is a smooth function of the variables: norms are sqrt(||d||^2 + eps) and
divisions are z / (z^2 + eps), so values and Jacobians stay finite at zero distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from uav_perception_env.camera import Camera, point_in_camera
from uav_perception_env.errors import ConfigError
from uav_perception_env.platform import Platform
from uav_perception_env.simulator import CONTROL_PERIOD
from uav_perception_env.state import GAMMA_START, QUAT, RATE, VEL, state_size

from .model import MODEL_ERROR_SIZE, continuous_dynamics, erk4
from .weights import COMPILED_WEIGHTS, RUNTIME_WEIGHTS, NMPCWeights, get_weights

OBSTACLE_FORMS = ("norm", "squared")
FOV_FORMS = ("linear", "fraction")
KINEMATIC_FORMS = ("soft", "hard")
NORM_EPS = 1e-6  # m^2, smoothing of ||d|| at d = 0
FRACTION_EPS = 1e-4  # m^2, smoothing of x / z at z = 0
OUTPUT_WEIGHT_NAMES = ("position",) * 3 + ("velocity",) * 3 + ("acceleration",) * 3 + (
    "target_distance", "centering", "centering_rate")
"""The :class:`~controllers.weights.NMPCWeights` field weighting each non-slack output of eta (eq. 4.28)."""


@dataclass(frozen=True)
class OCPOptions:
    """Options of the OCP.

    Attributes:
        horizon: N shooting intervals (50).
        dt: interval length [s] (0.015).
        num_obstacles: L, obstacle slots (an absent obstacle is parked far away).
        weights: an :class:`NMPCWeights` or a preset name (``"follower"``, ``"tracking"``).
        obstacle_form: ``"norm"`` (eq. 4.15) or ``"squared"`` (eq. 4.11 with a slack).
        fov_form: ``"linear"`` (eq. 4.19-4.20) or ``"fraction"`` (eq. 4.16-4.18 with a slack).
        integrator_steps: ERK4 steps per interval.
        control_scale: u scale [Hz^2/s] for the regularisation and the QP's variable scaling.
        kinematic_constraints: the |v_j| <= v_max and |omega_j| <= omega_max limits (section 4.1.3) as
            ``"soft"`` rows with one slack each for speed and body rate (weight ``NMPCWeights.kinematic``),
            or ``"hard"`` boxes on x_1..x_N. Hard boxes make the QP infeasible as soon as a disturbance
            pushes the measured state past a limit (omega_1 is fixed by x_0 to first order, the input
            being gamma_dot), and the controller then falls back to hover: measured on
            FollowRandom-v0 seed 0 with rotor-command noise of std 0.01, the hard form lost its QP at
            step 10 (|omega_y| = 1.18 rad/s) and crashed at step 141.
        max_tilt: a soft limit on the tilt from level of x_1..x_N [rad], in (0, pi): the row
            cos(max_tilt) - R_33(q) <= s_tilt with one slack (weight ``NMPCWeights.kinematic``), on
            x_{i+1} like the kinematic limits. Not in the thesis, whose OCP has no attitude constraint
            (the env counts a tilt past ``max_tilt`` of the simulator, 90 degrees, as a crash);
            ``None`` (default): no limit, no slack, the thesis's OCP.
        model_error: put the error terms (theta, d_v, d_w) of the stage parameters
            (``ParameterLayout.model_error``) into the prediction model (offset-free NMPC,
            :func:`~controllers.model.continuous_dynamics`); ``False`` is the thesis's nominal model
            (the parameters are then unread).
    """

    horizon: int = 50
    dt: float = CONTROL_PERIOD
    num_obstacles: int = 2
    weights: NMPCWeights | str = "follower"
    obstacle_form: str = "norm"
    fov_form: str = "linear"
    integrator_steps: int = 1
    control_scale: float = 1e4
    kinematic_constraints: str = "soft"
    max_tilt: float | None = None
    model_error: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int | np.integer) and self.horizon >= 1):
            raise ConfigError(f"OCPOptions.horizon must be an integer >= 1 (got {self.horizon!r})")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"OCPOptions.dt must be finite and > 0 s (got {self.dt!r})")
        if not (isinstance(self.num_obstacles, int | np.integer) and self.num_obstacles >= 0):
            raise ConfigError(f"OCPOptions.num_obstacles must be an integer >= 0 (got {self.num_obstacles!r})")
        if self.obstacle_form not in OBSTACLE_FORMS:
            raise ConfigError(f"OCPOptions.obstacle_form must be one of {OBSTACLE_FORMS} (got {self.obstacle_form!r})")
        if self.fov_form not in FOV_FORMS:
            raise ConfigError(f"OCPOptions.fov_form must be one of {FOV_FORMS} (got {self.fov_form!r})")
        if not (isinstance(self.integrator_steps, int | np.integer) and self.integrator_steps >= 1):
            raise ConfigError(f"OCPOptions.integrator_steps must be an integer >= 1 (got {self.integrator_steps!r})")
        if self.kinematic_constraints not in KINEMATIC_FORMS:
            raise ConfigError(f"OCPOptions.kinematic_constraints must be one of {KINEMATIC_FORMS} "
                              f"(got {self.kinematic_constraints!r})")
        if self.max_tilt is not None and not (isinstance(self.max_tilt, int | float) and 0 < self.max_tilt < np.pi):
            raise ConfigError(f"OCPOptions.max_tilt must be None or in (0, pi) rad (got {self.max_tilt!r})")
        if not (np.isfinite(self.control_scale) and self.control_scale > 0):
            raise ConfigError(f"OCPOptions.control_scale must be finite and > 0 (got {self.control_scale!r})")
        object.__setattr__(self, "weights", get_weights(self.weights))


@dataclass(frozen=True)
class ParameterLayout:
    """Slices of the stage parameter vector p_i."""

    num_obstacles: int

    @property
    def target_position(self) -> slice:
        return slice(0, 3)

    @property
    def target_velocity(self) -> slice:
        return slice(3, 6)

    @property
    def obstacles(self) -> slice:
        return slice(6, 6 + 3 * self.num_obstacles)

    @property
    def reference_position(self) -> slice:
        o = 6 + 3 * self.num_obstacles
        return slice(o, o + 3)

    @property
    def reference_velocity(self) -> slice:
        o = 9 + 3 * self.num_obstacles
        return slice(o, o + 3)

    @property
    def reference_acceleration(self) -> slice:
        o = 12 + 3 * self.num_obstacles
        return slice(o, o + 3)

    @property
    def target_distance(self) -> int:
        return 15 + 3 * self.num_obstacles

    @property
    def d_min(self) -> int:
        return 16 + 3 * self.num_obstacles

    @property
    def model_error(self) -> slice:
        """The model's error terms (theta, d_v, d_w), :func:`~controllers.model.continuous_dynamics`; 0: nominal."""
        o = 17 + 3 * self.num_obstacles
        return slice(o, o + MODEL_ERROR_SIZE)

    @property
    def size(self) -> int:
        return 17 + 3 * self.num_obstacles + MODEL_ERROR_SIZE


def smooth_norm(d: ca.SX) -> ca.SX:
    """sqrt(||d||^2 + eps): ||d|| with a finite gradient at d = 0."""
    return ca.sqrt(ca.sumsqr(d) + NORM_EPS)


class PerceptionOCP:
    """Symbolic stage and terminal terms of the OCP for one platform, camera and options."""

    def __init__(self, platform: Platform, camera: Camera, options: OCPOptions | None = None) -> None:
        self.platform = platform
        self.camera = camera
        self.options = options if options is not None else OCPOptions()
        opts = self.options
        self.weights: NMPCWeights = opts.weights  # type: ignore[assignment]
        self.nx = state_size(platform.num_rotors)
        self.nu = platform.num_rotors
        self.soft_kinematics = opts.kinematic_constraints == "soft"
        self.tilt_limit = opts.max_tilt is not None
        self.ns = 3 + opts.num_obstacles + (2 if self.soft_kinematics else 0) + (1 if self.tilt_limit else 0)
        self.nw = self.nu + self.ns
        self.params = ParameterLayout(opts.num_obstacles)
        self.np = self.params.size
        self.x = ca.SX.sym("x", self.nx)
        self.w = ca.SX.sym("w", self.nw)
        self.p = ca.SX.sym("p", self.np)
        self.nc = len(RUNTIME_WEIGHTS)
        self.c = ca.SX.sym("c", self.nc)
        self.u = self.w[: self.nu]
        self.s = self.w[self.nu:]
        self.x_next = erk4(platform, self.x, self.u, opts.dt, opts.integrator_steps,
                           model_error=self.p[self.params.model_error] if opts.model_error else None)
        self.residual = self._residual()
        self.constraints = self._constraints()

    # -- bounds -------------------------------------------------------------------------
    @property
    def state_bound_indices(self) -> np.ndarray:
        """Indices of x with simple bounds: gamma (Omega bounds), and v, omega with hard kinematic limits."""
        gamma = np.arange(GAMMA_START, self.nx)
        if self.soft_kinematics:
            return gamma
        return np.r_[np.arange(VEL.start, VEL.stop), np.arange(RATE.start, RATE.stop), gamma]

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on x[state_bound_indices]: Omega in bounds (and |v_j| <= v_max, |omega_j| <= omega_max if hard)."""
        pf = self.platform
        k = self.nu
        lo, hi = np.full(k, pf.omega_min**2), np.full(k, pf.omega_max**2)
        if self.soft_kinematics:
            return lo, hi
        lo = np.r_[np.full(3, -pf.max_speed), np.full(3, -pf.max_body_rate), lo]
        hi = np.r_[np.full(3, pf.max_speed), np.full(3, pf.max_body_rate), hi]
        return lo, hi

    @property
    def slack_names(self) -> tuple[str, ...]:
        """Names of the slacks s, in order."""
        names = ("s_tgt_h", "s_tgt_v", "s_obs (target)") + tuple(
            f"s_obs_{j + 1}" for j in range(self.options.num_obstacles))
        names += ("s_speed", "s_body_rate") if self.soft_kinematics else ()
        return names + (("s_tilt",) if self.tilt_limit else ())

    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box on w = (u, s): |u| <= 2 Omega_max Omega_dot_max (the state-dependent bound is in h), s >= 0."""
        pf = self.platform
        u_max = 2.0 * pf.omega_max * max(abs(pf.omega_dot_min), pf.omega_dot_max)
        lo = np.r_[np.full(self.nu, -u_max), np.zeros(self.ns)]
        hi = np.r_[np.full(self.nu, u_max), np.full(self.ns, np.inf)]
        return lo, hi

    # -- output eta (eq. 4.27-4.28) -------------------------------------------------------
    def camera_point(self, x: ca.SX, target: ca.SX) -> ca.SX:
        """Target in the camera frame p^C_tgt (section 4.3.1)."""
        c = point_in_camera(x[0], x[1], x[2], x[QUAT.start], x[QUAT.start + 1], x[QUAT.start + 2],
                            x[QUAT.start + 3], target[0], target[1], target[2],
                            np.asarray(self.camera.quaternion), np.asarray(self.camera.offset))
        return ca.vertcat(*c)

    def cos_beta(self, x: ca.SX, target: ca.SX) -> ca.SX:
        """cos(beta_tgt) = z^C / ||p^C|| (eq. 4.22), smoothed at zero distance."""
        c = self.camera_point(x, target)
        return c[2] / smooth_norm(c)

    def output(self, x: ca.SX, p: ca.SX) -> ca.SX:
        """eta without the slacks (eq. 4.28): p, v, a, d_tgt, cos(beta), d/dt cos(beta)."""
        lay = self.params
        tgt = p[lay.target_position]
        tgt_vel = p[lay.target_velocity]
        xdot = continuous_dynamics(self.platform, x, ca.SX.zeros(self.nu))
        accel = xdot[VEL]
        d_tgt = smooth_norm(tgt - x[0:3])
        cb = self.cos_beta(x, tgt)
        cb_dot = ca.jtimes(cb, x, xdot) + ca.jtimes(cb, tgt, tgt_vel)
        return ca.vertcat(x[0:3], x[VEL], accel, d_tgt, cb, cb_dot)

    def output_reference(self, p: ca.SX) -> ca.SX:
        """eta~ (eq. 4.27): p~, v~, a~, d~_tgt, 1, 0."""
        lay = self.params
        return ca.vertcat(p[lay.reference_position], p[lay.reference_velocity], p[lay.reference_acceleration],
                          p[lay.target_distance], 1.0, 0.0)

    @property
    def slack_weight_names(self) -> tuple[str, ...]:
        """The :class:`~controllers.weights.NMPCWeights` field weighting each slack of s, in order."""
        names = ("fov_horizontal", "fov_vertical") + ("obstacle",) * (1 + self.options.num_obstacles)
        names += ("kinematic",) * 2 if self.soft_kinematics else ()
        return names + (("kinematic",) if self.tilt_limit else ())

    def _weight_entries(self, names: tuple[str, ...], c: ca.SX | np.ndarray | None) -> ca.SX | np.ndarray:
        """The weights ``names``: runtime ones read from ``c`` (the SX (n_c,), an array (..., n_c), or
        ``None``: the built weights), compiled ones the built constants; entries on the last axis."""
        wt = self.weights
        if isinstance(c, ca.SX):
            return ca.vertcat(*[c[RUNTIME_WEIGHTS.index(n)] if n in RUNTIME_WEIGHTS else getattr(wt, n)
                                for n in names])
        c = self.default_cost_parameters() if c is None else np.asarray(c, dtype=float)
        lead = c.shape[:-1]
        return np.stack([c[..., RUNTIME_WEIGHTS.index(n)] if n in RUNTIME_WEIGHTS else np.full(lead, getattr(wt, n))
                         for n in names], axis=-1)

    def output_weights(self, c: ca.SX | np.ndarray | None = None) -> ca.SX | np.ndarray:
        """Diagonal of W (and W_N) over the non-slack outputs (eq. 4.29), for cost parameters ``c``."""
        return self._weight_entries(OUTPUT_WEIGHT_NAMES, c)

    def slack_weights(self, c: ca.SX | np.ndarray | None = None) -> ca.SX | np.ndarray:
        """w_tgt_h, w_tgt_v, w_obs (target), w_obs (obstacles) (eq. 4.14, 4.21), w_kin twice if soft,
        w_kin once with ``max_tilt``, for cost parameters ``c``."""
        return self._weight_entries(self.slack_weight_names, c)

    def input_weights(self, c: ca.SX | np.ndarray | None = None) -> ca.SX | np.ndarray:
        """Diagonal cost on w = (u, s) (Gauss-Newton Hessian of those terms, exact), for cost parameters ``c``."""
        reg = self.weights.control_regularisation / self.options.control_scale**2
        slack = self.slack_weights(c)
        if isinstance(slack, ca.SX):
            return ca.vertcat(ca.DM(np.full(self.nu, reg)), slack)
        return np.concatenate([np.full(slack.shape[:-1] + (self.nu,), reg), slack], axis=-1)

    def default_cost_parameters(self) -> np.ndarray:
        """c (n_c,) of the weights the OCP was built with."""
        return np.array([getattr(self.weights, n) for n in RUNTIME_WEIGHTS])

    def cost_parameters(self, weights: NMPCWeights | np.ndarray) -> np.ndarray:
        """Cost parameters over the horizon, (N + 1, n_c), from an :class:`NMPCWeights` (every stage the same,
        but for the terminal node's w_v where ``NMPCWeights.terminal_velocity`` is set) or an array of c, (n_c,)
        or per stage (N + 1, n_c), columns in the order of ``RUNTIME_WEIGHTS``.

        Raises ``ConfigError`` for a weight that is not finite and >= 0, for a wrong shape, and for an
        :class:`NMPCWeights` whose compiled weights (``COMPILED_WEIGHTS``) differ from the built ones.
        """
        n = self.options.horizon
        if isinstance(weights, NMPCWeights):
            for name in COMPILED_WEIGHTS:
                new, built = getattr(weights, name), getattr(self.weights, name)
                if new != built:
                    raise ConfigError(f"NMPCWeights.{name} is compiled into the solver (built with {built!r}); build "
                                      f"a new NMPC to change it (got {new!r}); runtime weights: {RUNTIME_WEIGHTS}")
            c = np.array([getattr(weights, name) for name in RUNTIME_WEIGHTS])
        else:
            c = np.array(weights, dtype=float)
            if c.shape not in ((self.nc,), (n + 1, self.nc)):
                raise ConfigError(f"cost parameters must be NMPCWeights or an array of shape ({self.nc},) or "
                                  f"({n + 1}, {self.nc}) (columns {RUNTIME_WEIGHTS}; got shape {c.shape})")
        c = np.array(np.broadcast_to(c, (n + 1, self.nc)))
        if isinstance(weights, NMPCWeights) and weights.terminal_velocity is not None:
            c[n, RUNTIME_WEIGHTS.index("velocity")] = weights.terminal_velocity  # W_N's w_v
        bad = ~(np.isfinite(c) & (c >= 0))
        if bad.any():
            stage, col = (int(i) for i in np.argwhere(bad)[0])
            raise ConfigError(f"cost parameter {RUNTIME_WEIGHTS[col]!r} at stage {stage} must be finite and >= 0 "
                              f"(got {c[stage, col]!r})")
        return c

    def _residual(self) -> ca.SX:
        sqrt_w = ca.sqrt(self.output_weights(self.c))
        return sqrt_w * (self.output(self.x, self.p) - self.output_reference(self.p))

    # -- constraints g <= 0 ---------------------------------------------------------------
    def _constraints(self) -> ca.SX:
        """Stage constraints h(x, w, p) <= 0: FoV (4), target + obstacles (1 + L), Omega_dot (2K), with
        soft kinematic limits |v_j| / v_max - 1 <= s_v, |omega_j| / omega_max - 1 <= s_omega (12 rows),
        and with ``max_tilt`` cos(max_tilt) - R_33 <= s_tilt (1 row)."""
        x, p, s, u = self.x, self.p, self.s, self.u
        lay = self.params
        opts = self.options
        tgt = p[lay.target_position]
        c = self.camera_point(x, tgt)
        tan_h, tan_v = self.camera.tan_half_fov
        s_h, s_v = s[0], s[1]
        if opts.fov_form == "linear":  # eq. 4.20
            fov = ca.vertcat(-tan_h * c[2] - c[0] - s_h, -tan_h * c[2] + c[0] - s_h,
                             -tan_v * c[2] - c[1] - s_v, -tan_v * c[2] + c[1] - s_v)
        else:  # eq. 4.18 with a slack; x/z written x z / (z^2 + eps)
            inv = c[2] / (c[2] ** 2 + FRACTION_EPS)
            fov = ca.vertcat(-c[0] * inv - tan_h - s_h, c[0] * inv - tan_h - s_h,
                             -c[1] * inv - tan_v - s_v, c[1] * inv - tan_v - s_v)
        d_min = p[lay.d_min]
        bodies = [tgt] + [p[lay.obstacles][3 * j:3 * j + 3] for j in range(opts.num_obstacles)]
        obs = []
        for j, body in enumerate(bodies):
            d = x[0:3] - body
            if opts.obstacle_form == "norm":  # eq. 4.15
                obs.append(d_min - smooth_norm(d) - s[2 + j])
            else:  # eq. 4.11 with a slack
                obs.append(d_min**2 - ca.sumsqr(d) - s[2 + j])
        pf = self.platform
        # Omega_dot = gamma_dot / (2 Omega) within its bounds (section 4.1.3), rows normalised to O(1);
        # Omega >= 1 Hz inside the sqrt keeps it smooth at any guess.
        omega_dot = u / (2.0 * ca.sqrt(ca.fmax(x[GAMMA_START:], 1.0)))
        rate = ca.vertcat(omega_dot / pf.omega_dot_max - 1.0, omega_dot / pf.omega_dot_min - 1.0)
        rows = [fov, *obs, rate]
        if self.soft_kinematics:
            s_speed, s_body_rate = s[3 + opts.num_obstacles], s[4 + opts.num_obstacles]
            # on x_{i+1} = F(x_i, u_i), like the hard boxes: the stage-0 slack absorbs what x_0 makes unavoidable
            v, w = self.x_next[VEL] / pf.max_speed, self.x_next[RATE] / pf.max_body_rate
            rows += [v - 1.0 - s_speed, -v - 1.0 - s_speed, w - 1.0 - s_body_rate, -w - 1.0 - s_body_rate]
        if self.tilt_limit:
            q = self.x_next[QUAT]  # (w, x, y, z): R_33 = 1 - 2 (q_x^2 + q_y^2) = cos(tilt)
            cos_tilt = 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)
            rows.append(np.cos(opts.max_tilt) - cos_tilt - s[self.ns - 1])
        return ca.vertcat(*rows)

    @property
    def nh(self) -> int:
        return int(self.constraints.shape[0])

    # -- CasADi functions ---------------------------------------------------------------
    def stage_functions(self) -> dict[str, ca.Function]:
        """Value functions: dynamics F(x, w, p), residual r(x, p, c), constraints h(x, w, p)."""
        x, w, p = self.x, self.w, self.p
        return {
            "F": ca.Function("F", [x, w, p], [self.x_next]),
            "r": ca.Function("r", [x, p, self.c], [self.residual]),
            "h": ca.Function("h", [x, w, p], [self.constraints]),
        }

    def stage_cost(self, x: ca.SX, w: ca.SX, p: ca.SX, c: ca.SX) -> ca.SX:
        """1/2 ||eta - eta~||_W^2 + 1/2 w^T diag(input_weights) w (eq. 3.13, 4.14, 4.21), W from ``c``."""
        r = ca.substitute(self.residual, ca.vertcat(self.x, self.p, self.c), ca.vertcat(x, p, c))
        return 0.5 * ca.sumsqr(r) + 0.5 * ca.sum1(self.input_weights(c) * w**2)

    def terminal_cost(self, x: ca.SX, p: ca.SX, c: ca.SX) -> ca.SX:
        """1/2 ||eta_N - eta~_N||_{W_N}^2 (eq. 4.28-4.29), W_N from ``c``."""
        r = ca.substitute(self.residual, ca.vertcat(self.x, self.p, self.c), ca.vertcat(x, p, c))
        return 0.5 * ca.sumsqr(r)
