"""A Riccati-recursion interior-point QP backend written for this OCP's structure (C, compiled once).

It reads the stage-structured QP (:class:`~controllers.qp_structure.StageQP`) in place: dynamics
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
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uav_perception_env.errors import ConfigError

from .build import cache_key, compile_shared, compiler_available, cpu_identity, shared_library
from .qp import QPResult, QPStatus
from .qp_structure import StageQP

SOURCE = Path(__file__).with_name("riccati_ipm.c")
# the source this module's bindings (_Args, RiccatiStatus) were written for, read once at import: a checkout
# changed on disk later (a merge, an edit) must not give a running process a library of another layout
SOURCE_TEXT = SOURCE.read_text()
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
                ("work_len", ctypes.c_longlong), ("dual_floor", ctypes.c_double), ("warm", ctypes.c_int),
                ("warm_mu_min", ctypes.c_double), ("warm_mu_max", ctypes.c_double),
                ("warm_alpha_min", ctypes.c_double)]


class WarmStart(enum.IntEnum):
    """What the next call starts from (``ipm_args.warm``): cold, or the pairs the previous call left, as they are
    (an SQP iteration on the same guess) or shifted one stage (the RTI's shifted guess)."""

    COLD = 0
    SAME = 1
    SHIFTED = 2


# the members as module constants: the per-step transitions read these (an Enum member's class attribute lookup is
# ~7x a global's, docs/nmpc.md "Batch speed, ninth round")
_COLD, _SAME, _SHIFTED = WarmStart.COLD, WarmStart.SAME, WarmStart.SHIFTED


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
        nxp, nzp = _padded(self.nx), _padded(self.nx + self.nu)
        if self.nx * nxp + self.nx * self.nu + self.nu * self.nu + self.nu * nxp + 4 * nzp > STACK_LIMIT:
            raise ConfigError(f"RiccatiDims: nx*nxp + nx*nu + nu^2 + nu*nxp + 4*nzp (nxp, nzp: nx and nx + nu "
                              f"rounded up to a multiple of 4) must be <= {STACK_LIMIT} (the solver's stack arrays; "
                              f"got nx={self.nx}, nu={self.nu})")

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


def _padded(n: int) -> int:
    """n rounded up to a multiple of 4 (the C solver's padded row length, NXP and NZP)."""
    return (n + 3) // 4 * 4


_ARG_ORDER = ("A", "B", "b", "Q", "q", "R", "r", "Z", "z", "C", "D", "sidx", "d", "lbu", "ubu", "idxbx", "lbx",
              "ubx", "x0", "x", "u", "s", "lam", "t", "work", "info")


def _library_args(dims: RiccatiDims, flags: tuple[str, ...]) -> tuple:
    defines = [f"-D{k.upper()}={getattr(dims, k)}" for k in ("nx", "nu", "ns", "ng", "nbx")]

    def write_source(tmp: Path) -> Path:
        path = tmp / SOURCE.name
        path.write_text(SOURCE_TEXT)
        return path

    key = cache_key(SOURCE_TEXT, repr(defines), repr(flags), cpu_identity())
    return "riccati_ipm", key, write_source, [*flags, *defines]


def riccati_library(dims: RiccatiDims, flags: tuple[str, ...] = FLAGS) -> Path:
    """The solver compiled for ``dims`` (cached; the key is the source as imported, flags, dims and CPU identity)."""
    return compile_shared(*_library_args(dims, flags))


class RiccatiLibrary:
    """The loaded solver for one set of dimensions; :meth:`bind` checks buffers against N."""

    def __init__(self, dims: RiccatiDims, flags: tuple[str, ...] = FLAGS) -> None:
        self.dims = dims
        self._lib = shared_library(*_library_args(dims, flags))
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
                     dims.ns, dims.ng, dims.nbx, want["work"], settings.dual_floor, int(WarmStart.COLD),
                     settings.warm_mu_min, settings.warm_mu_max, settings.warm_alpha_min)
        ptrs = [_ptr(buffers[k], ctypes.c_int if k in ("sidx", "idxbx") else ctypes.c_double) for k in _ARG_ORDER]
        call = functools.partial(self._fun, ctypes.byref(args), *ptrs)
        call.keep = (args, buffers)  # type: ignore[attr-defined]
        call.ipm_args = args  # type: ignore[attr-defined]  # its ``warm`` field is set per call (WarmStart)
        return call


@dataclass(frozen=True)
class RiccatiSettings:
    """Tolerances, iteration cap and interior-point start of the solver.

    Converged when the mean complementarity lam t and the inequality residual are below ``tol`` and the
    last step's largest entry (scaled variables) is below ``step_tol``. The start: inequality slacks
    t = max(h - g(z_0), ``mu0``), multipliers lam = max(``mu0`` / t, ``dual_floor``): the rows within
    1 of their bound start on the central path (lam t = mu0), the others at lam = ``dual_floor``
    (a floor of 0 centres every row, but then a row far from its bound that becomes active needs many
    iterations to grow its multiplier). :meth:`fast` (the default start scaled by mu0 = 0.1, and a
    looser step test) cuts the bench episode's iterations from 5.2 to 3.3 per QP; the defaults stay
    the settings every committed result was measured with (docs/nmpc.md, "Speed, fifth round").

    ``warm_start`` (opt-in; docs/nmpc.md, "Speed, seventh round"): each QP after a solved one starts from that
    QP's inequality pairs (lam, t), shifted one stage when the RTI shifted its guess, row by row: with h - g the
    row's slack at the start, lam = max(lam_prev, mu_w / max(h - g, mu_w)), t = max(h - g, mu_w / lam), so a row
    active before keeps its multiplier and starts near its bound, an inactive one starts centred; mu_w is the mean
    of lam_prev |h - g| clipped to [``warm_mu_min``, ``warm_mu_max``]. Rows without a usable stored pair start cold
    at mu0 = mu_w. A first step shorter than ``warm_alpha_min`` (the stored pairs block it) restarts the QP cold.
    """

    tol: float = 1e-6
    step_tol: float = 1e-4
    max_iter: int = 30
    mu0: float = 1.0
    dual_floor: float = 1.0
    warm_start: bool = False
    warm_mu_min: float = 1e-2
    warm_mu_max: float = 0.1
    warm_alpha_min: float = 0.1

    def __post_init__(self) -> None:
        for name in ("tol", "step_tol", "mu0"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"RiccatiSettings.{name} must be finite and > 0 (got {v!r})")
        if not (np.isfinite(self.dual_floor) and self.dual_floor >= 0):
            raise ConfigError(f"RiccatiSettings.dual_floor must be finite and >= 0 (got {self.dual_floor!r})")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ConfigError(f"RiccatiSettings.max_iter must be an integer >= 1 (got {self.max_iter!r})")
        if not isinstance(self.warm_start, bool):
            raise ConfigError(f"RiccatiSettings.warm_start must be a bool (got {self.warm_start!r})")
        if not (np.isfinite(self.warm_mu_max) and 0 < self.warm_mu_min <= self.warm_mu_max):
            raise ConfigError(f"RiccatiSettings.warm_mu_min and warm_mu_max must satisfy 0 < warm_mu_min <= "
                              f"warm_mu_max < inf (got {self.warm_mu_min!r}, {self.warm_mu_max!r})")
        if not (0 <= self.warm_alpha_min <= 1):
            raise ConfigError(f"RiccatiSettings.warm_alpha_min must lie in [0, 1] (got {self.warm_alpha_min!r})")

    @classmethod
    def fast(cls) -> RiccatiSettings:
        """A start at mu0 = 0.1 with every lam >= 0.1 and a last step below 1e-2: about 1.8 fewer
        iterations per QP than the defaults, the solution within about 2.5e-3 of theirs (scaled variables),
        the closed-loop actions within 7e-5 on the speed bench's episode. Opt-in:
        ``RTIOptions(riccati=RiccatiSettings.fast())``."""
        return cls(step_tol=1e-2, mu0=0.1, dual_floor=0.1)


# the solver's return code -> (QPStatus, the name in the message)
_STATUS_NAMES = {int(c): (QP_STATUS[c], c.name.lower()) for c in RiccatiStatus}


def _ptr(a: np.ndarray, ctype=ctypes.c_double):
    return a.ctypes.data_as(ctypes.POINTER(ctype))


class RiccatiBackend:
    """Structure-exploiting interior point on a :class:`~controllers.qp_structure.StageQP` (needs gcc).

    ``setup(qp)`` binds the solver to the stage QP's arrays once; ``solve()`` then reads them in
    place (no copy, no regrouping). The solver returns no duals to the caller; with
    ``RiccatiSettings.warm_start`` it starts each QP from the inequality pairs of the previous solved one,
    shifted one stage after :meth:`note_shift` (the RTI's shift), cold after :meth:`reset_warm` or a QP
    that did not solve.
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
        """Compile (cached) for these dimensions and bind to ``qp``'s arrays (each checked once)."""
        N, nx, nu, ns, ng, nbx = qp.N, qp.nx, qp.nu, qp.ns, qp.ng, qp.nbx
        self.qp = qp
        dims = RiccatiDims(nx, nu, ns, ng, nbx)
        self.x, self.u, self.s = np.zeros((N + 1) * nx), np.zeros(N * nu), np.zeros(N * ns)
        self._parts = (self.x, self.u, self.s)
        self._no_duals = np.zeros(0)
        self._no_duals.flags.writeable = False
        self._lam, self._t = np.zeros((N + 1) * dims.mrow), np.zeros((N + 1) * dims.mrow)
        self._info = np.zeros(8)
        self._lib = RiccatiLibrary(dims)
        self._work = np.zeros(self._lib.work_size(N))
        # C-ordered (N, ...) views of one buffer: their data pointers are the flat row-major arrays
        buffers = {"A": qp.A, "B": qp.B, "b": qp.b, "Q": qp.Q, "q": qp.q, "R": qp.R, "r": qp.r, "Z": qp.Z,
                   "z": qp.z, "C": qp.C, "D": qp.D, "sidx": qp.sidx, "d": qp.d, "lbu": qp.lbu, "ubu": qp.ubu,
                   "idxbx": qp.idxbx, "lbx": qp.lbx, "ubx": qp.ubx, "x0": qp.x0, "x": self.x, "u": self.u,
                   "s": self.s, "lam": self._lam, "t": self._t, "work": self._work, "info": self._info}
        self._solve_c = self._lib.bind(N, self.settings, buffers)
        self._args = self._solve_c.ipm_args
        self._warm = WarmStart.COLD

    def note_shift(self) -> None:
        """The guess was shifted one stage: the next QP starts from the stored pairs shifted alike (a second
        shift without a QP between: cold)."""
        self._warm = _SHIFTED if self._warm is _SAME else _COLD

    def reset_warm(self) -> None:
        """The next QP starts cold (a new guess)."""
        self._warm = WarmStart.COLD

    def _call(self) -> int:
        self.arm()
        return self.settle(int(self._solve_c()))

    def arm(self) -> None:
        """Before a call of the bound solver (here or from C, :attr:`c_entry`): the warm start it uses."""
        self._args.warm = self._warm

    def settle(self, code: int) -> int:
        """After a call that returned ``code``: the next call's warm start. Returns ``code``."""
        self._warm = _SAME if code == 0 and self.settings.warm_start else _COLD
        return code

    @property
    def c_entry(self) -> tuple[Any, Any, tuple, np.ndarray]:
        """The bound call for a caller in C (:meth:`controllers.glue.StepGlue.bind_step`): the solver's ctypes
        function, its settings structure, its 26 buffer pointers and the ``info`` buffer (what :meth:`report` reads)."""
        call = self._solve_c
        return call.func, call.ipm_args, call.args[1:], self._info

    def report(self, code: int, mu_text: str | None = None) -> tuple[QPStatus, int, float, str]:
        """(status, iterations, inequality residual, message) of the call that returned ``code``; ``mu_text``: the
        final mu as ``f"{mu:.2e}"`` writes it, formatted by the caller (:meth:`controllers.glue.StepGlue.step`)."""
        _, iterations, mu, residual = self._info[:4].tolist()
        status, name = _STATUS_NAMES[code]
        return status, int(iterations), residual, f"riccati {name}, mu {f'{mu:.2e}' if mu_text is None else mu_text}"

    @property
    def solution_parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The solver's output buffers x ((N+1) n_x), u (N n_u), s (N n_s), scaled, overwritten by each solve."""
        return self._parts

    def solve_in_place(self) -> tuple[QPStatus, int, float, str]:
        """Solve the bound QP and leave the solution in :attr:`solution_parts`: (status, iterations, inequality
        residual, message) as :meth:`solve` reports them, less its check that the solution is finite (the
        caller's, e.g. :meth:`controllers.glue.StepGlue.apply`), without stacking z."""
        return self.report(self._call())

    def solve(self) -> QPResult:
        """Solve the bound QP; ``z`` is (x_0..x_N, u_0..u_{N-1}, s_0..s_{N-1}) stacked, scaled."""
        t0 = time.perf_counter()
        code = RiccatiStatus(self._call())
        info = self._info
        status = QP_STATUS[code]
        z = np.concatenate(self._parts)
        if status.usable and not np.isfinite(np.add.reduce(z)):
            status = QPStatus.NON_FINITE
        return QPResult(status, z, self._no_duals, int(info[1]), float(info[3]), time.perf_counter() - t0,
                        f"riccati {code.name.lower()}, mu {info[2]:.2e}")
