"""A Riccati-recursion interior-point QP backend written for this OCP's structure (C, compiled once).

It reads the stage-structured QP (:class:`~controllers.qp_structure.StageQP`) in place: dynamics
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

from uav_perception_env.errors import ConfigError

from .codegen import cache_dir, compiler_available
from .qp import QPResult, QPStatus
from .qp_structure import StageQP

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


class RiccatiBackend:
    """Structure-exploiting interior point on a :class:`~controllers.qp_structure.StageQP` (needs gcc).

    ``setup(qp)`` binds the solver to the stage QP's arrays once; ``solve()`` then reads them in
    place (no copy, no regrouping). The solver returns no duals (it cold-starts every QP).
    """

    name = "riccati"
    input_form = "stage"
    returns_duals = False

    def __init__(self, settings: RiccatiSettings | None = None) -> None:
        if not compiler_available():
            raise ConfigError("qp_backend='riccati' needs gcc to compile its solver; use 'piqp' instead")
        self.settings = settings if settings is not None else RiccatiSettings()
        self.qp: StageQP | None = None

    def setup(self, qp: StageQP) -> None:
        """Compile (cached) for these dimensions and bind to ``qp``'s arrays."""
        N, nx, nu, ns, ng, nbx = qp.N, qp.nx, qp.nu, qp.ns, qp.ng, qp.nbx
        self.qp = qp
        mrow = ng + 2 * nu + 2 * nbx
        self.x, self.u, self.s = np.zeros((N + 1) * nx), np.zeros(N * nu), np.zeros(N * ns)
        self.solution = np.zeros(self.x.size + self.u.size + self.s.size)
        self._lam, self._t = np.zeros((N + 1) * mrow), np.zeros((N + 1) * mrow)
        self._info = np.zeros(8)
        self._lib = ctypes.CDLL(str(_library({"NX": nx, "NU": nu, "NS": ns, "NG": ng, "NBX": nbx})))
        self._lib.riccati_ipm_work_size.restype = ctypes.c_int
        self._work = np.zeros(self._lib.riccati_ipm_work_size(N))
        self._fun = self._lib.riccati_ipm
        self._fun.restype = ctypes.c_int
        st = self.settings
        self._args = _Args(N, st.max_iter, st.tol, st.mu0, st.step_tol)
        # C-ordered (N, ...) views of one buffer: their data pointers are the flat row-major arrays
        self._call = (ctypes.byref(self._args), _ptr(qp.A), _ptr(qp.B), _ptr(qp.b), _ptr(qp.Q), _ptr(qp.q),
                      _ptr(qp.R), _ptr(qp.r), _ptr(qp.Z), _ptr(qp.z), _ptr(qp.C), _ptr(qp.D),
                      _ptr(qp.sidx, ctypes.c_int), _ptr(qp.d), _ptr(qp.lbu), _ptr(qp.ubu),
                      _ptr(qp.idxbx, ctypes.c_int), _ptr(qp.lbx), _ptr(qp.ubx), _ptr(qp.x0), _ptr(self.x),
                      _ptr(self.u), _ptr(self.s), _ptr(self._lam), _ptr(self._t), _ptr(self._work),
                      _ptr(self._info))

    def solve(self) -> QPResult:
        """Solve the bound QP; ``z`` is (x_0..x_N, u_0..u_{N-1}, s_0..s_{N-1}) stacked, scaled."""
        t0 = time.perf_counter()
        code = int(self._fun(*self._call))
        info = self._info
        status = {0: QPStatus.SOLVED, 1: QPStatus.MAX_ITERATIONS}.get(code, QPStatus.NON_FINITE)
        z = self.solution
        nxs, nus = self.x.size, self.u.size
        z[:nxs] = self.x
        z[nxs:nxs + nus] = self.u
        z[nxs + nus:] = self.s
        if status.usable and not np.isfinite(np.add.reduce(z)):
            status = QPStatus.NON_FINITE
        return QPResult(status, z.copy(), np.zeros(0), int(info[1]), float(info[3]), time.perf_counter() - t0,
                        f"riccati status {code}, mu {info[2]:.2e}")
