"""Gauss-Newton linearisation of the OCP along a trajectory, for all N stages in one call.

For every stage i (eq. 3.20-3.22 with the Gauss-Newton Hessian of section 3.3):
x_{i+1} ~ F_i + A_i dx_i + B_i du_i, cost ~ r_i + J_i dx_i (H_i = J_i^T J_i, g_i = J_i^T r_i),
h_i + Hx_i dx_i + Hw_i dw_i <= 0. Jacobians are returned as their structural nonzeros so
the QP keeps a fixed sparsity pattern. The runtime weights are an input of the compiled
function (the cost parameters c_i, :meth:`~controllers.ocp.PerceptionOCP.cost_parameters`), held
by each linearizer and changed by ``set_cost_parameters`` without code generation.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .codegen import NativeFunction, compile_native
from .ocp import PerceptionOCP

STAGE_OUTPUTS = ("x_next", "A", "B", "g", "H", "h", "Hx", "Hw", "cost")
TERMINAL_OUTPUTS = ("g", "H", "cost")


@dataclass(frozen=True)
class Pattern:
    """Row and column indices of a Jacobian block's structural nonzeros (column-major order)."""

    rows: np.ndarray
    cols: np.ndarray

    @classmethod
    def of(cls, sp: ca.Sparsity) -> Pattern:
        r, c = sp.get_triplet()
        return cls(np.asarray(r, dtype=np.int64), np.asarray(c, dtype=np.int64))

    @property
    def nnz(self) -> int:
        return int(self.rows.size)


def gauss_newton_terms(ocp: PerceptionOCP) -> dict[str, ca.SX]:
    """Symbolic stage terms: A, B (eq. 3.21), the Gauss-Newton H = J^T J and g = J^T r, h and its Jacobians."""
    x, w = ocp.x, ocp.w
    J = ca.jacobian(ocp.residual, x)
    h = ocp.constraints
    return {"A": ca.jacobian(ocp.x_next, x), "B": ca.jacobian(ocp.x_next, w[: ocp.nu]), "H": ca.mtimes(J.T, J),
            "g": ca.mtimes(J.T, ocp.residual), "h": h, "Hx": ca.jacobian(h, x), "Hw": ca.jacobian(h, w)}


class Linearizer:
    """Evaluates the stage and terminal linearisations over the horizon (compiled by default)."""

    def __init__(self, ocp: PerceptionOCP, compiled: bool = True) -> None:
        self.ocp = ocp
        n = ocp.options.horizon
        x, w, p, c = ocp.x, ocp.w, ocp.p, ocp.c
        t = gauss_newton_terms(ocp)
        A, B, H, g, h, Hx, Hw = t["A"], t["B"], ca.triu(t["H"]), t["g"], t["h"], t["Hx"], t["Hw"]
        cost = 0.5 * ca.sumsqr(ocp.residual) + 0.5 * ca.sum1(ocp.input_weights(c) * w**2)
        self.patterns = {"A": Pattern.of(A.sparsity()), "B": Pattern.of(B.sparsity()),
                         "H": Pattern.of(H.sparsity()), "Hx": Pattern.of(Hx.sparsity()),
                         "Hw": Pattern.of(Hw.sparsity())}
        nz = lambda m: ca.vertcat(*m.nonzeros()) if m.nnz() else ca.SX(0, 1)  # noqa: E731
        g, h = ca.densify(g), ca.densify(h)  # a zero weight makes entries of g structural zeros
        stage = ca.Function("uavpe_stage", [x, w, p, c],
                            [ocp.x_next, nz(A), nz(B), g, nz(H), h, nz(Hx), nz(Hw), cost],
                            ["x", "w", "p", "c"], list(STAGE_OUTPUTS))
        terminal = ca.Function("uavpe_terminal", [x, p, c], [g, nz(H), 0.5 * ca.sumsqr(ocp.residual)],
                               ["x", "p", "c"], list(TERMINAL_OUTPUTS))
        stage_map = stage.map(n, "serial")
        X, W, P = ca.MX.sym("X", ocp.nx, n), ca.MX.sym("W", ocp.nw, n), ca.MX.sym("P", ocp.np, n)
        C = ca.MX.sym("C", ocp.nc, n)
        xN, pN, cN = ca.MX.sym("xN", ocp.nx), ca.MX.sym("pN", ocp.np), ca.MX.sym("cN", ocp.nc)
        outs = list(stage_map(X, W, P, C)) + list(terminal(xN, pN, cN))
        both = ca.Function("uavpe_lin", [X, W, P, C, xN, pN, cN], outs)
        self.function = both
        self._shapes = [tuple(both.size_out(i)) for i in range(both.n_out())]
        self._in = [np.zeros((ocp.nx, n), order="F"), np.zeros((ocp.nw, n), order="F"),
                    np.zeros((ocp.np, n), order="F"), np.zeros((ocp.nc, n), order="F"), np.zeros(ocp.nx),
                    np.zeros(ocp.np), np.zeros(ocp.nc)]
        self.set_cost_parameters(ocp.cost_parameters(ocp.weights))
        self._out = [np.zeros(s, order="F") for s in self._shapes]
        # compiled on first use: the Riccati path of the RTI reads the stage QP instead (StageLinearizer)
        self._want_native = compiled
        self._native: NativeFunction | None = None

    def _load_native(self) -> NativeFunction | None:
        if self._want_native and self._native is None:
            self._native = compile_native(self.function)
            if self._native is None:
                self._want_native = False
            else:
                self._native.bind(self._in, self._out)
        return self._native

    @property
    def compiled(self) -> bool:
        """True when evaluation runs the gcc-compiled library (compiled here if not yet)."""
        return self._load_native() is not None

    def set_cost_parameters(self, cs: np.ndarray) -> None:
        """The cost parameters of every later evaluation, (N + 1, n_c) as
        :meth:`~controllers.ocp.PerceptionOCP.cost_parameters` returns them."""
        n = self.ocp.options.horizon
        self._in[3][:] = cs[:n].T
        self._in[6][:] = cs[n]

    def evaluate(self, xs: np.ndarray, ws: np.ndarray, ps: np.ndarray) -> dict[str, np.ndarray]:
        """Linearise along ``xs`` (N+1, n_x), ``ws`` (N, n_w) with parameters ``ps`` (N+1, n_p).

        Returns stage arrays with a leading axis of length N (``x_next``, ``A``, ``B``, ``g``,
        ``H``, ``h``, ``Hx``, ``Hw``, ``cost``) and terminal ones ``gN``, ``HN``, ``costN``.
        The arrays are views into internal buffers, valid until the next call.
        """
        n = self.ocp.options.horizon
        self._in[0][:] = xs[:n].T
        self._in[1][:] = ws.T
        self._in[2][:] = ps[:n].T
        self._in[4][:] = xs[n]
        self._in[5][:] = ps[n]
        native = self._load_native()
        if native is not None:
            native()
        else:
            res = self.function(*self._in)
            for buf, val in zip(self._out, res, strict=True):
                buf[...] = val.full().reshape(buf.shape, order="F")
        out = {name: self._out[i].T for i, name in enumerate(STAGE_OUTPUTS)}
        k = len(STAGE_OUTPUTS)
        out["gN"] = self._out[k].reshape(-1)
        out["HN"] = self._out[k + 1].reshape(-1)
        out["costN"] = float(self._out[k + 2].reshape(-1)[0])
        return out


class StageLinearizer:
    """The stage QP (:class:`~controllers.qp_structure.StageQP`) along a guess, in one compiled call.

    Per stage the Gauss-Newton linearisation (eq. 3.20-3.22), scaled by D = (D_x, D_w) and
    written row-major straight into the QP's arrays: A_k = D_x^-1 (dF/dx) D_x, B_k = D_x^-1 (dF/du) D_u,
    b_k = D_x^-1 (F(x_k, u_k) - x_{k+1}), Q_k = D_x J'J D_x, q_k = D_x J'r, C_k = (dh/dx) D_x,
    D_k = (dh/du) D_u, d_k = -h, and the boxes on u_k and x_{k+1} relative to the guess.
    The slack Hessian Z_k is the slack weights of c_k, written by :meth:`set_cost_parameters`.
    """

    def __init__(self, ocp: PerceptionOCP, compiled: bool = True) -> None:
        from .qp_structure import BOUND_LIMIT, StageQP, variable_scales

        self.ocp = ocp
        n, nx, nu, ns, nh = ocp.options.horizon, ocp.nx, ocp.nu, ocp.ns, ocp.nh
        x, w, p, c = ocp.x, ocp.w, ocp.p, ocp.c
        t = gauss_newton_terms(ocp)
        dx, dw = variable_scales(ocp)
        du = dw[:nu]
        slack = ca.DM(t["Hw"][:, nu:]) if t["Hw"][:, nu:].is_constant() else None
        if slack is None:
            raise ValueError("StageLinearizer: the constraints must be affine in the slacks")
        sidx = np.full(nh, -1, dtype=np.int32)
        coef = np.asarray(slack.full())
        for row in range(nh):
            cols = np.flatnonzero(coef[row])
            if cols.size > 1 or (cols.size == 1 and coef[row, cols[0]] != -1.0):
                raise ValueError(f"StageLinearizer: constraint row {row} must hold one slack with coefficient -1")
            if cols.size:
                sidx[row] = cols[0]
        bidx = ocp.state_bound_indices
        self.qp = StageQP(n, nx, nu, ns, nh, sidx, bidx, dx, dw)
        reg = ocp.input_weights()[:nu]  # compiled: the control regularisation
        self.qp.R[:] = reg * du**2
        mask = lambda m: np.asarray(ca.DM(m.sparsity(), 1).full(), dtype=bool)  # noqa: E731
        self.patterns = {"A": mask(t["A"]), "B": mask(t["B"]), "Q": mask(t["H"]), "C": mask(t["Hx"]),
                         "D": mask(t["Hw"][:, :nu])}
        xn = ca.SX.sym("xn", nx)
        w_lo, w_hi = ocp.input_bounds()
        x_lo, x_hi = ocp.state_bounds()
        row_major = lambda m: ca.vec(ca.densify(m).T)  # noqa: E731
        outer = lambda a, b: ca.DM(np.outer(a, b))  # noqa: E731
        u = w[:nu]
        limit = BOUND_LIMIT
        stage_out = [
            row_major(t["A"] * outer(1.0 / dx, dx)), row_major(t["B"] * outer(1.0 / dx, du)),
            (ocp.x_next - xn) / dx, row_major(ca.densify(t["H"]) * outer(dx, dx)), t["g"] * dx,
            reg * u * du, ocp.slack_weights(c) * w[nu:],
            row_major(t["Hx"] * outer(np.ones(nh), dx)), row_major(t["Hw"][:, :nu] * outer(np.ones(nh), du)),
            -t["h"],
            ca.fmax((w_lo[:nu] - u) / du, -limit), ca.fmin((w_hi[:nu] - u) / du, limit), (w_lo[nu:] - w[nu:]) / dw[nu:],
            ca.fmax((x_lo - xn[bidx]) / dx[bidx], -limit), ca.fmin((x_hi - xn[bidx]) / dx[bidx], limit),
        ]
        terminal_out = [row_major(ca.densify(t["H"]) * outer(dx, dx)), t["g"] * dx]
        # dense: a zero weight makes entries of g, r or z structural zeros, and the compiled code writes nonzeros only
        stage_out, terminal_out = [ca.densify(o) for o in stage_out], [ca.densify(o) for o in terminal_out]
        # the sum of every entry, in C: non-finite exactly when some entry is (one check, no GIL held)
        total = lambda outs: ca.sum1(ca.vertcat(*outs))  # noqa: E731
        stage = ca.Function("uavpe_stage_qp", [x, w, p, c, xn], [*stage_out, total(stage_out)])
        terminal = ca.Function("uavpe_terminal_qp", [x, p, c], [*terminal_out, total(terminal_out)])
        XS, WS, PS = ca.MX.sym("XS", nx, n + 1), ca.MX.sym("WS", ocp.nw, n), ca.MX.sym("PS", ocp.np, n + 1)
        CS = ca.MX.sym("CS", ocp.nc, n + 1)
        outs = list(stage.map(n, "serial")(XS[:, :n], WS, PS[:, :n], CS[:, :n], XS[:, 1:])) + list(
            terminal(XS[:, n], PS[:, n], CS[:, n]))
        self.function = ca.Function("uavpe_stage_qp_horizon", [XS, WS, PS, CS], outs)
        qp = self.qp
        per_stage = ("A", "B", "b", "Q", "q", "r", "z", "C", "D", "d", "lbu", "ubu", "lbs", "lbx", "ubx")
        self._check = np.zeros(n + 1)
        self._out = ([getattr(qp, k)[:n].reshape(n, -1).T for k in per_stage] + [self._check[:n].reshape(1, n)]
                     + [qp.Q[n].reshape(-1), qp.q[n], self._check[n:]])
        # inputs in the guess's own (N+1, n_x) layout: its transpose is the Fortran (n_x, N+1) CasADi reads
        self._xs, self._ws, self._ps = np.zeros((n + 1, nx)), np.zeros((n, ocp.nw)), np.zeros((n + 1, ocp.np))
        self._cs = np.zeros((n + 1, ocp.nc))
        self.set_cost_parameters(ocp.cost_parameters(ocp.weights))
        self._native = compile_native(self.function) if compiled else None
        if self._native is not None:
            self._native.bind([self._xs.T, self._ws.T, self._ps.T, self._cs.T], self._out)

    @property
    def compiled(self) -> bool:
        return self._native is not None

    @property
    def inputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The input buffers xs (N+1, n_x), ws (N, n_w), ps (N+1, n_p): :meth:`evaluate` of these copies nothing."""
        return self._xs, self._ws, self._ps

    @property
    def cost_parameters(self) -> np.ndarray:
        """The cost parameters c_0..c_N, (N + 1, n_c) (a copy)."""
        return self._cs.copy()

    def set_cost_parameters(self, cs: np.ndarray) -> None:
        """Cost parameters (N + 1, n_c) as :meth:`~controllers.ocp.PerceptionOCP.cost_parameters` returns them:
        the compiled function's input and the slack Hessians Z_0..Z_{N-1}; no code generation."""
        np.copyto(self._cs, cs)
        self.qp.Z[:] = self.ocp.slack_weights(self._cs[: self.ocp.options.horizon])

    def evaluate(self, xs: np.ndarray, ws: np.ndarray, ps: np.ndarray) -> bool:
        """Fill :attr:`qp` for the guess ``xs`` (N+1, n_x), ``ws`` (N, n_w), parameters ``ps`` (N+1, n_p).

        Returns whether every entry of the stage QP is finite.
        """
        for buf, a in ((self._xs, xs), (self._ws, ws), (self._ps, ps)):
            if a is not buf:
                np.copyto(buf, a)
        if self._native is not None:
            self._native()
        else:
            res = self.function(self._xs.T, self._ws.T, self._ps.T, self._cs.T)
            for buf, val in zip(self._out, res, strict=True):
                buf[...] = val.full().reshape(buf.shape, order="F")
        return bool(np.isfinite(np.add.reduce(self._check)))
