"""A Riccati-recursion interior-point QP backend written for this OCP's structure (C, compiled once).

The QP of :class:`~controllers.qp_structure.SparseQP` is regrouped by stage: dynamics
(A_k, B_k, b_k), cost blocks (Q_k, R_k diagonal, slack weights), stage constraints
C_k x + D_k u - s <= d with one slack per row (eq. 4.15, 4.20) and the boxes. The slacks are
eliminated inside each stage, so the recursion runs over (x, u) with n_u = K; the QP bound
s >= 0 is dropped because with the cost w s^2 an optimal slack is never negative.
Mehrotra predictor-corrector, a bounded number of iterations, no allocation per call.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform as host
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from uav_perception_env.errors import ConfigError

from .codegen import cache_dir, compiler_available
from .qp import QPResult, QPStatus, RowStructure, StoredQPData

SOURCE = Path(__file__).with_name("riccati_ipm.c")
FLAGS = ("-O3", "-march=native", "-fno-math-errno")


class _Args(ctypes.Structure):
    _fields_ = [("N", ctypes.c_int), ("max_iter", ctypes.c_int), ("tol", ctypes.c_double),
                ("mu0", ctypes.c_double), ("step_tol", ctypes.c_double)]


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


def _library(dims: dict[str, int]) -> Path:
    cpu = host.machine() + host.processor() + (Path("/proc/cpuinfo").read_text()[:2000] if Path(
        "/proc/cpuinfo").exists() else "")
    key = SOURCE.read_text() + repr(sorted(dims.items())) + repr(FLAGS) + cpu
    digest = hashlib.sha256(key.encode()).hexdigest()[:20]
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    lib = folder / f"riccati_ipm_{digest}.so"
    if not lib.exists():
        defines = [f"-D{k}={v}" for k, v in dims.items()]
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / lib.name
            subprocess.run(["gcc", "-shared", "-fPIC", *FLAGS, *defines, "-o", str(out), str(SOURCE), "-lm"],
                           check=True, capture_output=True)
            staged = str(lib) + f".{os.getpid()}"
            shutil.move(str(out), staged)
            os.replace(staged, lib)
    return lib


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
        dims = {"NX": nx, "NU": nu, "NS": ns, "NG": nh, "NBX": nbx}
        self._lib = ctypes.CDLL(str(_library(dims)))
        self._lib.riccati_ipm_work_size.restype = ctypes.c_int
        self.bufs["work"] = np.zeros(self._lib.riccati_ipm_work_size(N))
        self._fun = self._lib.riccati_ipm
        self._fun.restype = ctypes.c_int
        st = self.settings
        self._args = _Args(N, st.max_iter, st.tol, st.mu0, st.step_tol)
        b = self.bufs
        self._call = (ctypes.byref(self._args), _ptr(b["A"]), _ptr(b["B"]), _ptr(b["b"]), _ptr(b["Q"]), _ptr(b["q"]),
                      _ptr(b["R"]), _ptr(b["r"]), _ptr(b["Z"]), _ptr(b["z"]), _ptr(b["C"]), _ptr(b["D"]),
                      _ptr(self.sidx, ctypes.c_int), _ptr(b["d"]), _ptr(b["lbu"]), _ptr(b["ubu"]),
                      _ptr(self.idxbx, ctypes.c_int), _ptr(b["lbx"]), _ptr(b["ubx"]), _ptr(b["x0"]), _ptr(b["x"]),
                      _ptr(b["u"]), _ptr(b["s"]), _ptr(b["lam"]), _ptr(b["t"]), _ptr(b["work"]), _ptr(b["info"]))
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
            self._fun(*self._call)
        except Exception as exc:
            return QPResult(QPStatus.ERROR, np.full(self.n, np.nan), np.full(self.m, np.nan),
                            solve_time=time.perf_counter() - t0, message=f"{type(exc).__name__}: {exc}")
        info = b["info"]
        code = int(info[0])
        status = {0: QPStatus.SOLVED, 1: QPStatus.MAX_ITERATIONS}.get(code, QPStatus.NON_FINITE)
        z = np.empty(self.n)
        z[self._qx_idx] = b["x"]
        z[self._qu_idx] = b["u"]
        z[self._qs_idx] = b["s"]
        if status.usable and not np.all(np.isfinite(z)):
            status = QPStatus.NON_FINITE
        return QPResult(status, z, np.zeros(self.m), int(info[1]), float(info[3]), time.perf_counter() - t0,
                        f"riccati status {code}, mu {info[2]:.2e}")
