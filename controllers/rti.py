"""Real-Time Iteration (section 3.3): one Gauss-Newton QP per control step, or SQP to convergence.

Each step is split as in Diehl, Bock and Schloeder (2005):

1. :meth:`RTISolver.prepare` - linearise along the shifted guess and load the QP values
   (matrix updates refactorise the KKT system here, before x0 is known);
2. :meth:`RTISolver.feedback` - embed the measured x0 (bounds of the first rows only) and
   solve the QP; the full step is applied to the guess;
3. :meth:`RTISolver.shift` - move the solution one interval earlier as the next guess.

A failed or inaccurate QP is reported by :class:`~controllers.qp.QPStatus`, never raised;
the guess is left untouched then.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from uav_perception_env.errors import ConfigError

from .codegen import compile_native, compiler_available
from .glue import StepGlue
from .linearization import Linearizer, StageLinearizer
from .ocp import PerceptionOCP
from .qp import HPIPMSettings, OSQPSettings, PIQPSettings, QPResult, QPStatus, make_backend
from .qp_structure import SparseQP
from .riccati import QP_STATUS, RiccatiSettings
from .weights import NMPCWeights

_SOLVED = frozenset((QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE))
_USABLE = frozenset(s for s in QPStatus if s.usable)
_QP_CODES = {int(code): status for code, status in QP_STATUS.items()}  # the Riccati solver's return codes


@dataclass(frozen=True)
class RTIOptions:
    """Options of the RTI/SQP solver.

    Attributes:
        qp_backend: ``"auto"`` (``"riccati"`` where gcc is available, else ``"piqp"``),
            ``"riccati"`` (this package's Riccati interior point, :mod:`controllers.riccati`),
            ``"piqp"`` (sparse proximal interior point), ``"hpipm"`` (through CasADi), ``"osqp"``
            (ADMM, warm-started) or a backend object (:class:`~controllers.qp.QPBackend`).
        osqp, piqp, hpipm, riccati: settings of those backends.
        compiled: evaluate the linearisation from gcc-compiled C (cached), else CasADi's VM.
        accept_primal_residual: an iteration-capped QP solution is applied if its primal
            residual is below this (the units of the QP rows: m, rad/s, scaled gamma).
        glue: the per-step work between the compiled calls (the QP step on the guess, the shift, and in
            :class:`~controllers.policy.NMPCPolicy` x_0, the parameters and the envelope checks) in C
            (:mod:`controllers.glue`, the same numbers as the numpy code); used where the linearisation
            and the model step are compiled and the backend is ``"riccati"``. ``False``: numpy.
    """

    qp_backend: str | object = "auto"
    osqp: OSQPSettings = field(default_factory=OSQPSettings)
    piqp: PIQPSettings = field(default_factory=PIQPSettings)
    hpipm: HPIPMSettings = field(default_factory=HPIPMSettings)
    riccati: RiccatiSettings = field(default_factory=RiccatiSettings)
    compiled: bool = True
    accept_primal_residual: float = 5e-2
    glue: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.accept_primal_residual) and self.accept_primal_residual > 0):
            raise ConfigError("RTIOptions.accept_primal_residual must be finite and > 0 "
                              f"(got {self.accept_primal_residual!r})")


@dataclass
class StepInfo:
    """What one RTI step (or SQP solve) did; times in seconds."""

    status: QPStatus
    accepted: bool
    qp_iterations: int = 0
    sqp_iterations: int = 0
    primal_residual: float = float("nan")
    step_norm: float = float("nan")
    times: dict = field(default_factory=dict)
    message: str = ""


class RTISolver:
    """RTI for a :class:`PerceptionOCP`: holds the guess (xs, ws), the parameters and the QP.

    A ``"stage"`` backend (the Riccati solver) reads the :class:`~controllers.qp_structure.StageQP`
    that :class:`~controllers.linearization.StageLinearizer` writes in one compiled call; a
    ``"sparse"`` one (OSQP, PIQP, HPIPM) gets the flattened QP of :class:`SparseQP`.
    """

    def __init__(self, ocp: PerceptionOCP, options: RTIOptions | None = None) -> None:
        self.ocp = ocp
        self.options = options if options is not None else RTIOptions()
        backend = self.options.qp_backend
        if backend == "auto":
            backend = "riccati" if compiler_available() else "piqp"
        self.backend_name = backend if isinstance(backend, str) else type(backend).__name__
        settings = getattr(self.options, backend, None) if isinstance(backend, str) else None
        self.backend = make_backend(backend, settings)
        self.stagewise = getattr(self.backend, "input_form", "sparse") == "stage"
        # a backend that warm-starts from its own previous solution is told when the guess shifts or restarts
        self._note_shift = getattr(self.backend, "note_shift", None)
        self._reset_warm = getattr(self.backend, "reset_warm", None)
        self.returns_duals = bool(getattr(self.backend, "returns_duals", True))
        self._linearizer: Linearizer | None = None
        self.stage = StageLinearizer(ocp, compiled=self.options.compiled)
        if self.stagewise:
            self.backend.setup(self.stage.qp)
            self.qp = None
        else:
            self.qp = SparseQP(self.stage.qp, self.stage.patterns)
        n = ocp.options.horizon
        self.N = n
        # the guess and the parameters are the linearisation's own input buffers (no copy per step)
        self.xs, self.ws, self.ps = self.stage.inputs
        self._F = ocp.stage_functions()["F"]
        self._F_in = [np.zeros(ocp.nx), np.zeros(ocp.nw), np.zeros(ocp.np)]
        self._F_out = [np.zeros(ocp.nx)]
        self._F_native = compile_native(self._F) if self.options.compiled else None
        if self._F_native is not None:
            self._F_native.bind(self._F_in, self._F_out)
        # the per-step glue in C (controllers.glue) where the linearisation, the model step and the QP are compiled
        parts = getattr(self.backend, "solution_parts", None)
        self.glue: StepGlue | None = None
        if (self.options.glue and self.stagewise and parts is not None and hasattr(self.backend, "solve_in_place")
                and self._F_native is not None and self.stage.compiled):
            self.glue = StepGlue(self.stage.qp, parts, self.xs, self.ws, self.ps, self._F_native, self._F_in,
                                 self._F_out[0])
            entry = getattr(self.backend, "c_entry", None)
            if entry is not None:  # the whole step in one C call (RTISolver.step)
                codes = range(max(_QP_CODES) + 1)
                self.glue.bind_step(self.stage._native, self.stage._check, entry,
                                    [_QP_CODES.get(c) in _SOLVED for c in codes],
                                    [_QP_CODES.get(c) in _USABLE for c in codes], self.options.accept_primal_residual)
                self._bound_calls = (self.backend._solve_c, self.stage._native._fun)
        self.fused = False  # whether the last step was StepGlue.step's one call (its outputs are this step's)
        self._is_setup = False
        self._prepared = False
        self._finite = False
        self._y: np.ndarray | None = None
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def linearizer(self) -> Linearizer:
        """The unscaled linearisation (cost, h, x_next), built on first use by the diagnostics."""
        if self._linearizer is None:
            self._linearizer = Linearizer(self.ocp, compiled=self.options.compiled)
            self._linearizer.set_cost_parameters(self.stage.cost_parameters)
        return self._linearizer

    def _step_model(self, x: np.ndarray, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        """x_{i+1} = F(x_i, w_i, p_i) (eq. 3.14), compiled where a compiler is available."""
        if self._F_native is None:
            return np.asarray(self._F(x, w, p)).ravel()
        self._F_in[0][:] = x
        self._F_in[1][:] = w
        self._F_in[2][:] = p
        self._F_native()
        return self._F_out[0].copy()

    # -- guess ------------------------------------------------------------------------
    def initialize(self, x0: np.ndarray, ws: np.ndarray | None = None) -> None:
        """Guess: the rollout of ``ws`` (default zero input: rotor rates held) from ``x0``."""
        x0 = np.asarray(x0, dtype=float)
        self.ws[:] = 0.0 if ws is None else ws
        self.xs[0] = x0
        for i in range(self.N):
            self.xs[i + 1] = self._step_model(self.xs[i], self.ws[i], self.ps[i])
        self._y = None
        self._prepared = False
        if self._reset_warm is not None:
            self._reset_warm()

    def set_parameters(self, ps: np.ndarray) -> None:
        """Stage parameters over the horizon, (N + 1, n_p) (see :class:`~controllers.ocp.ParameterLayout`)."""
        if ps is not self.ps:  # ``self.ps`` itself: written in place (controllers.glue.ObservationGlue)
            ps = np.asarray(ps, dtype=float)
            if ps.shape != self.ps.shape:
                raise ValueError(f"parameters must have shape {self.ps.shape} (got {ps.shape})")
            self.ps[:] = ps
        self._prepared = False

    @property
    def cost_parameters(self) -> np.ndarray:
        """The runtime weights c_0..c_N, (N + 1, n_c), columns ``controllers.weights.RUNTIME_WEIGHTS``."""
        return self.stage.cost_parameters

    def set_cost_parameters(self, weights: NMPCWeights | np.ndarray) -> None:
        """The runtime weights over the horizon: an :class:`NMPCWeights` (every stage) or c, (n_c,) or per stage
        (N + 1, n_c); validated by :meth:`PerceptionOCP.cost_parameters`. No code generation: the compiled
        linearisation reads them as an input."""
        cs = self.ocp.cost_parameters(weights)
        self.stage.set_cost_parameters(cs)
        if self._linearizer is not None:
            self._linearizer.set_cost_parameters(cs)
        self._prepared = False

    def shift(self) -> None:
        """Shift the guess one interval (u_{N-1} repeated, x_N propagated) and the duals."""
        self._prepared = False
        if self._note_shift is not None:
            self._note_shift()
        if self.glue is not None:  # the stage backend keeps no duals
            flag = self.glue.shift()
            if flag != 0:
                raise RuntimeError(f"{self._F_native.name}: compiled evaluation returned {flag}")
            return
        self.xs[:-1] = self.xs[1:]
        self.ws[:-1] = self.ws[1:]
        x_last = self._step_model(self.xs[-2], self.ws[-1], self.ps[-2])
        self.xs[-1] = x_last if np.isfinite(np.add.reduce(x_last)) else self.xs[-2]
        if self._y is not None:
            self._y = self.qp.shift_duals(self._y)

    # -- RTI phases ----------------------------------------------------------------------
    def prepare(self) -> dict:
        """Preparation phase: linearise and load the QP (before x0 is known). Returns times."""
        t0 = time.perf_counter()
        self._finite = self.stage.evaluate(self.xs, self.ws, self.ps)
        t1 = time.perf_counter()
        self._prepared = True
        if self.stagewise:
            return {"linearization": t1 - t0, "qp_update": 0.0, "preparation": t1 - t0}
        Px, Ax, q, lo, hi = self.qp.assemble()
        if self._finite:
            if not self._is_setup:
                P = self.qp.P_pattern.copy()
                P.data = Px.copy()
                A = self.qp.A_pattern.copy()
                A.data = Ax.copy()
                self.backend.setup(P, q.copy(), A, lo.copy(), hi.copy(), self.qp.row_structure())
                self._is_setup = True
            else:
                self.backend.update(Px=Px, Ax=Ax, q=q)
        self._bounds = (lo, hi)
        t2 = time.perf_counter()
        return {"linearization": t1 - t0, "qp_update": t2 - t1, "preparation": t2 - t0}

    def _solve_qp(self, x0: np.ndarray) -> QPResult:
        self.stage.qp.set_initial_state(x0, self.xs[0])
        if self.stagewise:
            return self.backend.solve()
        lo, hi = self._bounds
        lo[: self.qp.nx] = self.stage.qp.x0
        hi[: self.qp.nx] = self.stage.qp.x0
        self.backend.update(l=lo, u=hi)
        y0 = self._y if self._y is not None and self._y.shape == (self.qp.m,) else np.zeros(self.qp.m)
        return self.backend.solve(np.zeros(self.qp.nv), y0)

    def feedback(self, x0: np.ndarray) -> StepInfo:
        """Feedback phase: embed x0, solve the QP, apply the full step if accepted."""
        if not self._prepared:
            raise RuntimeError("RTISolver.feedback called without prepare()")
        t0 = time.perf_counter()
        self._prepared = False
        x0 = np.asarray(x0, dtype=float)
        if not (self._finite and np.isfinite(np.add.reduce(x0))):
            return StepInfo(QPStatus.NON_FINITE, False, times={"feedback": time.perf_counter() - t0, "qp": 0.0},
                            message="non-finite linearisation or state")
        if self.glue is not None:
            return self._feedback_glue(x0, t0)
        try:
            res: QPResult = self._solve_qp(x0)
        except Exception as exc:  # a backend must not take the controller down
            res = QPResult(QPStatus.ERROR, np.full(1, np.nan), np.full(1, np.nan),
                           message=f"{type(exc).__name__}: {exc}")
        accepted = res.status in (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE) or (
            res.status.usable and res.primal_residual <= self.options.accept_primal_residual)
        if accepted and not np.isfinite(np.add.reduce(res.z) + np.add.reduce(res.y)):
            res.status, accepted = QPStatus.NON_FINITE, False
        step_norm = float("nan")
        if accepted:
            z = res.z if self.stagewise else self.qp.stage_solution(res.z)
            dx, dw = self.stage.qp.deltas(z)
            self.xs += dx
            self.ws += dw
            self._y = res.y.copy() if self.returns_duals and not self.stagewise else None
            step_norm = float(np.max(np.abs(res.z)))
        else:
            self._y = None
        t1 = time.perf_counter()
        return StepInfo(res.status, accepted, res.iterations, 1, res.primal_residual, step_norm,
                        {"feedback": t1 - t0, "qp": res.solve_time}, res.message)

    def _feedback_glue(self, x0: np.ndarray, t0: float) -> StepInfo:
        """:meth:`feedback` on the Riccati solver's own buffers: its status, then the finiteness check and the step
        on the guess in one C call (:meth:`~controllers.glue.StepGlue.apply`); the same decisions as the general
        path (a usable status with a non-finite solution is ``NON_FINITE``, the guess untouched)."""
        self.stage.qp.set_initial_state(x0, self.xs[0])
        t_qp = time.perf_counter()
        status, iterations, residual, message = self.backend.solve_in_place()
        t_solved = time.perf_counter()
        accepted = status in _SOLVED or (status in _USABLE and residual <= self.options.accept_primal_residual)
        return self._outcome(status, accepted, self.glue.apply(accepted), iterations, residual, message,
                             {"feedback": time.perf_counter() - t0, "qp": t_solved - t_qp})

    def _outcome(self, status: QPStatus, accepted: bool, norm: float | None, iterations: int, residual: float,
                 message: str, times: dict) -> StepInfo:
        """The step of a Riccati solve after :meth:`StepGlue.apply`'s ``norm`` (``None``: a non-finite solution, the
        guess untouched: a usable status becomes ``NON_FINITE``); the step norm is NaN where not accepted."""
        if norm is None:
            if status in _USABLE:
                status = QPStatus.NON_FINITE
            accepted, norm = False, float("nan")
        elif not accepted:
            norm = float("nan")
        self._y = None
        return StepInfo(status, accepted, iterations, 1, residual, norm, times, message)

    def step(self, x0: np.ndarray) -> StepInfo:
        """One RTI step: prepare then feedback (the caller shifts afterwards).

        With the glue and the Riccati backend, both phases are one C call (:meth:`StepGlue.step
        <controllers.glue.StepGlue.step>`: the same operations, the GIL released throughout), unless something
        interposes on the solver's or the linearisation's call (a bench's timer, a test's fake: they see every call
        on the path through :meth:`prepare` and :meth:`feedback`).
        """
        glue = self.glue
        self.fused = glue is not None and glue.has_step and self._calls_bound()
        if self.fused:
            return self._step_glue(x0)
        times = self.prepare()
        info = self.feedback(x0)
        info.times.update(times)
        return info

    def _calls_bound(self) -> bool:
        """Whether the backend's and the linearisation's calls are the ones :meth:`StepGlue.bind_step` bound."""
        backend = self.backend
        return ("_call" not in backend.__dict__ and backend._solve_c is self._bound_calls[0]
                and self.stage._native._fun is self._bound_calls[1])

    def _step_glue(self, x0: np.ndarray) -> StepInfo:
        """:meth:`prepare` and :meth:`_feedback_glue` in one C call, with their statuses, decisions and times."""
        glue, backend = self.glue, self.backend
        self._prepared = False
        backend.arm()
        flag = glue.step(x0)
        _, code, finite, accepted, t0, t1, t_qp, t_solved, t_end = glue.step_values[:9]
        if code == -1.0:
            raise RuntimeError(f"{self.stage._native.name}: compiled evaluation returned {flag}")
        self._finite = code != -2.0
        lin = t1 - t0
        times = {"feedback": t_end - t1, "qp": t_solved - t_qp, "linearization": lin, "qp_update": 0.0,
                 "preparation": lin}  # (glue_step leaves t_qp = t_solved where nothing was solved: "qp" 0.0)
        if not self._finite:
            return StepInfo(QPStatus.NON_FINITE, False, message="non-finite linearisation or state", times=times)
        status, iterations, residual, message = backend.report(backend.settle(int(code)), glue.mu_text())
        return self._outcome(status, accepted == 1.0, glue.norm if finite else None, iterations, residual, message,
                             times)

    def solve(self, x0: np.ndarray, max_iterations: int = 50, tolerance: float = 1e-6) -> StepInfo:
        """SQP: Gauss-Newton iterations with full steps until the scaled step is below ``tolerance``."""
        t0 = time.perf_counter()
        info = StepInfo(QPStatus.ERROR, False)
        total_qp = 0
        iterations = 0
        for _ in range(max_iterations):
            info = self.step(x0)
            iterations += 1
            total_qp += info.qp_iterations
            if not info.accepted:
                break
            if info.step_norm < tolerance:
                break
        info.sqp_iterations = iterations
        info.qp_iterations = total_qp
        info.times = {"total": time.perf_counter() - t0}
        return info

    # -- diagnostics ---------------------------------------------------------------------
    def objective(self) -> float:
        """The OCP objective (eq. 3.13 with the slack terms) at the current guess."""
        lin = self.linearizer.evaluate(self.xs, self.ws, self.ps)
        return float(np.sum(lin["cost"]) + lin["costN"])

    def dynamics_defect(self) -> float:
        lin = self.linearizer.evaluate(self.xs, self.ws, self.ps)
        return float(np.max(np.abs(self.xs[1:] - lin["x_next"])))
