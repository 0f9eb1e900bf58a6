"""QP backends: one protocol (:class:`QPBackend`), one lookup table (:data:`QP_BACKENDS`).

A ``"stage"`` backend (the Riccati solver, :mod:`controllers.riccati`) reads the stage QP
(:class:`~controllers.qp_structure.StageQP`) in place; the ``"sparse"`` ones here take its
flattened form (:class:`~controllers.qp_structure.SparseQP`), set up once and updated in place:

    min 1/2 z^T P z + q^T z   s.t.  l <= A z <= u

A backend never raises on a failed solve: it returns a :class:`QPResult` whose :class:`QPStatus`
names what happened.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import osqp
import piqp
import scipy.sparse as sp

from uav_perception_env.errors import ConfigError


class QPStatus(enum.Enum):
    """Outcome of one QP solve, by name."""

    SOLVED = "solved"
    SOLVED_INACCURATE = "solved_inaccurate"
    MAX_ITERATIONS = "max_iterations"
    TIME_LIMIT = "time_limit"
    PRIMAL_INFEASIBLE = "primal_infeasible"
    DUAL_INFEASIBLE = "dual_infeasible"
    NON_CONVEX = "non_convex"
    NON_FINITE = "non_finite"  # the solver's iterate or solution is NaN/inf
    NON_FINITE_DATA = "non_finite_data"  # NaN (or inf other than an absent bound) in the QP data: refused
    FACTORIZATION_FAILED = "factorization_failed"  # a matrix factorisation of the Newton system failed
    ERROR = "error"

    @property
    def usable(self) -> bool:
        """A solution one may apply (possibly after a check of its residuals)."""
        return self in (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE, QPStatus.MAX_ITERATIONS, QPStatus.TIME_LIMIT)


_OSQP_STATUS = {
    osqp.SolverStatus.OSQP_SOLVED: QPStatus.SOLVED,
    osqp.SolverStatus.OSQP_SOLVED_INACCURATE: QPStatus.SOLVED_INACCURATE,
    osqp.SolverStatus.OSQP_MAX_ITER_REACHED: QPStatus.MAX_ITERATIONS,
    osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED: QPStatus.TIME_LIMIT,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE: QPStatus.PRIMAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE: QPStatus.PRIMAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE: QPStatus.DUAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE: QPStatus.DUAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_NON_CVX: QPStatus.NON_CONVEX,
}


@dataclass
class QPResult:
    """Primal z, dual y, status, iterations, primal residual and wall time [s] of one solve."""

    status: QPStatus
    z: np.ndarray
    y: np.ndarray
    iterations: int = 0
    primal_residual: float = float("nan")
    solve_time: float = 0.0
    message: str = ""


@dataclass(frozen=True)
class OSQPSettings:
    """OSQP settings for RTI: no polishing, warm start, loose tolerances, an iteration cap.

    ``adaptive_rho_interval`` > 0 fixes the rho-adaptation schedule (a time-based one makes the
    number of refactorisations depend on the machine's load).
    """

    eps_abs: float = 1e-3
    eps_rel: float = 1e-3
    max_iter: int = 200
    polishing: bool = False
    warm_starting: bool = True
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 50
    check_termination: int = 5
    scaling: int = 10
    rho: float = 1.0
    sigma: float = 1e-6
    alpha: float = 1.6
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("eps_abs", "eps_rel"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"OSQPSettings.{name} must be finite and >= 0 (got {v!r})")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ConfigError(f"OSQPSettings.max_iter must be an integer >= 1 (got {self.max_iter!r})")

    def as_dict(self) -> dict:
        out = {k: getattr(self, k) for k in ("eps_abs", "eps_rel", "max_iter", "polishing", "warm_starting",
                                              "adaptive_rho", "adaptive_rho_interval", "check_termination",
                                              "scaling", "rho", "sigma", "alpha")}
        out.update(self.extra)
        out["verbose"] = False
        return out


class OSQPBackend:
    """OSQP with a fixed sparsity: ``setup`` once, then ``update`` values and ``solve`` warm-started."""

    name = "osqp"
    input_form = "sparse"
    returns_duals = True

    def __init__(self, settings: OSQPSettings | None = None) -> None:
        self.settings = settings if settings is not None else OSQPSettings()
        self._solver: osqp.OSQP | None = None
        self.n = 0
        self.m = 0

    def setup(self, P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, l: np.ndarray, u: np.ndarray,
              structure: RowStructure | None = None) -> None:
        """Build the solver for this pattern (P upper triangular, both CSC); ``structure`` is not needed."""
        self._solver = osqp.OSQP()
        self.n, self.m = A.shape[1], A.shape[0]
        self._solver.setup(P, q, A, l, u, **self.settings.as_dict())

    def update(self, *, Px: np.ndarray | None = None, Ax: np.ndarray | None = None, q: np.ndarray | None = None,
               l: np.ndarray | None = None, u: np.ndarray | None = None) -> None:
        """Replace values in place (same pattern); new matrices refactorise the KKT system once."""
        kw = {}
        if Px is not None:
            kw["Px"] = Px
        if Ax is not None:
            kw["Ax"] = Ax
        if q is not None:
            kw["q"] = q
        if l is not None:
            kw["l"] = l
        if u is not None:
            kw["u"] = u
        self._solver.update(**kw)

    def solve(self, z0: np.ndarray | None = None, y0: np.ndarray | None = None) -> QPResult:
        t0 = time.perf_counter()
        try:
            if z0 is not None and y0 is not None:
                self._solver.warm_start(x=z0, y=y0)
            res = self._solver.solve(raise_error=False)
        except Exception as exc:  # the native solver reports errors as exceptions
            return QPResult(QPStatus.ERROR, np.full(self.n, np.nan), np.full(self.m, np.nan),
                            solve_time=time.perf_counter() - t0, message=f"{type(exc).__name__}: {exc}")
        status = _OSQP_STATUS.get(res.info.status_val, QPStatus.ERROR)
        z = np.asarray(res.x, dtype=float)
        y = np.asarray(res.y, dtype=float)
        if status.usable and not (np.all(np.isfinite(z)) and np.all(np.isfinite(y))):
            status = QPStatus.NON_FINITE
        return QPResult(status, z, y, int(res.info.iter), float(res.info.prim_res), time.perf_counter() - t0,
                        str(res.info.status))


@dataclass(frozen=True)
class RowStructure:
    """Which rows of A are equalities, general inequalities and single-variable bounds.

    Bound rows have one nonzero each; an interior-point backend turns them into variable bounds.
    ``initial`` (the x0 rows, one nonzero each), ``dynamics`` (rows with -I on x_{i+1}) and
    ``stages`` = (N, n_x, n_w, n_h) describe the OCP structure (HPIPM's stage grouping).
    """

    equality: np.ndarray
    inequality: np.ndarray
    bound: np.ndarray
    initial: np.ndarray | None = None
    dynamics: np.ndarray | None = None
    stages: tuple[int, int, int, int] | None = None
    num_controls: int | None = None


@dataclass(frozen=True)
class PIQPSettings:
    """PIQP settings: tolerances, iteration cap, KKT solver (``"sparse_multistage"`` uses the OCP's stages)."""

    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    max_iter: int = 60
    kkt_solver: str = "sparse_multistage"

    def __post_init__(self) -> None:
        for name in ("eps_abs", "eps_rel"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"PIQPSettings.{name} must be finite and > 0 (got {v!r})")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ConfigError(f"PIQPSettings.max_iter must be an integer >= 1 (got {self.max_iter!r})")
        if not hasattr(piqp.KKTSolver, self.kkt_solver):
            raise ConfigError(f"PIQPSettings.kkt_solver must name a piqp.KKTSolver, e.g. 'sparse_ldlt' or "
                              f"'sparse_multistage' (got {self.kkt_solver!r})")


_PIQP_STATUS = {
    piqp.Status.PIQP_SOLVED: QPStatus.SOLVED,
    piqp.Status.PIQP_MAX_ITER_REACHED: QPStatus.MAX_ITERATIONS,
    piqp.Status.PIQP_PRIMAL_INFEASIBLE: QPStatus.PRIMAL_INFEASIBLE,
    piqp.Status.PIQP_DUAL_INFEASIBLE: QPStatus.DUAL_INFEASIBLE,
    piqp.Status.PIQP_NUMERICS: QPStatus.ERROR,
    piqp.Status.PIQP_UNSOLVED: QPStatus.ERROR,
    piqp.Status.PIQP_INVALID_SETTINGS: QPStatus.ERROR,
}


def _submatrix_map(A: sp.csc_matrix, rows: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
    """A[rows] in CSC and the positions of its data in A.data."""
    ids = A.copy()
    ids.data = np.arange(1, A.nnz + 1, dtype=np.float64)
    sub = ids.tocsr()[rows].tocsc()
    sub.sort_indices()
    perm = sub.data.astype(np.int64) - 1
    return sub, perm


INFINITE_BOUND = 1e19  # |l|, |u| at or beyond this mean "no bound" (OSQP's convention is 1e30; both map to inf)


def variable_bounds(coef: np.ndarray, lower: np.ndarray, upper: np.ndarray, cols: np.ndarray,
                    n: int) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds on the variables from single-entry rows l <= coef x_col <= u (flipped where coef < 0)."""
    lo, hi = lower / coef, upper / coef
    flip = coef < 0
    lo[flip], hi[flip] = hi[flip], lo[flip]
    x_l = np.full(n, -np.inf)
    x_u = np.full(n, np.inf)
    x_l[cols] = np.where(lo <= -INFINITE_BOUND, -np.inf, lo)
    x_u[cols] = np.where(hi >= INFINITE_BOUND, np.inf, hi)
    return x_l, x_u


class StoredQPData:
    """For backends that load the QP at solve time: ``update`` stores the new values in place."""

    def _store(self, P: sp.csc_matrix, A: sp.csc_matrix, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        self._Px, self._Ax = P.data.copy(), A.data.copy()
        self._q, self._l, self._u = q.copy(), l.copy(), u.copy()
        self._matrices_dirty = True

    def update(self, *, Px: np.ndarray | None = None, Ax: np.ndarray | None = None, q: np.ndarray | None = None,
               l: np.ndarray | None = None, u: np.ndarray | None = None) -> None:
        """Overwrite any of the QP's values (same sparsity pattern)."""
        if Px is not None:
            self._Px[:] = Px
            self._matrices_dirty = True
        if Ax is not None:
            self._Ax[:] = Ax
            self._matrices_dirty = True
        if q is not None:
            self._q[:] = q
        if l is not None:
            self._l[:] = l
        if u is not None:
            self._u[:] = u


class PIQPBackend(StoredQPData):
    """PIQP (proximal interior point): equalities, inequalities and variable bounds split once.

    Interior-point iterations converge in a near-constant number of steps, which bounds the
    worst case better than ADMM; there is no warm start (the guesses are ignored).
    """

    name = "piqp"
    input_form = "sparse"
    returns_duals = True

    def __init__(self, settings: PIQPSettings | None = None) -> None:
        self.settings = settings if settings is not None else PIQPSettings()
        self.structure: RowStructure | None = None
        self.n = 0
        self.m = 0

    def setup(self, P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, l: np.ndarray, u: np.ndarray,
              structure: RowStructure | None = None) -> None:
        if structure is None:
            raise ConfigError("PIQPBackend.setup needs the row structure (equality/inequality/bound rows)")
        self.structure = structure
        self.n, self.m = A.shape[1], A.shape[0]
        self._P = sp.triu(P).tocsc()
        if self._P.nnz != P.nnz:
            raise ConfigError("PIQPBackend.setup: P must be upper triangular")
        self._Aeq, self._eq_perm = _submatrix_map(A, structure.equality)
        self._G, self._in_perm = _submatrix_map(A, structure.inequality)
        ids = A.copy()
        ids.data = np.arange(1, A.nnz + 1, dtype=np.float64)
        bound = ids.tocsr()[structure.bound]
        if np.any(np.diff(bound.indptr) != 1):
            raise ConfigError("RowStructure.bound rows must have exactly one nonzero each")
        self._b_cols = bound.indices.copy()
        self._b_data_idx = bound.data.astype(np.int64) - 1
        self._solver = None
        self._store(P, A, q, l, u)

    def _load(self) -> None:
        st = self.structure
        self._P.data[:] = self._Px
        self._Aeq.data[:] = self._Ax[self._eq_perm]
        self._G.data[:] = self._Ax[self._in_perm]
        x_l, x_u = variable_bounds(self._Ax[self._b_data_idx], self._l[st.bound], self._u[st.bound], self._b_cols,
                                   self.n)
        b = self._l[st.equality]
        h_l = np.where(self._l[st.inequality] <= -1e19, -np.inf, self._l[st.inequality])
        h_u = np.where(self._u[st.inequality] >= 1e19, np.inf, self._u[st.inequality])
        if self._solver is None:
            solver = piqp.SparseSolver()
            s = self.settings
            solver.settings.eps_abs = s.eps_abs
            solver.settings.eps_rel = s.eps_rel
            solver.settings.max_iter = s.max_iter
            solver.settings.kkt_solver = getattr(piqp.KKTSolver, s.kkt_solver)
            solver.setup(self._P, self._q, self._Aeq, b, self._G, h_l, h_u, x_l, x_u)
            self._solver = solver
        elif self._matrices_dirty:
            self._solver.update(P=self._P, c=self._q, A=self._Aeq, b=b, G=self._G, h_l=h_l, h_u=h_u, x_l=x_l,
                                x_u=x_u)
        else:
            self._solver.update(c=self._q, b=b, h_l=h_l, h_u=h_u, x_l=x_l, x_u=x_u)
        self._matrices_dirty = False

    def solve(self, z0: np.ndarray | None = None, y0: np.ndarray | None = None) -> QPResult:
        t0 = time.perf_counter()
        try:
            self._load()
            status_raw = self._solver.solve()
            res = self._solver.result
        except Exception as exc:
            return QPResult(QPStatus.ERROR, np.full(self.n, np.nan), np.full(self.m, np.nan),
                            solve_time=time.perf_counter() - t0, message=f"{type(exc).__name__}: {exc}")
        status = _PIQP_STATUS.get(status_raw, QPStatus.ERROR)
        z = np.asarray(res.x, dtype=float)
        y = np.zeros(self.m)
        st = self.structure
        y[st.equality] = res.y
        y[st.inequality] = np.asarray(res.z_u) - np.asarray(res.z_l)
        if status.usable and not np.all(np.isfinite(z)):
            status = QPStatus.NON_FINITE
        return QPResult(status, z, y, int(res.info.iter), float(res.info.primal_res), time.perf_counter() - t0,
                        str(status_raw))


@dataclass(frozen=True)
class HPIPMSettings:
    """HPIPM (Riccati-based interior point, via CasADi's ``conic``) settings."""

    mode: str = "speed"
    iter_max: int = 50
    tol_stat: float = 1e-5
    tol_eq: float = 1e-6
    tol_ineq: float = 1e-6
    tol_comp: float = 1e-6
    warm_start: bool = False

    def __post_init__(self) -> None:
        modes = ("speed_abs", "speed", "balance", "robust")
        if self.mode not in modes:
            raise ConfigError(f"HPIPMSettings.mode must be one of {modes} (got {self.mode!r})")
        if not (isinstance(self.iter_max, int) and self.iter_max >= 1):
            raise ConfigError(f"HPIPMSettings.iter_max must be an integer >= 1 (got {self.iter_max!r})")


class HPIPMBackend:
    """HPIPM through CasADi: the OCP-structured QP solved by a Riccati recursion per iteration.

    Rows are regrouped as HPIPM wants them, [gap_0 lincon_0 gap_1 lincon_1 ...]; the x0 rows and
    the single-variable rows become box bounds on the variables.
    """

    name = "hpipm"
    input_form = "sparse"
    returns_duals = True

    def __init__(self, settings: HPIPMSettings | None = None) -> None:
        self.settings = settings if settings is not None else HPIPMSettings()
        self.n = 0
        self.m = 0

    def setup(self, P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, l: np.ndarray, u: np.ndarray,
              structure: RowStructure | None = None) -> None:
        import casadi as ca

        if structure is None or structure.stages is None or structure.dynamics is None:
            raise ConfigError("HPIPMBackend.setup needs the OCP row structure (stages, dynamics rows)")
        n_stages, nx, nw, nh = structure.stages
        self.n, self.m = A.shape[1], A.shape[0]
        self.structure = structure
        dyn = structure.dynamics.reshape(n_stages, nx)
        ineq = structure.inequality.reshape(n_stages, nh)
        self._rows = np.concatenate([np.r_[dyn[i], ineq[i]] for i in range(n_stages)])
        self._sub, self._a_perm = _submatrix_map(A, self._rows)
        # full symmetric H from the upper triangle
        ids = P.copy()
        ids.data = np.arange(1, P.nnz + 1, dtype=np.float64)
        full = (ids + sp.triu(ids, 1).T).tocsc()
        full.sort_indices()
        self._h_perm = full.data.astype(np.int64) - 1
        self._h_sp = ca.Sparsity(full.shape[0], full.shape[1], full.indptr.tolist(), full.indices.tolist())
        sub = self._sub
        self._a_sp = ca.Sparsity(sub.shape[0], sub.shape[1], sub.indptr.tolist(), sub.indices.tolist())
        bound_rows = np.r_[structure.initial, structure.bound]
        a_ids = A.copy()
        a_ids.data = np.arange(1, A.nnz + 1, dtype=np.float64)
        bound = a_ids.tocsr()[bound_rows]
        if np.any(np.diff(bound.indptr) != 1):
            raise ConfigError("RowStructure bound/initial rows must have exactly one nonzero each")
        self._b_rows = bound_rows
        self._b_cols = bound.indices.copy()
        self._b_idx = bound.data.astype(np.int64) - 1
        st = self.settings
        opts = {"N": n_stages, "nx": [nx] * (n_stages + 1), "nu": [nw] * n_stages + [0],
                "ng": [nh] * n_stages + [0], "inf": 1e10, "error_on_fail": False,
                "hpipm": {"mode": st.mode, "iter_max": st.iter_max, "res_g_max": st.tol_stat, "res_b_max": st.tol_eq,
                          "res_d_max": st.tol_ineq, "res_m_max": st.tol_comp, "warm_start": int(st.warm_start)}}
        self._solver = ca.conic("hpipm_qp", "hpipm", {"h": self._h_sp, "a": self._a_sp}, opts)
        self._Px, self._Ax = P.data.copy(), A.data.copy()
        self._q, self._l, self._u = q.copy(), l.copy(), u.copy()

    def update(self, *, Px: np.ndarray | None = None, Ax: np.ndarray | None = None, q: np.ndarray | None = None,
               l: np.ndarray | None = None, u: np.ndarray | None = None) -> None:
        for name, value in (("_Px", Px), ("_Ax", Ax), ("_q", q), ("_l", l), ("_u", u)):
            if value is not None:
                getattr(self, name)[:] = value

    def solve(self, z0: np.ndarray | None = None, y0: np.ndarray | None = None) -> QPResult:
        import casadi as ca

        t0 = time.perf_counter()
        try:
            lbx, ubx = variable_bounds(self._Ax[self._b_idx], self._l[self._b_rows], self._u[self._b_rows],
                                       self._b_cols, self.n)
            lba = self._l[self._rows]
            uba = self._u[self._rows]
            lba = np.where(lba <= -1e19, -np.inf, lba)
            uba = np.where(uba >= 1e19, np.inf, uba)
            res = self._solver(h=ca.DM(self._h_sp, self._Px[self._h_perm]), g=self._q,
                               a=ca.DM(self._a_sp, self._Ax[self._a_perm]), lba=lba, uba=uba, lbx=lbx, ubx=ubx)
            stats = self._solver.stats()
        except Exception as exc:
            return QPResult(QPStatus.ERROR, np.full(self.n, np.nan), np.full(self.m, np.nan),
                            solve_time=time.perf_counter() - t0, message=f"{type(exc).__name__}: {exc}")
        z = np.asarray(res["x"]).ravel()
        y = np.zeros(self.m)
        y[self._rows] = np.asarray(res["lam_a"]).ravel()
        ret = str(stats.get("return_status", ""))
        success = bool(stats.get("success", False))
        if success:
            status = QPStatus.SOLVED
        elif "MAX_ITER" in ret.upper():
            status = QPStatus.MAX_ITERATIONS
        elif "NAN" in ret.upper() or "INCONS" in ret.upper():
            status = QPStatus.NON_FINITE
        else:
            status = QPStatus.ERROR
        if status.usable and not np.all(np.isfinite(z)):
            status = QPStatus.NON_FINITE
        iters = int(stats.get("iter_count", stats.get("iter", 0)) or 0)
        # CasADi's HPIPM stats carry no residuals: an iteration-capped result is not applied
        prim = float("nan")
        return QPResult(status, z, y, iters, prim, time.perf_counter() - t0, ret)


class QPBackend(Protocol):
    """What the RTI needs of a QP backend.

    ``input_form`` is ``"stage"`` (``setup(qp: StageQP)``, then ``solve()`` reads the stage QP in
    place) or ``"sparse"`` (``setup(P, q, A, l, u, structure)``, ``update(...)``,
    ``solve(z0, y0)`` on the flattened QP of :class:`~controllers.qp_structure.SparseQP`).
    ``returns_duals``: whether ``QPResult.y`` holds the QP's multipliers (the RTI keeps and
    shifts them as the next warm start only then).
    """

    name: str
    input_form: str
    returns_duals: bool

    def setup(self, *args: Any) -> None: ...

    def solve(self, *args: Any) -> QPResult: ...


def _riccati_class() -> type:
    from .riccati import RiccatiBackend

    return RiccatiBackend


QP_BACKENDS: dict[str, Callable[[], type]] = {
    "osqp": lambda: OSQPBackend, "piqp": lambda: PIQPBackend, "hpipm": lambda: HPIPMBackend,
    "riccati": _riccati_class,
}
"""Backend classes by name (each built with its settings dataclass, ``RTIOptions.<name>``)."""


def make_backend(backend: str | object, settings: object | None = None) -> QPBackend:
    """A backend instance by name (with ``settings``), or the given object (checked against the protocol)."""
    if isinstance(backend, str):
        if backend not in QP_BACKENDS:
            raise ConfigError(f"qp_backend must be one of {sorted(QP_BACKENDS)} or a backend object (got {backend!r})")
        return QP_BACKENDS[backend]()(settings)
    for attr in ("setup", "solve"):
        if not callable(getattr(backend, attr, None)):
            raise ConfigError(f"qp_backend object must define {attr}() (got {type(backend).__name__})")
    form = getattr(backend, "input_form", "sparse")
    if form not in ("sparse", "stage"):
        raise ConfigError(f"qp_backend.input_form must be 'sparse' or 'stage' (got {form!r})")
    if form == "sparse" and not callable(getattr(backend, "update", None)):
        raise ConfigError(f"a sparse qp_backend object must define update() (got {type(backend).__name__})")
    return backend
