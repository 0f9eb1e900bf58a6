"""The perception-aware RTI NMPC as a policy on the envs' observations (stable-baselines3 shape).

``NMPCPolicy.from_env(env)`` reads the env's configuration once (platform, camera, scenario,
action mode, observation layout); afterwards the policy acts from the observation and the
reset info only. A QP that fails never raises: the fallback ladder

1. ``shifted``      - apply the previous plan's next input (the shifted guess),
2. ``hover``        - drive the rotors towards the hover rates within the Omega_dot bounds,
3. ``reinitialise`` - hover, and restart the guess from the measured state,

is recorded in :attr:`NMPCPolicy.last_info` with the QP status. A solved QP whose plan leaves
the flyable envelope (:class:`~controllers.plan_check.PlanCheck`) counts as failed, and a
diverging plan or a measured state outside the envelope switches to

4. ``recover``      - level and brake (the attitude control of
   :meth:`~controllers.baselines.GeometricBaseline.brake`) until the state is back in the
   recovered envelope and a plan passes the check again.

A non-finite observation never reaches the QP: the shifted plan (or hover) is applied with
the plan's prediction of the rotor rates, and ``last_info["fault"]`` says so.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from uav_perception_env.camera import Camera
from uav_perception_env.errors import ConfigError
from uav_perception_env.observation import ObservationLayout
from uav_perception_env.platform import Platform
from uav_perception_env.scenarios import Scenario
from uav_perception_env.simulator import ACTION_MODES, CONTROL_PERIOD
from uav_perception_env.spaces import acceleration_action, rate_action
from uav_perception_env.state import GAMMA_START, hover_state

from .baselines import GeometricBaseline
from .disturbance import ModelErrorObserver
from .glue import ActionGlue, ObservationGlue
from .ocp import OCPOptions, PerceptionOCP
from .plan_check import PlanCheck
from .prediction import PREDICTIONS, horizon_parameters, unpack
from .qp import QPStatus
from .rti import RTIOptions, RTISolver, StepInfo
from .weights import NMPCWeights, task_preset


class FallbackRung(enum.Enum):
    """Which rung of the fallback ladder produced the action."""

    NONE = "none"
    SHIFTED = "shifted"
    HOVER = "hover"
    REINITIALISE = "reinitialise"
    RECOVER = "recover"


# the rungs every step reads, as module constants (an Enum member's class attribute is ~7x slower to look up)
_NONE, _SHIFTED = FallbackRung.NONE, FallbackRung.SHIFTED


@dataclass(frozen=True)
class NMPCConfig:
    """Configuration of :class:`NMPCPolicy`.

    Attributes:
        ocp: the OCP (horizon, dt, weights preset, constraint forms, obstacle slots).
        rti: the solver (QP backend and its settings, code generation).
        prediction: ``"constant_velocity"`` (from the observation) or ``"known"`` (scenario paths).
        sqp_iterations: QPs per control step; 1 is the RTI, more iterate towards convergence.
        initial_iterations: SQP iterations on the first step of an episode (from a hover guess).
        reinitialise_after: consecutive failed steps after which the guess restarts.
        action_mode: the env's action mode, ``"rate"`` or ``"acceleration"``.
        control_period: the env's control period [s] (the action is held that long).
        disturbance_observer: offset-free NMPC: estimate what the nominal model does not explain
            (:class:`~controllers.disturbance.ModelErrorObserver`: a thrust factor for mass and thrust
            mismatch, a world acceleration for wind, an angular acceleration) at every step and put
            it in the prediction model (``OCPOptions.model_error``, switched on with it), held over the
            horizon. ``False`` (default) is the thesis's NMPC.
        disturbance_time_constant: that estimate's low-pass time constant [s] (0.5: smooth under the
            robustness preset's velocity noise; see docs/nmpc.md for the measured comparison).
        plan_check: the flyable envelopes of the plan and the measured state that send the ladder to
            the ``recover`` rung (:class:`~controllers.plan_check.PlanCheck`; ``enabled=False``: off).
    """

    ocp: OCPOptions = field(default_factory=OCPOptions)
    rti: RTIOptions = field(default_factory=RTIOptions)
    prediction: str = "constant_velocity"
    sqp_iterations: int = 1
    initial_iterations: int = 10
    reinitialise_after: int = 5
    action_mode: str = "rate"
    control_period: float = CONTROL_PERIOD
    disturbance_observer: bool = False
    disturbance_time_constant: float = 0.5
    plan_check: PlanCheck = field(default_factory=PlanCheck)

    def __post_init__(self) -> None:
        if self.prediction not in PREDICTIONS:
            raise ConfigError(f"NMPCConfig.prediction must be one of {PREDICTIONS} (got {self.prediction!r})")
        for name in ("sqp_iterations", "initial_iterations", "reinitialise_after"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"NMPCConfig.{name} must be an integer >= 1 (got {v!r})")
        if self.action_mode not in ACTION_MODES:
            raise ConfigError(f"NMPCConfig.action_mode must be one of {ACTION_MODES} (got {self.action_mode!r})")
        if not (np.isfinite(self.control_period) and self.control_period > 0):
            raise ConfigError(f"NMPCConfig.control_period must be finite and > 0 s (got {self.control_period!r})")
        if not (np.isfinite(self.disturbance_time_constant) and self.disturbance_time_constant > 0):
            raise ConfigError("NMPCConfig.disturbance_time_constant must be finite and > 0 s "
                              f"(got {self.disturbance_time_constant!r})")


class NMPCPolicy:
    """RTI NMPC acting on observations of :class:`~uav_perception_env.env.UAVPerceptionEnv`."""

    def __init__(self, platform: Platform, camera: Camera, layout: ObservationLayout, scenario: Scenario,
                 config: NMPCConfig | None = None, preview_times: tuple[float, ...] = (0.0, 0.25, 0.5)) -> None:
        self.platform = platform
        self.camera = camera
        self.layout = layout
        self.config = config if config is not None else NMPCConfig()
        if self.config.ocp.num_obstacles < layout.max_obstacles:
            raise ConfigError(f"NMPCConfig.ocp.num_obstacles ({self.config.ocp.num_obstacles}) must be >= the "
                              f"observation's obstacle slots ({layout.max_obstacles})")
        if layout.num_rotors != platform.num_rotors:
            raise ConfigError(f"observation layout has {layout.num_rotors} rotors, platform {platform.name!r} "
                              f"has {platform.num_rotors}")
        if self.config.disturbance_observer and not self.config.ocp.model_error:
            self.config = replace(self.config, ocp=replace(self.config.ocp, model_error=True))
        self.default_scenario = scenario
        self.preview_times = tuple(preview_times)
        self.ocp = PerceptionOCP(platform, camera, self.config.ocp)
        self.solver = RTISolver(self.ocp, self.config.rti)
        # observation to x_0 and p_0..p_N, and the envelope checks, in C next to the solver's own glue
        horizon = self.config.ocp.horizon
        self._glue = (ObservationGlue(layout, self.ocp.params, horizon, self.config.ocp.dt, self.solver.ps,
                                      self.solver.xs, self.config.plan_check.first_node(horizon))
                      if self.solver.glue is not None else None)
        self._action_glue = (ActionGlue(platform, self.config.action_mode, self.config.control_period)
                             if self._glue is not None else None)
        # views of the guess buffers (written in place, never replaced): the checked nodes x_k..x_N, u_0, the slacks
        self._plan_from = self.config.plan_check.first_node(horizon)
        self._checked_nodes = self.solver.xs[self._plan_from:]
        self._u0, self._slacks = self.solver.ws[0, : self.ocp.nu], self.solver.ws[:, self.ocp.nu:]
        if self._glue is not None and self.solver.glue.has_step:  # the step's peaks and action from its C call
            self.solver.glue.bind_outputs(self._plan_from, self._action_glue, self._glue.x0)
        self.scenario = scenario
        self.observer = (ModelErrorObserver(platform, layout, self.config.control_period,
                                            self.config.disturbance_time_constant)
                         if self.config.disturbance_observer else None)
        self.recovery = GeometricBaseline(platform, camera, layout, scenario, self.config.control_period,
                                          self.config.action_mode)
        self.last_info: dict[str, Any] = {}
        self._target_distance: np.ndarray | None = None
        self.reset()

    @classmethod
    def from_env(cls, env: Any, config: NMPCConfig | None = None, **ocp_overrides: Any) -> NMPCPolicy:
        """Build from an env's configuration (a ``gym.make`` wrapper is fine); reads config only.

        The weights default to the task's preset (``"follower"`` or ``"tracking"``);
        ``ocp_overrides`` replace fields of :class:`~controllers.ocp.OCPOptions`. On a camera-sensing
        env the target is predicted from the observed estimate only: ``prediction="known"`` (the
        scenario's true paths) is refused there.
        """
        base = env.unwrapped
        scenario: Scenario = base.scenario
        layout: ObservationLayout = base.observation_layout
        sim = base.sim_config
        config = config if config is not None else NMPCConfig()
        if sim.sensing is not None and config.prediction == "known":
            raise ConfigError("NMPCConfig.prediction must be 'constant_velocity' on a camera-sensing env (got "
                              "'known': it would read the target's true path instead of the observed estimate)")
        ocp_kw = {"num_obstacles": max(layout.max_obstacles, 0), "dt": sim.control_period}
        if "weights" not in ocp_overrides:
            ocp_kw["weights"] = task_preset(scenario.task)
        ocp_kw.update(ocp_overrides)
        ocp = replace(config.ocp, **ocp_kw)
        config = replace(config, ocp=ocp, action_mode=sim.action_mode, control_period=sim.control_period)
        return cls(base.platform, base.camera, layout, scenario, config, tuple(sim.preview_times))

    def set_weights(self, weights: NMPCWeights | np.ndarray, target_distance: float | np.ndarray | None = None) -> None:
        """The runtime weights (see :meth:`RTISolver.set_cost_parameters`: an :class:`NMPCWeights` or c per
        stage) and the desired target distance d~_tgt [m] of eq. 4.26 (a number or one per stage, (N + 1,);
        ``None``: the scenario's ``d_target``), from the next decision on; no code generation."""
        d, stages = None, self.ocp.options.horizon + 1
        if target_distance is not None:
            d = np.array(target_distance, dtype=float)
            d = np.full(stages, float(d)) if d.ndim == 0 else d
            if d.shape != (stages,) or not np.all(np.isfinite(d) & (d > 0)):
                raise ConfigError(f"target_distance must be a finite number > 0 m or an array of {stages} of them "
                                  f"(got {target_distance!r})")
        self.solver.set_cost_parameters(weights)
        self._target_distance = d

    # -- episode -------------------------------------------------------------------------
    def reset(self, info: dict | None = None) -> None:
        """Start an episode; ``info`` is the env's reset info (its ``"scenario"`` is used if present)."""
        scenario = info.get("scenario") if info else None
        self.scenario = scenario if isinstance(scenario, Scenario) else self.default_scenario
        self._started = False
        self._failures = 0
        self._plan_left = 0
        self._recovering = False
        self.recovery.reset(info)
        self.last_info = {}

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """The rotor-level action for ``observation`` (and ``None`` as the recurrent state).

        ``observation`` is one observation (obs_dim,) or a batch of one (1, obs_dim), as a
        single-env ``VecEnv`` gives it (stable-baselines3's ``evaluate_policy``); the action has
        the matching shape (K,) or (1, K).
        """
        obs = np.asarray(observation)
        batched = obs.ndim == 2
        if batched:
            if obs.shape[0] != 1:
                raise ValueError(f"NMPCPolicy.predict takes one observation, (obs_dim,) or (1, obs_dim) "
                                 f"(got {obs.shape}); one NMPCPolicy per world")
            obs = obs[0]
        if episode_start is not None and (bool(episode_start) if isinstance(episode_start, bool | np.bool_)
                                          else bool(np.any(episode_start))):
            self.reset({"scenario": self.scenario})
        glue, reference = self._glue, False
        if glue is not None:  # the observation into the glue's buffer, its finiteness checked there (in C)
            reference, finite = glue.load(obs), glue.finite
        else:  # a sum in float64 is finite exactly when every entry is (a float32 observation cannot overflow it)
            finite = np.isfinite(np.add.reduce(obs, axis=None, dtype=np.float64))
        action = self._predict(obs, reference) if finite else self._fault_action(obs)
        return (action[None, :] if batched else action), None

    def _predict(self, observation: np.ndarray, reference: bool) -> np.ndarray:
        """The NMPC step on a finite observation (``reference``: it carries a reference preview; the glue loaded it)."""
        t_start = time.perf_counter()
        cfg = self.config
        solver, glue = self.solver, self._glue
        model_error = None
        if self.observer is not None:
            model_error = self.observer.update(observation) if self._started else self.observer.reset(observation)
        scenario = self.scenario
        if glue is not None:  # x_0 and (where affine) the parameters straight into the solver's buffer
            affine = not reference and cfg.prediction == "constant_velocity" and scenario.reference is None
            x0 = glue.observe(affine, scenario.d_target, scenario.d_min, model_error)
        else:
            x0, affine = self.layout.own_state(observation), False
        if affine:
            ps = solver.ps
        else:
            ps = horizon_parameters(unpack(self.layout, observation), self.ocp.params, cfg.ocp.horizon, cfg.ocp.dt,
                                    d_target=scenario.d_target, d_min=scenario.d_min, prediction=cfg.prediction,
                                    scenario=scenario, preview_times=self.preview_times, model_error=model_error)
        if self._target_distance is not None:
            ps[:, self.ocp.params.target_distance] = self._target_distance
        solver.set_parameters(ps)
        if not self._started:
            solver.initialize(x0)
            iterations = cfg.initial_iterations
            self._started = True
        else:
            iterations = cfg.sqp_iterations
        if iterations == 1:
            step = solver.step(x0)
        else:
            step = solver.solve(x0, max_iterations=iterations, tolerance=1e-8)
        times = step.times  # the step's own dict (a new one per step), "total" added below
        accepted, plan_check = step.accepted, ""
        check = cfg.plan_check
        fused = glue is not None and solver.fused  # the step's C call computed the peaks and the action
        if check.enabled:
            pf = self.platform
            checked_nodes = self._checked_nodes
            plan_peaks, peaks0 = solver.glue.step_peaks() if fused else (None, None)
            if accepted:
                plan_check = (check.plan.violation(pf, checked_nodes) if glue is None
                              else check.plan.verdict(pf, plan_peaks if fused else glue.plan_peaks()))
                accepted = not plan_check
            if glue is not None and not fused:
                peaks0 = glue.state_peaks()
            state_check = check.state.violation(pf, x0) if glue is None else check.state.verdict(pf, peaks0)
            if check.arena is not None:
                lo, hi = scenario.arena_low, scenario.arena_high
                if accepted:
                    plan_check = check.arena.violation(lo, hi, checked_nodes)
                    accepted = not plan_check
                state_check = state_check or check.arena.violation(lo, hi, x0)
            if state_check or plan_check:
                self._recovering = True
            elif self._recovering and accepted and not (check.recovered.violation(pf, x0) if glue is None
                                                        else check.recovered.verdict(pf, peaks0)):
                self._recovering = False
            plan_check = plan_check or state_check
        rung = _NONE
        recover_action = None
        reinitialised = False
        if accepted and not self._recovering:
            u0 = self._u0.copy()
            self._failures = 0
            self._plan_left = cfg.ocp.horizon - 1
        else:
            self._failures += 0 if accepted else 1
            guess_ok = bool(np.all(np.isfinite(solver.xs)) and np.all(np.isfinite(solver.ws)))
            if self._recovering:
                rung = FallbackRung.RECOVER
            elif not guess_ok or self._failures >= cfg.reinitialise_after:
                rung = FallbackRung.REINITIALISE
            elif self._plan_left > 0:
                rung = FallbackRung.SHIFTED
            else:
                rung = FallbackRung.HOVER
            if rung is FallbackRung.SHIFTED:
                u0 = self._u0.copy()
                self._plan_left -= 1
            else:
                u0 = self._hover_input(x0)
                self._plan_left = 0
            if rung is FallbackRung.RECOVER:
                recover_action = self.recovery.brake(observation)
            if not accepted and (not guess_ok or self._failures >= cfg.reinitialise_after):
                solver.initialize(x0)
                self._failures = 0
                reinitialised = True
        predicted = solver.xs.copy()
        slacks = self._slacks.copy()
        if recover_action is not None:
            action = recover_action
        elif fused and (rung is _NONE or rung is _SHIFTED):  # u_0 = ws[0, :nu]: its action from the C call
            action = solver.glue.step_action()
            action = self._action(u0, x0) if action is None else action
        else:
            action = self._action(u0, x0)
        if not reinitialised:
            solver.shift()
        times["total"] = time.perf_counter() - t_start
        self._record(step, accepted, rung, times, predicted=predicted, slacks=slacks, control=u0,
                     parameters=ps.copy() if ps is solver.ps else ps,
                     model_error=model_error, plan_check=plan_check, fault="")
        return action

    def _fault_action(self, observation: np.ndarray) -> np.ndarray:
        """A finite action for a non-finite observation: the shifted plan (or hover) at the plan's state.

        The QP and the disturbance estimate are not fed; the rotor rates the action is mapped
        from are the plan's prediction of now (or, where the plan is not finite, the hover rates).
        """
        t_start = time.perf_counter()
        solver = self.solver
        bad = [name for name, sl in self.layout.slices.items() if not np.all(np.isfinite(observation[sl]))]
        x_est = solver.xs[0].copy()
        if not (self._started and np.all(np.isfinite(x_est))):
            x_est = hover_state(self.platform, np.zeros(3))
        self._failures += 1
        if self._plan_left > 0 and np.all(np.isfinite(solver.ws[0])):
            rung, u0 = FallbackRung.SHIFTED, solver.ws[0, : self.ocp.nu].copy()
            self._plan_left -= 1
        else:
            rung, u0 = FallbackRung.HOVER, self._hover_input(x_est)
        action = self._action(u0, x_est)
        if self._started:
            solver.shift()
        step = StepInfo(QPStatus.NON_FINITE, False, message="non-finite observation: " + ", ".join(bad))
        self._record(step, False, rung, {"total": time.perf_counter() - t_start}, predicted=solver.xs.copy(),
                     slacks=solver.ws[:, self.ocp.nu:].copy(), control=u0, parameters=None, model_error=None,
                     plan_check="", fault="non-finite observation: " + ", ".join(bad))
        return action

    def _record(self, step: StepInfo, accepted: bool, rung: FallbackRung, times: dict, predicted: np.ndarray,
                slacks: np.ndarray, control: np.ndarray, parameters: np.ndarray | None, model_error: np.ndarray | None,
                plan_check: str, fault: str) -> None:
        status = step.status
        self.last_info = {  # (an Enum's ``value`` is a Python-level property: its ``_value_`` is the same string)
            "status": status._value_, "qp_status": status, "accepted": accepted, "fallback": rung._value_,
            "fallback_rung": rung, "qp_iterations": step.qp_iterations, "sqp_iterations": step.sqp_iterations,
            "primal_residual": step.primal_residual, "message": step.message, "times": times,
            "predicted_states": predicted, "slacks": slacks, "control": control, "parameters": parameters,
            "model_error": model_error, "plan_check": plan_check, "fault": fault,
        }

    # -- helpers -------------------------------------------------------------------------
    def _hover_input(self, x0: np.ndarray) -> np.ndarray:
        """gamma_dot driving gamma to the hover value within the Omega_dot bounds."""
        pf = self.platform
        gamma = np.maximum(x0[GAMMA_START:], pf.omega_min**2)
        omega = np.sqrt(gamma)
        u = (pf.hover_gamma - gamma) / self.config.control_period
        return np.clip(u, 2.0 * omega * pf.omega_dot_min, 2.0 * omega * pf.omega_dot_max)

    def _action(self, u0: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """Map u_0 = gamma_dot to the env's normalised action (exact inverse of the plant's mapping)."""
        if self._action_glue is not None:  # the same operations in C (controllers.glue.ActionGlue)
            action = self._action_glue(u0, x0)
            if action is not None:
                return action
        pf = self.platform
        gamma = np.maximum(x0[GAMMA_START:], 0.0)
        if not np.isfinite(np.add.reduce(u0)):
            u0 = self._hover_input(x0)
        # np.minimum(np.maximum(.)) is np.clip without its Python-level dispatch (same values, NaN kept)
        if self.config.action_mode == "rate":
            gamma_next = gamma + u0 * self.config.control_period
            cmd = np.sqrt(np.minimum(np.maximum(gamma_next, pf.omega_min**2), pf.omega_max**2))
            a = rate_action(pf, cmd)
        else:
            a = acceleration_action(pf, u0 / (2.0 * np.sqrt(np.maximum(gamma, pf.omega_min**2))))
        return np.minimum(np.maximum(a, -1.0), 1.0).astype(np.float32)

    @property
    def qp_status(self) -> QPStatus | None:
        return self.last_info.get("qp_status")
