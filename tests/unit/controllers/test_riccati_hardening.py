"""The C Riccati QP solver refuses bad input with a status, never reads outside its buffers.

Normal build (ctypes): each :class:`RiccatiStatus` for the QP that triggers it, zero slack
weights, argument checks. Sanitizer build (``-fsanitize=address,undefined``, a standalone driver,
since CasADi's libraries cannot be loaded under ASan): fuzzed QPs of random N and sizes with
NaN/inf data, infeasible and degenerate QPs.
"""

from __future__ import annotations

import ctypes
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from controllers.build import compiler_available
from controllers.qp import QPStatus
from controllers.riccati import (
    QP_STATUS,
    SANITIZE_FLAGS,
    SOURCE,
    RiccatiDims,
    RiccatiLibrary,
    RiccatiSettings,
    RiccatiStatus,
    WarmStart,
    _Args,
)
from uav_perception_env.errors import ConfigError

pytestmark = pytest.mark.skipif(not compiler_available(), reason="the Riccati solver needs gcc")

DRIVER = Path(__file__).with_name("riccati_fuzz_driver.c")
DIMS = RiccatiDims(nx=4, nu=2, ns=2, ng=3, nbx=2)
DATA_KEYS = ("A", "B", "b", "Q", "q", "R", "r", "Z", "z", "C", "D", "d", "lbu", "ubu", "lbx", "ubx", "x0")
BOUND_KEYS = ("d", "lbu", "ubu", "lbx", "ubx")


def random_qp(rng: np.random.Generator, dims: RiccatiDims, N: int) -> dict[str, np.ndarray]:
    """A feasible, strictly convex QP: stable dynamics, soft general rows, wide boxes."""
    nx, nu, ns, ng, nbx = dims.nx, dims.nu, dims.ns, dims.ng, dims.nbx
    A = 0.9 * np.eye(nx) + 0.1 * rng.standard_normal((N, nx, nx)) / np.sqrt(nx)
    M = rng.standard_normal((N + 1, nx, nx))
    Q = M @ M.transpose(0, 2, 1) / nx + 0.1 * np.eye(nx)
    qp = {
        "A": A, "B": 0.5 * rng.standard_normal((N, nx, nu)), "b": 0.1 * rng.standard_normal((N, nx)),
        "Q": Q, "q": rng.standard_normal((N + 1, nx)), "R": rng.uniform(0.5, 2.0, (N, nu)),
        "r": rng.standard_normal((N, nu)), "Z": rng.uniform(1.0, 100.0, (N, ns)), "z": np.zeros((N, ns)),
        "C": rng.standard_normal((N, ng, nx)), "D": rng.standard_normal((N, ng, nu)),
        "d": rng.uniform(0.0, 1.0, (N, ng)), "lbu": np.full((N, nu), -3.0), "ubu": np.full((N, nu), 3.0),
        "lbx": np.full((N, nbx), -20.0), "ubx": np.full((N, nbx), 20.0), "x0": 0.3 * rng.standard_normal(nx),
    }
    qp = {k: np.ascontiguousarray(v, dtype=np.float64).ravel() for k, v in qp.items()}
    qp["sidx"] = (np.arange(ng) % ns if ns else np.full(ng, -1)).astype(np.int32)
    if ns == 0:
        qp["d"][:] = 1e10  # hard rows absent: feasible by construction
    qp["idxbx"] = rng.choice(nx, nbx, replace=False).astype(np.int32)
    return qp


class Solver:
    """The normal build for DIMS, called on a dict of QP data."""

    def __init__(self, dims: RiccatiDims = DIMS) -> None:
        self.dims = dims
        self.lib = RiccatiLibrary(dims)

    def solve(self, qp: dict[str, np.ndarray], N: int, settings: RiccatiSettings | None = None):
        settings = settings or RiccatiSettings(tol=1e-9, step_tol=1e-8, max_iter=60)
        sizes = self.dims.buffer_sizes(N)
        bufs = {k: np.zeros(sizes[k]) for k in ("x", "u", "s", "lam", "t", "info")}
        bufs.update({k: qp[k] for k in (*DATA_KEYS, "sidx", "idxbx")}, work=np.zeros(self.lib.work_size(N)))
        code = self.lib.bind(N, settings, bufs)()
        assert code == int(bufs["info"][0])
        return RiccatiStatus(code), bufs


@pytest.fixture(scope="module")
def solver() -> Solver:
    return Solver()


def _check_feasible(qp, bufs, N, dims, tol=1e-6):
    nx, nu, ns, ng, nbx = dims.nx, dims.nu, dims.ns, dims.ng, dims.nbx
    x, u, s = bufs["x"].reshape(N + 1, nx), bufs["u"].reshape(N, nu), bufs["s"].reshape(N, ns)
    A, B, b = qp["A"].reshape(N, nx, nx), qp["B"].reshape(N, nx, nu), qp["b"].reshape(N, nx)
    np.testing.assert_allclose(x[0], qp["x0"])
    np.testing.assert_allclose(x[1:], np.einsum("kij,kj->ki", A, x[:-1]) + np.einsum("kij,kj->ki", B, u) + b,
                               atol=1e-9)
    g = np.einsum("kij,kj->ki", qp["C"].reshape(N, ng, nx), x[:-1]) + np.einsum(
        "kij,kj->ki", qp["D"].reshape(N, ng, nu), u)
    soft = qp["sidx"] >= 0
    g[:, soft] -= s[:, qp["sidx"][soft]]
    d = qp["d"].reshape(N, ng)
    assert np.all(g[d < 1e9] <= d[d < 1e9] + tol)
    assert np.all(u >= qp["lbu"].reshape(N, nu) - tol) and np.all(u <= qp["ubu"].reshape(N, nu) + tol)
    xb = x[1:, qp["idxbx"]]
    assert np.all(xb >= qp["lbx"].reshape(N, nbx) - tol) and np.all(xb <= qp["ubx"].reshape(N, nbx) + tol)


@pytest.mark.parametrize("N", [1, 2, 50, 51, 200])
def test_any_horizon_solves_and_satisfies_the_constraints(solver, N):
    qp = random_qp(np.random.default_rng(N), DIMS, N)
    status, bufs = solver.solve(qp, N)
    assert status is RiccatiStatus.SOLVED
    _check_feasible(qp, bufs, N, DIMS)


def test_every_status_maps_to_a_qp_status_and_only_solutions_are_usable():
    assert set(QP_STATUS) == set(RiccatiStatus)
    usable = {c for c, s in QP_STATUS.items() if s.usable}
    assert usable == {RiccatiStatus.SOLVED, RiccatiStatus.MAX_ITERATIONS}
    assert QP_STATUS[RiccatiStatus.NON_FINITE_DATA] is QPStatus.NON_FINITE_DATA
    assert QP_STATUS[RiccatiStatus.FACTORIZATION] is QPStatus.FACTORIZATION_FAILED
    assert QP_STATUS[RiccatiStatus.INFEASIBLE] is QPStatus.PRIMAL_INFEASIBLE


@pytest.mark.parametrize("key", ["d", "lbu", "ubu", "lbx", "ubx", "A", "Q", "x0", "Z", "C"])
def test_nan_anywhere_is_refused(solver, key):
    qp = random_qp(np.random.default_rng(1), DIMS, 5)
    qp[key][qp[key].size // 2] = np.nan
    assert solver.solve(qp, 5)[0] is RiccatiStatus.NON_FINITE_DATA


@pytest.mark.parametrize("key", ["A", "B", "b", "Q", "q", "R", "r", "z", "D"])
def test_inf_outside_the_bounds_is_refused(solver, key):
    qp = random_qp(np.random.default_rng(2), DIMS, 5)
    qp[key][0] = np.inf
    assert solver.solve(qp, 5)[0] is RiccatiStatus.NON_FINITE_DATA


def test_an_infinite_bound_is_an_absent_bound(solver):
    N = 6
    qp = random_qp(np.random.default_rng(3), DIMS, N)
    ref_status, ref = solver.solve(dict(qp, ubu=np.full_like(qp["ubu"], 1e10), lbx=np.full_like(qp["lbx"], -1e10)), N)
    status, bufs = solver.solve(dict(qp, ubu=np.full_like(qp["ubu"], np.inf), lbx=np.full_like(qp["lbx"], -np.inf)), N)
    assert status is ref_status is RiccatiStatus.SOLVED
    np.testing.assert_allclose(bufs["u"], ref["u"], atol=1e-8)


def test_crossed_bounds_are_infeasible(solver):
    qp = random_qp(np.random.default_rng(4), DIMS, 5)
    qp["lbx"][3], qp["ubx"][3] = 1.0, 0.5
    status, bufs = solver.solve(qp, 5)
    assert status is RiccatiStatus.INFEASIBLE and bufs["info"][1] == 0


def test_contradicting_hard_rows_are_detected_as_infeasible(solver):
    """x_k[0] <= -1 and -x_k[0] <= -1 (hard rows): mu diverges; reported within the iteration cap."""
    N = 5
    qp = random_qp(np.random.default_rng(5), DIMS, N)
    C, D = qp["C"].reshape(N, DIMS.ng, DIMS.nx), qp["D"].reshape(N, DIMS.ng, DIMS.nu)
    C[:], D[:] = 0.0, 0.0
    C[:, 0, 0], C[:, 1, 0] = 1.0, -1.0
    qp["d"][:] = -1.0
    qp["sidx"][:] = -1
    status, bufs = solver.solve(qp, N, RiccatiSettings(max_iter=200))
    assert status is RiccatiStatus.INFEASIBLE
    assert bufs["info"][1] < 200 and bufs["info"][2] > 1e8


def test_zero_slack_weight_drops_its_rows(solver):
    """A slack with Z = z = 0 makes its rows free: the solution equals the QP without those rows.

    The reference QP (rows absent, weight 0) is the case that divided by zero before (1/hs, hs = 0)."""
    N = 8
    qp = random_qp(np.random.default_rng(6), DIMS, N)
    qp["d"][:] = -0.5  # the soft rows are active
    qp["Z"].reshape(N, DIMS.ns)[:, 1] = 0.0
    rows_of_1 = qp["sidx"] == 1
    status, bufs = solver.solve(qp, N)
    without = dict(qp, d=qp["d"].copy())
    without["d"].reshape(N, DIMS.ng)[:, rows_of_1] = 1e10
    ref_status, ref = solver.solve(without, N)
    assert status is ref_status is RiccatiStatus.SOLVED
    np.testing.assert_allclose(bufs["x"], ref["x"], atol=1e-7)
    np.testing.assert_allclose(bufs["u"], ref["u"], atol=1e-7)
    _check_feasible(qp, bufs, N, DIMS)  # the slack of weight 0 still covers its rows
    assert np.all(bufs["s"] >= 0) and np.all(np.isfinite(bufs["s"]))


def test_a_linear_cost_on_a_slack_without_weight_or_rows_is_unbounded(solver):
    N = 4
    qp = random_qp(np.random.default_rng(7), DIMS, N)
    qp["Z"][0], qp["z"][0] = 0.0, 1.0
    qp["d"].reshape(N, DIMS.ng)[0, qp["sidx"] == 0] = 1e10
    assert solver.solve(qp, N)[0] is RiccatiStatus.UNBOUNDED


def test_a_singular_control_hessian_is_a_factorization_failure(solver):
    """R = 0, B = 0, D = 0, no u bounds: u has no curvature at all."""
    N = 4
    qp = random_qp(np.random.default_rng(8), DIMS, N)
    for key in ("R", "B", "D"):
        qp[key][:] = 0.0
    qp["lbu"][:], qp["ubu"][:] = -np.inf, np.inf
    assert solver.solve(qp, N)[0] is RiccatiStatus.FACTORIZATION


@pytest.mark.parametrize("key", ["R", "Z"])
def test_negative_weights_are_non_convex(solver, key):
    qp = random_qp(np.random.default_rng(9), DIMS, 4)
    qp[key][1] = -1.0
    assert solver.solve(qp, 4)[0] is RiccatiStatus.NON_CONVEX


def test_iteration_cap(solver):
    qp = random_qp(np.random.default_rng(10), DIMS, 10)
    status, bufs = solver.solve(qp, 10, RiccatiSettings(max_iter=1))
    assert status is RiccatiStatus.MAX_ITERATIONS and bufs["info"][1] == 1


def test_overflowing_iterates_are_non_finite(solver):
    qp = random_qp(np.random.default_rng(11), DIMS, 10)
    qp["A"][:] = 1e200 * np.tile(np.eye(DIMS.nx).ravel(), 10)
    assert solver.solve(qp, 10)[0] is RiccatiStatus.NON_FINITE


def _raw_call(solver, n_buffers, **override):
    """The C entry point's status for hand-made arguments (bypassing the checks of ``bind``)."""
    return _raw_call_outputs(solver, n_buffers, **override)[0]


def _raw_call_outputs(solver, n_buffers, **override):
    """(status, output buffers x, u, s, lam, t, info) of the C entry point with hand-made arguments."""
    N = n_buffers
    qp = random_qp(np.random.default_rng(12), DIMS, N)
    sizes = DIMS.buffer_sizes(N)
    out = {k: np.zeros(sizes[k]) for k in ("x", "u", "s", "lam", "t", "info")}
    work = np.zeros(solver.lib.work_size(N))
    fields = dict(N=N, max_iter=30, tol=1e-6, mu0=1.0, step_tol=1e-4, nx=DIMS.nx, nu=DIMS.nu, ns=DIMS.ns,
                  ng=DIMS.ng, nbx=DIMS.nbx, work_len=work.size, dual_floor=1.0)
    fields.update(override)
    args = _Args(**fields)

    def p(a):
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_int if a.dtype == np.int32 else ctypes.c_double))

    keys = ("A", "B", "b", "Q", "q", "R", "r", "Z", "z", "C", "D", "sidx", "d", "lbu", "ubu", "idxbx", "lbx", "ubx",
            "x0")
    code = solver.lib._fun(ctypes.byref(args), *[p(qp[k]) for k in keys],
                           *[p(out[k]) for k in ("x", "u", "s", "lam", "t")], p(work), p(out["info"]))
    return RiccatiStatus(code), out


@pytest.mark.parametrize("override", [{"N": 6}, {"N": 0}, {"N": -3}, {"nx": 5}, {"ns": 0}, {"nbx": 3},
                                      {"max_iter": -1}, {"tol": 0.0}, {"mu0": float("nan")},
                                      {"dual_floor": -0.5}, {"dual_floor": float("inf")}])
def test_the_c_entry_point_refuses_arguments_that_do_not_match(solver, override):
    """N = 6 with buffers (and work) for N = 5 is refused before any buffer is touched."""
    if override.get("N") == 6:
        override["work_len"] = solver.lib.work_size(5)
    assert _raw_call(solver, 5, **override) is RiccatiStatus.INVALID_ARGS


def test_out_of_range_indices_are_refused_by_the_c_entry_point(solver):
    lib, N = solver.lib, 3
    qp = random_qp(np.random.default_rng(13), DIMS, N)
    for key, bad in (("sidx", DIMS.ns), ("sidx", -2), ("idxbx", DIMS.nx), ("idxbx", -1)):
        arr = qp[key].copy()
        arr[0] = bad
        with pytest.raises(ConfigError, match=key):
            Solver.solve(solver, dict(qp, **{key: arr}), N)
    assert lib.dims == DIMS


def test_bind_refuses_buffers_of_another_horizon_and_bad_horizons(solver):
    N = 5
    qp = random_qp(np.random.default_rng(14), DIMS, N)
    sizes = DIMS.buffer_sizes(N + 1)
    bufs = {k: np.zeros(sizes[k]) for k in ("x", "u", "s", "lam", "t", "info")}
    bufs.update({k: qp[k] for k in (*DATA_KEYS, "sidx", "idxbx")}, work=np.zeros(solver.lib.work_size(N + 1)))
    with pytest.raises(ConfigError, match="buffer 'A' must be C-contiguous float64 of size 96 for N = 6"):
        solver.lib.bind(N + 1, RiccatiSettings(), bufs)
    for bad in (0, -1, 2**31, 1.5):
        with pytest.raises(ConfigError, match="horizon N"):
            solver.lib.work_size(bad)
    with pytest.raises(ConfigError, match="too long"):
        solver.lib.work_size(2**31 - 1)


@pytest.mark.parametrize("dims", [dict(nx=0, nu=1, ns=0, ng=0, nbx=0), dict(nx=2, nu=0, ns=0, ng=0, nbx=0),
                                  dict(nx=2, nu=1, ns=-1, ng=0, nbx=0), dict(nx=2, nu=1, ns=0, ng=0, nbx=3),
                                  dict(nx=300, nu=10, ns=0, ng=0, nbx=0)])
def test_dimensions_out_of_range_are_refused(dims):
    with pytest.raises(ConfigError, match="RiccatiDims"):
        RiccatiDims(**dims)


# ---- sanitizer build on fuzzed QPs -------------------------------------------------------------------

FUZZ_DIMS = [RiccatiDims(1, 1, 0, 0, 0), RiccatiDims(2, 1, 0, 3, 0), RiccatiDims(3, 2, 1, 2, 1),
             RiccatiDims(6, 3, 3, 4, 6)]


def _record(dims: RiccatiDims, N: int, qp: dict, claimed: RiccatiDims | None = None, work_short: int = 0,
            max_iter: int = 40, mu0: float = 1.0, dual_floor: float = 1.0, warm: int = 0, spoil: bool = False,
            warm_mu: tuple[float, float] = (1e-3, 0.1), warm_alpha_min: float = 0.1) -> bytes:
    """One record of the driver (its header comment): warm 1/2 solves the QP cold, then warm from those pairs
    (``spoil``: some of them replaced by NaN, inf, 0, negative and huge values first)."""
    c = claimed or dims
    head = np.array([N, max_iter, c.nx, c.nu, c.ns, c.ng, c.nbx, work_short, warm, int(spoil)], dtype=np.int32)
    settings = np.array([1e-8, mu0, 1e-6, dual_floor, *warm_mu, warm_alpha_min])
    parts = [head.tobytes(), settings.tobytes(), qp["sidx"].tobytes(), qp["idxbx"].tobytes()]
    parts += [np.ascontiguousarray(qp[k], dtype=np.float64).tobytes() for k in DATA_KEYS]
    return b"".join(parts)


def _fuzz_cases(dims: RiccatiDims, rng: np.random.Generator):
    """(record, allowed statuses) pairs: random N and data, NaN/inf, infeasible, degenerate, bad arguments."""
    S = RiccatiStatus
    any_status = set(S) - {S.INVALID_ARGS}
    for _ in range(10):
        N = int(rng.integers(1, 70))
        qp = random_qp(rng, dims, N)
        kind = rng.choice(["feasible", "nan", "inf", "crossed", "hard", "degenerate", "zero_slack"])
        expect = {S.SOLVED, S.MAX_ITERATIONS}
        if kind == "nan":
            key = str(rng.choice(DATA_KEYS))
            if qp[key].size:
                qp[key][rng.integers(qp[key].size)] = np.nan
                expect = {S.NON_FINITE_DATA}
        elif kind == "inf":
            key = str(rng.choice([k for k in DATA_KEYS if k not in BOUND_KEYS]))
            if qp[key].size:
                qp[key][rng.integers(qp[key].size)] = -np.inf
                expect = {S.NON_FINITE_DATA}
        elif kind == "crossed":
            qp["lbu"][rng.integers(qp["lbu"].size)] = 4.0
            expect = {S.INFEASIBLE}
        elif kind == "hard" and dims.ng >= 2:
            qp["C"][:], qp["D"][:], qp["sidx"][:] = 0.0, 0.0, -1
            C = qp["C"].reshape(N, dims.ng, dims.nx)
            C[:, 0, 0], C[:, 1, 0] = 1.0, -1.0
            qp["d"][:] = -1.0
            expect = {S.INFEASIBLE, S.MAX_ITERATIONS}
        elif kind == "degenerate":
            for key in rng.choice(["Q", "R", "B", "Z", "D", "C", "A"], 3, replace=False):
                qp[str(key)][:] = 0.0
            if rng.random() < 0.5:
                qp["lbu"][:], qp["ubu"][:] = -np.inf, np.inf
            expect = any_status
        elif kind == "zero_slack":
            qp["Z"][:] = 0.0
            expect = any_status
        # the interior-point starts of fast() (mu0 = floor = 0.1), of the defaults and a fully centred one
        start = [{"mu0": 0.1, "dual_floor": 0.1}, {"mu0": 1.0, "dual_floor": 1.0},
                 {"mu0": 0.1, "dual_floor": 0.0}][int(rng.integers(3))]
        yield _record(dims, N, qp, **start), expect
        # the same QP warm-started from its own solution, as it is and shifted, with the pairs intact or spoilt
        warm = {"warm": int(rng.integers(1, 3)), "spoil": bool(rng.random() < 0.5),
                "warm_alpha_min": float(rng.choice([0.0, 0.1, 1.0]))}
        yield _record(dims, N, qp, **start, **warm), expect
    qp = random_qp(rng, dims, 4)
    wrong = RiccatiDims(dims.nx + 1, dims.nu, dims.ns, dims.ng, dims.nbx)
    for record in (_record(dims, 4, qp, claimed=wrong), _record(dims, 4, qp, work_short=1),
                   _record(dims, 4, qp, max_iter=-1), _record(dims, 4, qp, dual_floor=-1.0),
                   _record(dims, 4, qp, dual_floor=np.inf), _record(dims, 4, qp, warm=3),
                   _record(dims, 4, qp, warm=1, warm_mu=(0.0, 0.1)), _record(dims, 4, qp, warm=2, warm_mu=(0.2, 0.1)),
                   _record(dims, 4, qp, warm=2, warm_alpha_min=1.5)):
        yield record, {S.INVALID_ARGS}
    yield _record(dims, 0, random_qp(rng, dims, 1)), {S.INVALID_ARGS}


def _sanitizer_works(tmp: Path) -> str | None:
    """None where this gcc builds and runs an ASan/UBSan program, else the reason it cannot."""
    src = tmp / "probe.c"
    src.write_text("#include <stdlib.h>\nint main(void) { char *p = malloc(4); p[0] = 1; free(p); return 0; }\n")
    exe = tmp / "probe"
    build = subprocess.run(["gcc", *SANITIZE_FLAGS, "-o", str(exe), str(src)], capture_output=True, text=True)
    if build.returncode != 0:
        return f"gcc cannot build with {' '.join(SANITIZE_FLAGS)}: {build.stderr.strip()[:300]}"
    run = subprocess.run([str(exe)], capture_output=True, text=True)
    if run.returncode != 0:
        return f"a sanitizer build does not run here (libasan/libubsan unavailable?): {run.stderr.strip()[:300]}"
    return None


@pytest.mark.slow
def test_sanitizer_build_on_fuzzed_qps(tmp_path):
    reason = _sanitizer_works(tmp_path)
    if reason is not None:
        pytest.skip(reason)
    rng = np.random.default_rng(2024)
    builds = []
    for dims in FUZZ_DIMS:  # compiled in parallel
        exe = tmp_path / f"driver_{dims.nx}_{dims.nu}_{dims.ns}_{dims.ng}_{dims.nbx}"
        defines = [f"-D{k.upper()}={getattr(dims, k)}" for k in ("nx", "nu", "ns", "ng", "nbx")]
        cmd = ["gcc", *SANITIZE_FLAGS, *defines, f"-I{SOURCE.parent}", "-o", str(exe), str(DRIVER), "-lm"]
        builds.append((dims, exe, subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)))
    for dims, exe, proc in builds:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        cases = list(_fuzz_cases(dims, rng))
        run = subprocess.run([str(exe)], input=b"".join(r for r, _ in cases), capture_output=True,
                             env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:halt_on_error=1",
                                  "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}, timeout=120)
        stderr = run.stderr.decode(errors="replace")
        assert run.returncode == 0 and "Sanitizer" not in stderr and "runtime error" not in stderr, stderr[-3000:]
        lines = run.stdout.decode().split("\n")[:-1]
        assert len(lines) == len(cases)
        for line, (_, expect) in zip(lines, cases, strict=True):
            status, _, finite = (int(v) for v in line.split())
            assert RiccatiStatus(status) in expect, (dims, line)
            assert finite == 1, (dims, line)


@pytest.mark.slow
def test_the_backend_reports_a_nan_bound_of_the_ocp_qp_instead_of_dropping_its_row():
    """Through RiccatiBackend on the RTI's QP: a NaN bound or matrix entry is NON_FINITE_DATA, not solved."""
    from controllers.ocp import OCPOptions, PerceptionOCP
    from controllers.rti import RTIOptions, RTISolver
    from uav_perception_env.camera import Camera
    from uav_perception_env.presets import get_platform
    from uav_perception_env.state import hover_state

    platform = get_platform("quad_x")
    ocp = PerceptionOCP(platform, Camera(), OCPOptions(horizon=10, num_obstacles=1))
    ps = np.zeros((11, ocp.np))
    ps[:, ocp.params.target_position] = [2.0, 0.5, 0.0]
    ps[:, ocp.params.target_distance] = 1.5
    solver = RTISolver(ocp, RTIOptions(qp_backend="riccati"))
    solver.set_parameters(ps)
    x0 = hover_state(platform, np.zeros(3))
    solver.initialize(x0)
    assert solver.step(x0).status is QPStatus.SOLVED
    backend = solver.backend
    assert backend.solve().status is QPStatus.SOLVED
    qp = backend.qp  # the stage QP the backend reads in place
    good = qp.d[3].copy()
    qp.d[3, 0] = np.nan  # a stage-constraint row's bound (eq. 4.15)
    res = backend.solve()
    assert res.status is QPStatus.NON_FINITE_DATA and not res.status.usable and "non_finite_data" in res.message
    qp.d[3] = good
    a = qp.A[2, 0, 1]
    qp.A[2, 0, 1] = np.inf
    assert backend.solve().status is QPStatus.NON_FINITE_DATA
    qp.A[2, 0, 1] = a
    assert backend.solve().status is QPStatus.SOLVED


@pytest.mark.slow
def test_zero_slack_weights_in_the_ocp_give_the_piqp_solution():
    """NMPCWeights allow 0 on the obstacle and FoV slacks: the constraint is then off, and the
    Riccati SQP reaches PIQP's controls (PIQP keeps s >= 0 and needs no special case)."""
    from controllers.ocp import OCPOptions, PerceptionOCP
    from controllers.qp import PIQPSettings
    from controllers.rti import RTIOptions, RTISolver
    from controllers.weights import follower
    from uav_perception_env.camera import Camera
    from uav_perception_env.presets import get_platform
    from uav_perception_env.state import hover_state

    platform = get_platform("quad_x")
    weights = follower().with_changes(obstacle=0.0, fov_horizontal=0.0)
    ocp = PerceptionOCP(platform, Camera(), OCPOptions(horizon=10, num_obstacles=1, weights=weights))
    ps = np.zeros((11, ocp.np))
    ps[:, ocp.params.target_position] = [2.0, 0.5, 0.0]
    ps[:, ocp.params.obstacles] = [0.3, 0.6, 0.0]  # violated at the start: its slack would be active
    ps[:, ocp.params.target_distance] = 1.5
    ps[:, ocp.params.d_min] = 1.0
    x0 = hover_state(platform, np.zeros(3))
    options = {"riccati": RTIOptions(qp_backend="riccati", riccati=RiccatiSettings(tol=1e-10, step_tol=1e-9,
                                                                                   max_iter=60)),
               "piqp": RTIOptions(qp_backend="piqp", piqp=PIQPSettings(eps_abs=1e-10, eps_rel=1e-10, max_iter=100))}
    controls = {}
    for name, opts in options.items():
        sqp = RTISolver(ocp, opts)
        sqp.set_parameters(ps)
        sqp.initialize(x0)
        info = sqp.solve(x0, max_iterations=60, tolerance=1e-9)
        assert info.status is QPStatus.SOLVED, (name, info.message)
        assert np.all(np.isfinite(sqp.ws))
        controls[name] = sqp.ws[:, : ocp.nu].copy()
    np.testing.assert_allclose(controls["riccati"], controls["piqp"], rtol=1e-5, atol=1e-3)


@pytest.mark.parametrize("mu0, floor", [(0.1, 0.1), (0.1, 0.0), (1.0, 1.0), (0.5, 0.2)])
def test_the_interior_point_starts_at_lam_max_of_mu0_over_t_and_the_floor(solver, mu0, floor):
    """With no iteration the solver returns its start: t = max(h - g, mu0), lam = max(mu0 / t, dual_floor),
    so a floor of 0 puts every active pair on the central path (lam t = mu0)."""
    status, out = _raw_call_outputs(solver, 5, max_iter=0, mu0=mu0, dual_floor=floor)
    assert status is RiccatiStatus.MAX_ITERATIONS
    lam, t = out["lam"], out["t"]
    active = lam > 0
    assert active.sum() > 10
    assert np.all(t[active] >= mu0)
    np.testing.assert_allclose(lam[active], np.maximum(mu0 / t[active], floor), rtol=1e-15)
    if floor == 0.0:
        np.testing.assert_allclose(lam[active] * t[active], mu0, rtol=1e-15)


def test_the_default_and_the_fast_start_reach_the_same_solution(solver):
    """The defaults and :meth:`RiccatiSettings.fast` (start at mu0 = 0.1, last step below 1e-2)
    agree with a tightly converged solve to the accuracy their step tolerances allow."""
    for seed in range(5):
        qp = random_qp(np.random.default_rng(30 + seed), DIMS, 12)
        _, exact = solver.solve(qp, 12)
        for settings, tol in ((RiccatiSettings.fast(), 1e-2), (RiccatiSettings(), 1e-4)):
            status, bufs = solver.solve(qp, 12, settings)
            assert status is RiccatiStatus.SOLVED
            for key in ("x", "u", "s"):
                assert np.max(np.abs(bufs[key] - exact[key])) < tol, (seed, settings, key)


def test_settings_out_of_range_are_refused():
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="dual_floor"):
            RiccatiSettings(dual_floor=bad)
    assert RiccatiSettings.fast() == RiccatiSettings(step_tol=1e-2, mu0=0.1, dual_floor=0.1)


# ---- warm start (RiccatiSettings.warm_start) ---------------------------------------------------------------

TIGHT = RiccatiSettings(tol=1e-10, step_tol=1e-9, max_iter=60)


def _bound(solver: Solver, qp: dict, N: int, settings: RiccatiSettings):
    """A call of the solver on ``qp``'s arrays (its ``ipm_args`` settable) and its output buffers."""
    sizes = solver.dims.buffer_sizes(N)
    bufs = {k: np.zeros(sizes[k]) for k in ("x", "u", "s", "lam", "t", "info")}
    bufs.update({k: qp[k] for k in (*DATA_KEYS, "sidx", "idxbx")}, work=np.zeros(solver.lib.work_size(N)))
    return solver.lib.bind(N, settings, bufs), bufs


def _active_soft(qp: dict, N: int) -> dict:
    """``qp`` with its general rows' bounds lowered so that many are active at the solution."""
    qp = {k: v.copy() for k, v in qp.items()}
    qp["d"][:] = np.where(np.arange(qp["d"].size) % 2 == 0, -0.3, qp["d"])
    return qp


@pytest.mark.parametrize("settings", [RiccatiSettings(warm_start=True), replace(RiccatiSettings.fast(),
                                                                                  warm_start=True)])
def test_a_warm_start_solves_a_perturbed_qp_to_the_cold_solution_in_fewer_iterations(solver, settings):
    """The pairs of one QP's solution start the next, slightly changed QP (as consecutive RTI QPs are): the same
    solution as a cold start (both within the stopping test of the tight settings) and fewer iterations."""
    N = 20
    saved, cold_its, warm_its = 0, [], []
    for seed in range(6):
        rng = np.random.default_rng(60 + seed)
        qp = _active_soft(random_qp(rng, DIMS, N), N)
        call, bufs = _bound(solver, qp, N, replace(TIGHT, warm_start=True, warm_mu_min=settings.warm_mu_min))
        assert call() == RiccatiStatus.SOLVED
        qp["q"] += 1e-2 * rng.standard_normal(qp["q"].size)
        qp["x0"] += 1e-2 * rng.standard_normal(qp["x0"].size)
        _, exact = solver.solve(qp, N, TIGHT)
        call.ipm_args.warm = int(WarmStart.SAME)
        assert call() == RiccatiStatus.SOLVED and bufs["info"][5] == 1.0
        warm_its.append(bufs["info"][1])
        status, cold = solver.solve(qp, N, TIGHT)
        assert status is RiccatiStatus.SOLVED
        cold_its.append(cold["info"][1])
        for key in ("x", "u", "s"):
            np.testing.assert_allclose(bufs[key], exact[key], atol=1e-7)
        saved += cold["info"][1] - bufs["info"][1]
    assert saved > 0 and np.mean(warm_its) < np.mean(cold_its), (warm_its, cold_its)


def test_spoilt_warm_pairs_start_their_rows_cold_and_reach_the_same_solution(solver):
    """NaN, inf, zero, negative and huge stored pairs are no start for their rows (those start cold): solved, the
    cold solution."""
    N = 12
    qp = _active_soft(random_qp(np.random.default_rng(70), DIMS, N), N)
    call, bufs = _bound(solver, qp, N, replace(TIGHT, warm_start=True))
    assert call() == RiccatiStatus.SOLVED
    _, exact = solver.solve(qp, N, TIGHT)
    bad = np.array([np.nan, np.inf, -np.inf, 0.0, -1.0, 1e300])
    bufs["lam"][::2] = np.resize(bad, bufs["lam"][::2].size)
    bufs["t"][1::3] = np.resize(bad[::-1], bufs["t"][1::3].size)
    for mode in (WarmStart.SAME, WarmStart.SHIFTED):
        call.ipm_args.warm = int(mode)
        assert call() == RiccatiStatus.SOLVED
        assert np.all(np.isfinite(bufs["lam"])) and np.all(bufs["lam"] >= 0) and np.all(bufs["t"] > 0)
        for key in ("x", "u", "s"):
            np.testing.assert_allclose(bufs[key], exact[key], atol=1e-7)


def test_the_shifted_warm_start_takes_stage_k_from_stage_k_plus_1(solver):
    """No iteration: the start of a warm call. Stored multipliers 100 + k at stage k: shifted, every existing row of
    stage k < N - 1 starts at lam = 101 + k (a large previous multiplier is kept), the general and u rows of stage
    N - 1 keep their own (stage N has none), the x rows of stage N too; unshifted, stage k keeps 100 + k."""
    N, mrow = 6, DIMS.mrow
    qp = random_qp(np.random.default_rng(71), DIMS, N)
    call, bufs = _bound(solver, qp, N, RiccatiSettings(warm_start=True))
    call.ipm_args.max_iter = 0  # (the settings refuse 0; the C entry point returns its start)
    stored = np.repeat(100.0 + np.arange(N + 1), mrow)
    for mode, want in ((WarmStart.SHIFTED, 101.0), (WarmStart.SAME, 100.0)):
        bufs["lam"][:], bufs["t"][:] = stored, 1.0
        call.ipm_args.warm = int(mode)
        assert call() == RiccatiStatus.MAX_ITERATIONS and bufs["info"][5] == 1.0
        lam = bufs["lam"].reshape(N + 1, mrow)
        active = lam > 0
        gen_u = np.arange(mrow) < DIMS.ng + 2 * DIMS.nu
        for k in range(N + 1):
            expect = want + k if k < N - 1 else np.where(gen_u, 100.0 + k, want + k) if k == N - 1 else 100.0 + k
            np.testing.assert_array_equal(lam[k][active[k]], np.broadcast_to(expect, mrow)[active[k]])
        # each pair with its multiplier kept starts on the central path of mu_w or with its own slack h - g
        t = bufs["t"].reshape(N + 1, mrow)
        assert np.all(t[active] > 0) and np.all(lam[active] * t[active] >= RiccatiSettings().warm_mu_min * (1 - 1e-12))


def test_a_poor_warm_start_restarts_cold_and_reports_it(solver):
    """Stored pairs from another QP (the rows' activity reversed) with ``warm_alpha_min`` = 1: the first step is
    shorter than 1, the solver starts again cold (info[5] = 2) and reaches the cold solution."""
    N = 10
    qp = _active_soft(random_qp(np.random.default_rng(72), DIMS, N), N)
    call, bufs = _bound(solver, qp, N, replace(TIGHT, warm_start=True, warm_alpha_min=1.0))
    assert call() == RiccatiStatus.SOLVED
    _, exact = solver.solve(qp, N, TIGHT)
    bufs["lam"][:], bufs["t"][:] = bufs["t"].copy(), bufs["lam"].copy()
    call.ipm_args.warm = int(WarmStart.SAME)
    assert call() == RiccatiStatus.SOLVED and bufs["info"][5] == 2.0
    for key in ("x", "u", "s"):
        np.testing.assert_allclose(bufs[key], exact[key], atol=1e-7)


def test_warm_settings_out_of_range_are_refused(solver):
    for override in ({"warm": 3}, {"warm": -1}, {"warm": 1, "warm_mu_min": 0.0, "warm_mu_max": 0.1},
                     {"warm": 2, "warm_mu_min": 0.2, "warm_mu_max": 0.1},
                     {"warm": 1, "warm_mu_min": 1e-2, "warm_mu_max": float("inf")},
                     {"warm": 1, "warm_mu_min": 1e-2, "warm_mu_max": 0.1, "warm_alpha_min": 1.5}):
        assert _raw_call(solver, 5, **override) is RiccatiStatus.INVALID_ARGS, override
    for kw, name in (({"warm_start": 1}, "warm_start"), ({"warm_mu_min": 0.0}, "warm_mu_min"),
                     ({"warm_mu_min": 0.5, "warm_mu_max": 0.1}, "warm_mu_max"),
                     ({"warm_mu_max": float("nan")}, "warm_mu_max"), ({"warm_alpha_min": -0.1}, "warm_alpha_min")):
        with pytest.raises(ConfigError, match=name):
            RiccatiSettings(**kw)


@pytest.mark.slow
def test_the_backend_warm_starts_a_recorded_rti_sequence_to_the_cold_solutions_in_fewer_iterations():
    """The QPs of a 40-step closed loop of the RTI (the small OCP with an obstacle row active, the plant the model
    with a small disturbance), recorded with a cold start, solved again by a warm-started backend told of each
    shift: each solution the cold one to the stopping test's accuracy, fewer iterations in all; the backend's warm
    state follows its events (a new guess or a second shift without a QP: cold)."""
    from controllers.ocp import OCPOptions, PerceptionOCP
    from controllers.rti import RTIOptions, RTISolver
    from uav_perception_env.camera import Camera
    from uav_perception_env.presets import get_platform
    from uav_perception_env.state import hover_state

    platform = get_platform("quad_x")
    ocp = PerceptionOCP(platform, Camera(), OCPOptions(horizon=20, num_obstacles=1))
    ps = np.zeros((21, ocp.np))
    ps[:, ocp.params.target_position] = [2.0, 0.5, 0.0]
    ps[:, ocp.params.obstacles] = [0.6, 0.4, 0.0]
    ps[:, ocp.params.target_distance] = 1.5
    ps[:, ocp.params.d_min] = 1.0
    cold = RTISolver(ocp, RTIOptions(qp_backend="riccati"))
    cold.set_parameters(ps)
    x = hover_state(platform, np.zeros(3))
    cold.initialize(x)
    records, rng = [], np.random.default_rng(5)
    for _ in range(40):
        cold.prepare()
        info = cold.feedback(x)
        assert info.status is QPStatus.SOLVED
        qp = cold.stage.qp
        records.append((qp.data.copy(), qp.x0.copy(), np.concatenate(cold.backend.solution_parts), info.qp_iterations))
        x = cold.xs[1] + 1e-3 * rng.standard_normal(ocp.nx) * (np.arange(ocp.nx) < 6)
        cold.shift()
    warm = RTISolver(ocp, RTIOptions(qp_backend="riccati", riccati=RiccatiSettings(warm_start=True)))
    backend, qp = warm.backend, warm.stage.qp
    warm_its = []
    for i, (data, x0, z_cold, _) in enumerate(records):
        if i > 0:
            backend.note_shift()
        qp.data[:], qp.x0[:] = data, x0
        res = backend.solve()
        assert res.status is QPStatus.SOLVED and backend._info[5] in ((0.0,) if i == 0 else (1.0, 2.0))
        np.testing.assert_allclose(res.z, z_cold, atol=2e-4)  # both within step_tol = 1e-4 of the exact solution
        warm_its.append(res.iterations)
    cold_its = [r[3] for r in records]
    assert sum(warm_its[1:]) < 0.8 * sum(cold_its[1:]), (warm_its, cold_its)
    backend.note_shift()
    backend.note_shift()  # two shifts without a QP: the stored pairs are two stages off
    backend.solve()
    assert backend._info[5] == 0.0
    backend.note_shift()
    backend.reset_warm()
    backend.solve()
    assert backend._info[5] == 0.0
    off = RTISolver(ocp, RTIOptions(qp_backend="riccati"))  # warm_start off (the default): always cold
    off.backend.solve()
    off.backend.note_shift()
    off.backend.solve()
    assert off.backend._info[5] == 0.0
