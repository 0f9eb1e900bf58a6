"""Gauss-Newton linearisation of the OCP along a trajectory, for all N stages in one call.

For every stage i (eq. 3.20-3.22 with the Gauss-Newton Hessian of section 3.3):
x_{i+1} ~ F_i + A_i dx_i + B_i du_i, cost ~ r_i + J_i dx_i (H_i = J_i^T J_i, g_i = J_i^T r_i),
h_i + Hx_i dx_i + Hw_i dw_i <= 0. Jacobians are returned as their structural nonzeros so
the QP keeps a fixed sparsity pattern.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .codegen import compile_native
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


class Linearizer:
    """Evaluates the stage and terminal linearisations over the horizon (compiled by default)."""

    def __init__(self, ocp: PerceptionOCP, compiled: bool = True) -> None:
        self.ocp = ocp
        n = ocp.options.horizon
        x, w, p = ocp.x, ocp.w, ocp.p
        u = w[: ocp.nu]
        A = ca.jacobian(ocp.x_next, x)
        B = ca.jacobian(ocp.x_next, u)
        J = ca.jacobian(ocp.residual, x)
        H = ca.triu(ca.mtimes(J.T, J))
        g = ca.mtimes(J.T, ocp.residual)
        h = ocp.constraints
        Hx = ca.jacobian(h, x)
        Hw = ca.jacobian(h, w)
        cost = 0.5 * ca.sumsqr(ocp.residual) + 0.5 * ca.sum1(ocp.input_weights() * w**2)
        self.patterns = {"A": Pattern.of(A.sparsity()), "B": Pattern.of(B.sparsity()),
                         "H": Pattern.of(H.sparsity()), "Hx": Pattern.of(Hx.sparsity()),
                         "Hw": Pattern.of(Hw.sparsity())}
        nz = lambda m: ca.vertcat(*m.nonzeros()) if m.nnz() else ca.SX(0, 1)  # noqa: E731
        stage = ca.Function("uavpe_stage", [x, w, p],
                            [ocp.x_next, nz(A), nz(B), g, nz(H), h, nz(Hx), nz(Hw), cost],
                            ["x", "w", "p"], list(STAGE_OUTPUTS))
        terminal = ca.Function("uavpe_terminal", [x, p], [g, nz(H), 0.5 * ca.sumsqr(ocp.residual)],
                               ["x", "p"], list(TERMINAL_OUTPUTS))
        stage_map = stage.map(n, "serial")
        X, W, P = ca.MX.sym("X", ocp.nx, n), ca.MX.sym("W", ocp.nw, n), ca.MX.sym("P", ocp.np, n)
        xN, pN = ca.MX.sym("xN", ocp.nx), ca.MX.sym("pN", ocp.np)
        outs = list(stage_map(X, W, P)) + list(terminal(xN, pN))
        both = ca.Function("uavpe_lin", [X, W, P, xN, pN], outs)
        self.function = both
        self._shapes = [tuple(both.size_out(i)) for i in range(both.n_out())]
        self._in = [np.zeros((ocp.nx, n), order="F"), np.zeros((ocp.nw, n), order="F"),
                    np.zeros((ocp.np, n), order="F"), np.zeros(ocp.nx), np.zeros(ocp.np)]
        self._out = [np.zeros(s, order="F") for s in self._shapes]
        self._native = compile_native(both) if compiled else None
        if self._native is not None:
            self._native.bind(self._in, self._out)

    @property
    def compiled(self) -> bool:
        """True when evaluation runs the gcc-compiled library."""
        return self._native is not None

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
        self._in[3][:] = xs[n]
        self._in[4][:] = ps[n]
        if self._native is not None:
            self._native()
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
