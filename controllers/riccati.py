"""A Riccati-recursion interior-point QP backend written for this OCP's structure (C, compiled once).

The QP of :class:`~controllers.qp_structure.SparseQP` is regrouped by stage: dynamics
(A_k, B_k, b_k), cost blocks (Q_k, R_k diagonal, slack weights), stage constraints
C_k x + D_k u - s <= d with one slack per row (eq. 4.15, 4.20) and the boxes. The slacks are
eliminated inside each stage, so the recursion runs over (x, u) with n_u = K; the QP bound
s >= 0 is dropped because with the cost w s^2 an optimal slack is never negative.
Mehrotra predictor-corrector, a bounded number of iterations, no allocation per call.

The C solver checks its arguments and data on every call and answers with a
:class:`RiccatiStatus` (mapped to :class:`~controllers.qp.QPStatus` by :data:`QP_STATUS`);
:class:`RiccatiLibrary` compiles it for one set of dimensions (cached, see
:mod:`controllers.build`) and refuses buffers that do not match N and the dimensions.
"""

from __future__ import annotations

import ctypes
import enum
import functools
import shutil
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from uav_perception_env.errors import ConfigError

from .build import cache_key, compile_shared, compiler_available, cpu_identity, load_library
from .qp import QPResult, QPStatus, RowStructure, StoredQPData

SOURCE = Path(__file__).with_name("riccati_ipm.c")
FLAGS = ("-O3", "-march=native", "-fno-math-errno")
# a build for tests: every out-of-bounds access or undefined operation aborts with a report
SANITIZE_FLAGS = ("-O0", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined", "-fno-sanitize-recover=all")
STACK_LIMIT = 65536  # doubles of stack arrays per Riccati step (the C source's #error bound)


class RiccatiStatus(enum.IntEnum):
    """Return codes of ``riccati_ipm`` (``rip_status`` in the C source)."""

    SOLVED = 0
    MAX_ITERATIONS = 1
    NON_FINITE = 2  # an iterate became NaN/inf
    INVALID_ARGS = 3  # N, dimensions, work length, index arrays or settings out of range
    NON_FINITE_DATA = 4  # NaN anywhere, or inf anywhere but a bound
    INFEASIBLE = 5  # a lower bound above its upper bound, or diverging iterates (mu up 1e8, residual stalled)
    UNBOUNDED = 6  # a slack with a linear cost but no weight, in no active row
    FACTORIZATION = 7  # the Riccati Cholesky (or a slack pivot) failed
    NON_CONVEX = 8  # a negative R or slack weight


QP_STATUS: Mapping[RiccatiStatus, QPStatus] = {
    RiccatiStatus.SOLVED: QPStatus.SOLVED,
    RiccatiStatus.MAX_ITERATIONS: QPStatus.MAX_ITERATIONS,
    RiccatiStatus.NON_FINITE: QPStatus.NON_FINITE,
    RiccatiStatus.INVALID_ARGS: QPStatus.ERROR,
    RiccatiStatus.NON_FINITE_DATA: QPStatus.NON_FINITE_DATA,
    RiccatiStatus.INFEASIBLE: QPStatus.PRIMAL_INFEASIBLE,
    RiccatiStatus.UNBOUNDED: QPStatus.DUAL_INFEASIBLE,
    RiccatiStatus.FACTORIZATION: QPStatus.FACTORIZATION_FAILED,
    RiccatiStatus.NON_CONVEX: QPStatus.NON_CONVEX,
}


class _Args(ctypes.Structure):
    _fields_ = [("N", ctypes.c_int), ("max_iter", ctypes.c_int), ("tol", ctypes.c_double),
                ("mu0", ctypes.c_double), ("step_tol", ctypes.c_double), ("nx", ctypes.c_int),
                ("nu", ctypes.c_int), ("ns", ctypes.c_int), ("ng", ctypes.c_int), ("nbx", ctypes.c_int),
                ("work_len", ctypes.c_longlong)]


@dataclass(frozen=True)
class RiccatiDims:
    """Stage dimensions of the solver: states, controls, slacks, general rows, state bounds."""

    nx: int
    nu: int
    ns: int
    ng: int
    nbx: int

    def __post_init__(self) -> None:
        for name, low in (("nx", 1), ("nu", 1), ("ns", 0), ("ng", 0), ("nbx", 0)):
            v = getattr(self, name)
            if not (isinstance(v, int | np.integer) and v >= low):
                raise ConfigError(f"RiccatiDims.{name} must be an integer >= {low} (got {v!r})")
        if self.nbx > self.nx:
            raise ConfigError(f"RiccatiDims.nbx must be <= nx = {self.nx} (got {self.nbx})")
        nz = self.nx + self.nu
        if self.nx * nz + self.nu * self.nu + 4 * nz > STACK_LIMIT:
            raise ConfigError(f"RiccatiDims: nx*(nx+nu) + nu^2 + 4(nx+nu) must be <= {STACK_LIMIT} (the solver's "
                              f"stack arrays; got nx={self.nx}, nu={self.nu})")

    @property
    def mrow(self) -> int:
        """Inequality rows per stage: general rows, u upper and lower, x upper and lower."""
        return self.ng + 2 * self.nu + 2 * self.nbx

    def buffer_sizes(self, N: int) -> dict[str, int]:
        """Length of every float64 buffer of ``riccati_ipm`` for horizon N (``work`` excluded)."""
        nx, nu, ns, ng, nbx = self.nx, self.nu, self.ns, self.ng, self.nbx
        return {"A": N * nx * nx, "B": N * nx * nu, "b": N * nx, "Q": (N + 1) * nx * nx, "q": (N + 1) * nx,
                "R": N * nu, "r": N * nu, "Z": N * ns, "z": N * ns, "C": N * ng * nx, "D": N * ng * nu,
                "d": N * ng, "lbu": N * nu, "ubu": N * nu, "lbx": N * nbx, "ubx": N * nbx, "x0": nx,
                "x": (N + 1) * nx, "u": N * nu, "s": N * ns, "lam": (N + 1) * self.mrow,
                "t": (N + 1) * self.mrow, "info": 8}


_ARG_ORDER = ("A", "B", "b", "Q", "q", "R", "r", "Z", "z", "C", "D", "sidx", "d", "lbu", "ubu", "idxbx", "lbx",
              "ubx", "x0", "x", "u", "s", "lam", "t", "work", "info")


def riccati_library(dims: RiccatiDims, flags: tuple[str, ...] = FLAGS) -> Path:
    """The solver compiled for ``dims`` (cached; the key is the source, flags, dims and CPU identity)."""
    source = SOURCE.read_text()
    defines = [f"-D{k.upper()}={getattr(dims, k)}" for k in ("nx", "nu", "ns", "ng", "nbx")]

    def write_source(tmp: Path) -> Path:
        return Path(shutil.copy(SOURCE, tmp / SOURCE.name))

    key = cache_key(source, repr(defines), repr(flags), cpu_identity())
    return compile_shared("riccati_ipm", key, write_source, [*flags, *defines])


class RiccatiLibrary:
    """The loaded solver for one set of dimensions; :meth:`bind` checks buffers against N."""

    def __init__(self, dims: RiccatiDims, flags: tuple[str, ...] = FLAGS) -> None:
        self.dims = dims
        self._lib = load_library(riccati_library(dims, flags))
        self._lib.riccati_ipm_work_size.restype = ctypes.c_longlong
        self._lib.riccati_ipm_work_size.argtypes = [ctypes.c_int]
        self._fun = self._lib.riccati_ipm
        self._fun.restype = ctypes.c_int

    def work_size(self, N: int) -> int:
        """Doubles of workspace for horizon N; :class:`ConfigError` where N is out of range."""
        if not (isinstance(N, int | np.integer) and 1 <= N <= np.iinfo(np.int32).max):
            raise ConfigError(f"RiccatiLibrary: horizon N must be an integer >= 1 (got {N!r})")
        size = int(self._lib.riccati_ipm_work_size(int(N)))
        if size < 0:
            raise ConfigError(f"RiccatiLibrary: horizon N = {N} is too long for dimensions {self.dims} "
                              f"(the solver's indices would overflow a C int)")
        return size

    def bind(self, N: int, settings: RiccatiSettings, buffers: Mapping[str, np.ndarray]) -> Callable[[], int]:
        """A call of the solver on these buffers (float64, C-contiguous, sizes of
        :meth:`RiccatiDims.buffer_sizes`; int32 ``sidx`` (ng) and ``idxbx`` (nbx); ``work`` of
        :meth:`work_size`), each checked here. The buffers must outlive the call object."""
        dims = self.dims
        want = dict(dims.buffer_sizes(N), work=self.work_size(N))
        for name, size in want.items():
            a = buffers.get(name)
            if a is None or a.dtype != np.float64 or not a.flags.c_contiguous or a.size != size:
                got = "missing" if a is None else f"{a.dtype} of size {a.size}"
                raise ConfigError(f"RiccatiLibrary.bind: buffer {name!r} must be C-contiguous float64 of size {size} "
                                  f"for N = {N} and {dims} (got {got})")
        for name, size, low, high in (("sidx", dims.ng, -1, dims.ns), ("idxbx", dims.nbx, 0, dims.nx)):
            a = buffers.get(name)
            if a is None or a.dtype != np.int32 or not a.flags.c_contiguous or a.size != size:
                raise ConfigError(f"RiccatiLibrary.bind: {name!r} must be C-contiguous int32 of size {size}")
            if np.any((a < low) | (a >= high)):
                raise ConfigError(f"RiccatiLibrary.bind: {name!r} entries must lie in [{low}, {high}) (got {a})")
        args = _Args(int(N), settings.max_iter, settings.tol, settings.mu0, settings.step_tol, dims.nx, dims.nu,
                     dims.ns, dims.ng, dims.nbx, want["work"])
        ptrs = [_ptr(buffers[k], ctypes.c_int if k in ("sidx", "idxbx") else ctypes.c_double) for k in _ARG_ORDER]
        call = functools.partial(self._fun, ctypes.byref(args), *ptrs)
        call.keep = (args, buffers)  # type: ignore[attr-defined]
        return call


@dataclass(frozen=True)
class RiccatiSettings:
    """Tolerance on complementarity and inequality residual, iteration cap, initial barrier."""

    tol: float = 1e-6
    step_tol: float = 1e-4
    max_iter: int = 30
    mu0: float = 1.0

    def __post_init__(self) -> None:
        for name in ("tol", "step_tol", "mu0"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"RiccatiSettings.{name} must be finite and > 0 (got {v!r})")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ConfigError(f"RiccatiSettings.max_iter must be an integer >= 1 (got {self.max_iter!r})")


def _ptr(a: np.ndarray, ctype=ctypes.c_double):
    return a.ctypes.data_as(ctypes.POINTER(ctype))


class RiccatiBackend(StoredQPData):
    """Structure-exploiting interior point for the OCP QP (needs gcc; see the module docstring)."""

    name = "riccati"

    def __init__(self, settings: RiccatiSettings | None = None) -> None:
        if not compiler_available():
            raise ConfigError("qp_backend='riccati' needs gcc to compile its solver; use 'piqp' instead")
        self.settings = settings if settings is not None else RiccatiSettings()
        self.n = 0
        self.m = 0

    def setup(self, P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, l: np.ndarray, u: np.ndarray,
              structure: RowStructure | None = None) -> None:
        if structure is None or structure.stages is None or structure.num_controls is None:
            raise ConfigError("RiccatiBackend.setup needs the OCP row structure (stages, num_controls)")
        n_st, nx, nw, nh = structure.stages
        nu = structure.num_controls
        ns = nw - nu
        self.N, self.nx, self.nu, self.ns, self.nh, self.nw = n_st, nx, nu, ns, nh, nw
        self.n, self.m = A.shape[1], A.shape[0]
        ms = (self.m - nx) // n_st
        nbx = ms - nx - nh - nw
        self.nbx = nbx
        ox = np.arange(n_st + 1) * (nx + nw)
        r0 = nx + np.arange(n_st) * ms
        # which variable and stage each column is
        ids_csc = A.copy()
        ids_csc.data = np.arange(A.nnz, dtype=np.float64)
        Acoo = ids_csc.tocoo()
        rows, cols, pos = Acoo.row, Acoo.col, Acoo.data.astype(np.int64)
        stage_of_col = np.minimum(cols // (nx + nw), n_st)
        local_col = cols - ox[stage_of_col]
        stage_of_row = np.clip((rows - nx) // ms, 0, n_st - 1)
        local_row = np.where(rows < nx, rows, (rows - nx) - stage_of_row * ms)
        is_init = rows < nx
        maps = {}

        def pick(mask):
            return pos[mask], stage_of_row[mask], local_row[mask], stage_of_col[mask], local_col[mask]

        # dynamics rows
        dyn = ~is_init & (local_row < nx)
        sc_eq = stage_of_col == stage_of_row
        p_, sr, lr, sc, lc = pick(dyn & sc_eq & (local_col < nx))
        maps["A"] = (p_, sr * nx * nx + lr * nx + lc)
        p_, sr, lr, sc, lc = pick(dyn & sc_eq & (local_col >= nx) & (local_col < nx + nu))
        maps["B"] = (p_, sr * nx * nu + lr * nu + (lc - nx))
        nxt = dyn & (stage_of_col == stage_of_row + 1)
        vals = A.data[pos[nxt]]
        if not (np.all(local_col[nxt] == local_row[nxt]) and np.allclose(vals, -1.0)):
            raise ConfigError("RiccatiBackend: dynamics rows must have -I on x_{k+1}")
        if np.any(dyn & sc_eq & (local_col >= nx + nu)):
            raise ConfigError("RiccatiBackend: slacks must not enter the dynamics")
        # stage constraint rows
        hr = ~is_init & (local_row >= nx) & (local_row < nx + nh)
        p_, sr, lr, sc, lc = pick(hr & (local_col < nx))
        maps["C"] = (p_, sr * nh * nx + (lr - nx) * nx + lc)
        p_, sr, lr, sc, lc = pick(hr & (local_col >= nx) & (local_col < nx + nu))
        maps["D"] = (p_, sr * nh * nu + (lr - nx) * nu + (lc - nx))
        smask = hr & (local_col >= nx + nu)
        sidx = np.full(nh, -1, dtype=np.int32)
        for st_, lr_, lc_, v in zip(stage_of_row[smask], local_row[smask], local_col[smask], A.data[pos[smask]],
                                    strict=True):
            if not np.isclose(v, -1.0):
                raise ConfigError("RiccatiBackend: slack coefficients must be -1")
            j = int(lc_ - nx - nu)
            if st_ == 0:
                sidx[lr_ - nx] = j
        self.sidx = sidx
        # bound rows: coefficient positions, targets
        wb = ~is_init & (local_row >= nx + nh) & (local_row < nx + nh + nw)
        xb = ~is_init & (local_row >= nx + nh + nw)
        self._u_pos = pos[wb & (local_col < nx + nu)]
        self._u_rows = rows[wb & (local_col < nx + nu)]
        self._u_tgt = stage_of_row[wb & (local_col < nx + nu)] * nu + (local_col[wb & (local_col < nx + nu)] - nx)
        self._x_pos, self._x_rows = pos[xb], rows[xb]
        sx = stage_of_col[xb]
        idxbx = local_col[xb][sx == 1]
        self.idxbx = np.ascontiguousarray(idxbx.astype(np.int32))
        order = {int(c): i for i, c in enumerate(idxbx)}
        self._x_tgt = (sx - 1) * nbx + np.array([order[int(c)] for c in local_col[xb]], dtype=np.int64)
        self._i_pos, self._i_rows, self._i_tgt = pos[is_init], rows[is_init], local_col[is_init]
        self._maps = maps
        self._dyn_tgt = stage_of_row[nxt] * nx + local_row[nxt]
        self._dyn_rows = rows[nxt]
        self._h_rows = np.concatenate([r0[k] + nx + np.arange(nh) for k in range(n_st)])
        # P: x blocks and diagonals
        Pcoo_ids = P.copy()
        Pcoo_ids.data = np.arange(P.nnz, dtype=np.float64)
        Pc = Pcoo_ids.tocoo()
        prow, pcol, ppos = Pc.row, Pc.col, Pc.data.astype(np.int64)
        st_r = np.minimum(prow // (nx + nw), n_st)
        lr_p, lc_p = prow - ox[st_r], pcol - ox[st_r]
        xx = (lr_p < nx) & (lc_p < nx)
        self._q_pos = ppos[xx]
        self._q_tgt1 = st_r[xx] * nx * nx + lr_p[xx] * nx + lc_p[xx]
        self._q_tgt2 = st_r[xx] * nx * nx + lc_p[xx] * nx + lr_p[xx]
        uu = (lr_p >= nx) & (lr_p == lc_p) & (lr_p < nx + nu)
        self._r_pos, self._r_tgt = ppos[uu], st_r[uu] * nu + (lr_p[uu] - nx)
        ss = (lr_p >= nx + nu) & (lr_p == lc_p)
        self._z_pos, self._z_tgt = ppos[ss], st_r[ss] * ns + (lr_p[ss] - nx - nu)
        # gradient index maps
        self._qx_idx = (ox[:, None] + np.arange(nx)[None, :]).ravel()
        self._qu_idx = (ox[:n_st, None] + nx + np.arange(nu)[None, :]).ravel()
        self._qs_idx = (ox[:n_st, None] + nx + nu + np.arange(ns)[None, :]).ravel()
        # buffers
        N = n_st
        self.bufs = {
            "A": np.zeros(N * nx * nx), "B": np.zeros(N * nx * nu), "b": np.zeros(N * nx),
            "Q": np.zeros((N + 1) * nx * nx), "q": np.zeros((N + 1) * nx), "R": np.zeros(N * nu),
            "r": np.zeros(N * nu), "Z": np.zeros(N * ns), "z": np.zeros(N * ns), "C": np.zeros(N * nh * nx),
            "D": np.zeros(N * nh * nu), "d": np.zeros(N * nh), "lbu": np.full(N * nu, -1e10),
            "ubu": np.full(N * nu, 1e10), "lbx": np.full(N * nbx, -1e10), "ubx": np.full(N * nbx, 1e10),
            "x0": np.zeros(nx), "x": np.zeros((N + 1) * nx), "u": np.zeros(N * nu), "s": np.zeros(N * ns),
        }
        mrow = nh + 2 * nu + 2 * nbx
        self.bufs["lam"] = np.zeros((N + 1) * mrow)
        self.bufs["t"] = np.zeros((N + 1) * mrow)
        self.bufs["info"] = np.zeros(8)
        self._lib = RiccatiLibrary(RiccatiDims(nx, nu, ns, nh, nbx))
        self.bufs["work"] = np.zeros(self._lib.work_size(N))
        self._solve_c = self._lib.bind(N, self.settings, {**self.bufs, "sidx": self.sidx, "idxbx": self.idxbx})
        self._store(P, A, q, l, u)

    def solve(self, z0: np.ndarray | None = None, y0: np.ndarray | None = None) -> QPResult:
        t0 = time.perf_counter()
        b = self.bufs
        Ax, Px, lo, hi = self._Ax, self._Px, self._l, self._u
        try:
            for key in ("A", "B", "C", "D"):
                src, tgt = self._maps[key]
                b[key][tgt] = Ax[src]
            b["Q"][:] = 0.0
            b["Q"][self._q_tgt1] = Px[self._q_pos]
            b["Q"][self._q_tgt2] = Px[self._q_pos]
            b["R"][self._r_tgt] = Px[self._r_pos]
            b["Z"][self._z_tgt] = Px[self._z_pos]
            b["q"][:] = self._q[self._qx_idx]
            b["r"][:] = self._q[self._qu_idx]
            b["z"][:] = self._q[self._qs_idx]
            b["b"][self._dyn_tgt] = -lo[self._dyn_rows]
            b["d"][:] = hi[self._h_rows]
            cu = Ax[self._u_pos]
            b["lbu"][self._u_tgt] = lo[self._u_rows] / cu
            b["ubu"][self._u_tgt] = hi[self._u_rows] / cu
            cx = Ax[self._x_pos]
            b["lbx"][self._x_tgt] = lo[self._x_rows] / cx
            b["ubx"][self._x_tgt] = hi[self._x_rows] / cx
            b["x0"][self._i_tgt] = lo[self._i_rows] / Ax[self._i_pos]
            for key in ("lbu", "lbx"):
                np.maximum(b[key], -1e10, out=b[key])
            for key in ("ubu", "ubx"):
                np.minimum(b[key], 1e10, out=b[key])
            self._solve_c()
        except Exception as exc:
            return QPResult(QPStatus.ERROR, np.full(self.n, np.nan), np.full(self.m, np.nan),
                            solve_time=time.perf_counter() - t0, message=f"{type(exc).__name__}: {exc}")
        info = b["info"]
        code = RiccatiStatus(int(info[0]))
        status = QP_STATUS[code]
        z = np.empty(self.n)
        z[self._qx_idx] = b["x"]
        z[self._qu_idx] = b["u"]
        z[self._qs_idx] = b["s"]
        if status.usable and not np.all(np.isfinite(z)):
            status = QPStatus.NON_FINITE
        return QPResult(status, z, np.zeros(self.m), int(info[1]), float(info[3]), time.perf_counter() - t0,
                        f"riccati {code.name.lower()}, mu {info[2]:.2e}")
