"""The RTI's sparse QP in the deltas (dx_0, dw_0, ..., dx_N), with a fixed sparsity pattern.

Rows: dx_0 = x0 - x_0 (the only x0-dependent row, set in the feedback phase), then per
stage i: the linearised dynamics (eq. 3.15), the linearised stage constraints h <= 0
(eq. 3.16, 4.15, 4.20, Omega_dot bounds), the box on w_i and the box on x_{i+1}. Variables
are scaled (gamma by 1e3, gamma_dot by ``control_scale``) so OSQP sees numbers near one.
The index maps from the linearisation's nonzeros to the CSC data of P and A are computed
once; every step only permutes value vectors.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from uav_perception_env.state import GAMMA_START

from .ocp import PerceptionOCP
from .qp import RowStructure

if TYPE_CHECKING:
    from .linearization import Linearizer

INF = 1e20
GAMMA_SCALE = 1e3  # Hz^2
BOUND_LIMIT = 1e10  # a stage-QP bound at or beyond this is absent (the Riccati solver's BIG is 1e9)


def variable_scales(ocp: PerceptionOCP) -> tuple[np.ndarray, np.ndarray]:
    """Scales D_x (n_x), D_w (n_w) of the QP variables: delta = D z (gamma by 1e3, u by ``control_scale``)."""
    dx = np.ones(ocp.nx)
    dx[GAMMA_START:] = GAMMA_SCALE
    dw = np.ones(ocp.nw)
    dw[: ocp.nu] = ocp.options.control_scale
    return dx, dw


class StageQP:
    """The RTI's QP stage by stage, in scaled variables (the layout of acados's ``AcadosOcpQp``).

        min  sum_k 1/2 x_k'Q_k x_k + q_k'x_k + 1/2 u_k'R_k u_k + r_k'u_k + 1/2 s_k'Z_k s_k + z_k's_k
             + 1/2 x_N'Q_N x_N + q_N'x_N
        s.t. x_0 = x0,  x_{k+1} = A_k x_k + B_k u_k + b_k                     (eq. 3.15)
             C_k x_k + D_k u_k - s_k[sidx] <= d_k                              (eq. 3.16, 4.15, 4.20)
             lbu_k <= u_k <= ubu_k,  lbx_k <= x_{k+1}[idxbx] <= ubx_k

    with R_k, Z_k diagonal (stored as vectors) and no x-u cross term (the Gauss-Newton Hessian of
    the output cost has none). Rows with ``sidx < 0`` have no slack; bounds at or beyond
    ``BOUND_LIMIT`` are absent. Every array is a C-ordered view of one buffer, so one sum checks
    them all for finiteness; matrices are row-major per stage. Dimensions are checked once here.
    """

    FIELDS = ("A", "B", "b", "Q", "q", "R", "r", "Z", "z", "C", "D", "d", "lbu", "ubu", "lbx", "ubx")

    def __init__(self, N: int, nx: int, nu: int, ns: int, ng: int, sidx: np.ndarray, idxbx: np.ndarray,
                 scale_x: np.ndarray, scale_w: np.ndarray) -> None:
        for name, v in (("N", N), ("nx", nx), ("nu", nu)):
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"StageQP.{name} must be an integer >= 1 (got {v!r})")
        for name, v in (("ns", ns), ("ng", ng)):
            if not (isinstance(v, int) and v >= 0):
                raise ValueError(f"StageQP.{name} must be an integer >= 0 (got {v!r})")
        sidx = np.ascontiguousarray(sidx, dtype=np.int32)
        idxbx = np.ascontiguousarray(idxbx, dtype=np.int32)
        if sidx.shape != (ng,) or np.any(sidx >= ns) or np.any(sidx < -1):
            raise ValueError(f"StageQP.sidx must have shape ({ng},) with entries in [-1, {ns}) (got {sidx!r})")
        if idxbx.ndim != 1 or np.any(idxbx < 0) or np.any(idxbx >= nx) or np.unique(idxbx).size != idxbx.size:
            raise ValueError(f"StageQP.idxbx must hold distinct state indices in [0, {nx}) (got {idxbx!r})")
        if np.shape(scale_x) != (nx,) or np.shape(scale_w) != (nu + ns,):
            raise ValueError(f"StageQP scales must have shapes ({nx},), ({nu + ns},)")
        self.N, self.nx, self.nu, self.ns, self.ng, self.nbx = N, nx, nu, ns, ng, int(idxbx.size)
        self.sidx, self.idxbx = sidx, idxbx
        self.scale_x = np.asarray(scale_x, dtype=float)
        self.scale_u = np.asarray(scale_w, dtype=float)[:nu]
        self.scale_s = np.asarray(scale_w, dtype=float)[nu:]
        nbx = self.nbx
        shapes = {"A": (N, nx, nx), "B": (N, nx, nu), "b": (N, nx), "Q": (N + 1, nx, nx), "q": (N + 1, nx),
                  "R": (N, nu), "r": (N, nu), "Z": (N, ns), "z": (N, ns), "C": (N, ng, nx), "D": (N, ng, nu),
                  "d": (N, ng), "lbu": (N, nu), "ubu": (N, nu), "lbx": (N, nbx), "ubx": (N, nbx)}
        self.shapes = shapes
        self.data = np.zeros(sum(int(np.prod(v)) for v in shapes.values()))
        start = 0
        for name in self.FIELDS:
            size = int(np.prod(shapes[name]))
            setattr(self, name, self.data[start:start + size].reshape(shapes[name]))
            start += size
        self.x0 = np.zeros(nx)

    def finite(self) -> bool:
        """True when every entry is finite (a NaN or inf anywhere makes the sum non-finite)."""
        return bool(np.isfinite(np.add.reduce(self.data)))

    def set_initial_state(self, x0: np.ndarray, x_guess: np.ndarray) -> None:
        """The x0 row (the only x0-dependent data, the feedback phase): x_0 = D_x^-1 (x0 - x_guess_0)."""
        np.subtract(x0, x_guess, out=self.x0)
        self.x0 /= self.scale_x


def _csc_map(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]) -> tuple[sp.csc_matrix, np.ndarray]:
    """The CSC pattern of the COO entries and the permutation taking COO values to CSC data."""
    ids = np.arange(1, rows.size + 1, dtype=np.float64)
    m = sp.coo_matrix((ids, (rows, cols)), shape=shape).tocsc()
    m.sort_indices()
    if m.nnz != rows.size:
        raise AssertionError("duplicate entries in the QP pattern")
    perm = m.data.astype(np.int64) - 1
    return m, perm


class SparseQP:
    """Index bookkeeping and value assembly of the OCP-structured QP."""

    def __init__(self, ocp: PerceptionOCP, linearizer: Linearizer) -> None:
        self.ocp = ocp
        n, nx, nw, nh = ocp.options.horizon, ocp.nx, ocp.nw, ocp.nh
        self.N, self.nx, self.nw, self.nh = n, nx, nw, nh
        self.bidx = ocp.state_bound_indices
        self.nbx = self.bidx.size
        self.ms = nx + nh + nw + self.nbx
        self.nv = n * (nx + nw) + nx
        self.m = nx + n * self.ms
        pat = linearizer.patterns
        self.patterns = pat
        stages = np.arange(n)
        ox = stages * (nx + nw)
        ow = ox + nx
        r0 = nx + stages * self.ms
        self.x_index = (np.arange(n + 1) * (nx + nw))[:, None] + np.arange(nx)[None, :]
        self.w_index = ow[:, None] + np.arange(nw)[None, :]
        dx, dw = variable_scales(ocp)
        self.scale = np.ones(self.nv)
        self.scale[self.x_index] = dx
        self.scale[self.w_index] = dw

        def block(p, roff, coff):
            return (roff[:, None] + p.rows[None, :]).ravel(), (coff[:, None] + p.cols[None, :]).ravel()

        eye_x = np.arange(nx)
        eye_w = np.arange(nw)
        segs = [
            ("init", eye_x, eye_x, np.ones(nx)),
            ("A", *block(pat["A"], r0, ox), None),
            ("B", *block(pat["B"], r0, ow), None),
            ("next", (r0[:, None] + eye_x).ravel(), (ox[:, None] + nx + nw + eye_x).ravel(), -np.ones(n * nx)),
            ("Hx", *block(pat["Hx"], r0 + nx, ox), None),
            ("Hw", *block(pat["Hw"], r0 + nx, ow), None),
            ("wb", (r0[:, None] + nx + nh + eye_w).ravel(), (ow[:, None] + eye_w).ravel(), np.ones(n * nw)),
            ("xb", (r0[:, None] + nx + nh + nw + np.arange(self.nbx)).ravel(),
             (ox[:, None] + nx + nw + self.bidx[None, :]).ravel(), np.ones(n * self.nbx)),
        ]
        rows, cols, self._a_slices = [], [], {}
        self._a_values = np.zeros(sum(s[1].size for s in segs))
        start = 0
        for name, r, c, const in segs:
            rows.append(r)
            cols.append(c)
            self._a_slices[name] = slice(start, start + r.size)
            if const is not None:
                self._a_values[start:start + r.size] = const
            start += r.size
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        self.A_pattern, self._a_perm = _csc_map(rows, cols, (self.m, self.nv))
        # row scaling: dynamics row j of stage i divided by the scale of x_{i+1}[j], so the -I block stays -I
        self.row_scale = np.ones(self.m)
        self.row_scale[(r0[:, None] + eye_x).ravel()] = 1.0 / np.tile(dx, n)
        self._a_scale = (self.scale[cols] * self.row_scale[rows])[self._a_perm]
        # P: Gauss-Newton blocks on x (stages and terminal), constant diagonal on w
        hp = pat["H"]
        oxn = np.arange(n + 1) * (nx + nw)
        prow = [(oxn[:, None] + hp.rows[None, :]).ravel(), self.w_index.ravel()]
        pcol = [(oxn[:, None] + hp.cols[None, :]).ravel(), self.w_index.ravel()]
        self.w_weights = ocp.input_weights()
        self._p_values = np.zeros(prow[0].size + prow[1].size)
        self._p_h = slice(0, prow[0].size)
        self._p_values[prow[0].size:] = np.tile(self.w_weights, n)
        prow, pcol = np.concatenate(prow), np.concatenate(pcol)
        self.P_pattern, self._p_perm = _csc_map(prow, pcol, (self.nv, self.nv))
        self._p_scale = (self.scale[prow] * self.scale[pcol])[self._p_perm]
        # row blocks
        self.r0 = r0
        self.x_lo, self.x_hi = ocp.state_bounds()
        self.w_lo, self.w_hi = ocp.input_bounds()
        self.q = np.zeros(self.nv)
        self.l = np.zeros(self.m)
        self.u = np.zeros(self.m)
        self._rows_dyn = (r0[:, None] + eye_x).ravel()
        self._rows_h = (r0[:, None] + nx + np.arange(nh)).ravel()
        self._rows_wb = (r0[:, None] + nx + nh + eye_w).ravel()
        self._rows_xb = (r0[:, None] + nx + nh + nw + np.arange(self.nbx)).ravel()

    def assemble(self, lin: dict[str, np.ndarray], xs: np.ndarray, ws: np.ndarray) -> tuple[np.ndarray, ...]:
        """(Px, Ax, q, l, u) in scaled variables; the x0 rows hold a zero placeholder."""
        n = self.N
        av = self._a_values
        s = self._a_slices
        av[s["A"]] = lin["A"].ravel()
        av[s["B"]] = lin["B"].ravel()
        av[s["Hx"]] = lin["Hx"].ravel()
        av[s["Hw"]] = lin["Hw"].ravel()
        Ax = av[self._a_perm] * self._a_scale
        pv = self._p_values
        pv[self._p_h] = np.concatenate([lin["H"].ravel(), lin["HN"]])
        Px = pv[self._p_perm] * self._p_scale
        q = self.q
        q[self.x_index[:n]] = lin["g"]
        q[self.x_index[n]] = lin["gN"]
        q[self.w_index] = self.w_weights * ws
        qs = q * self.scale
        lo, hi = self.l, self.u
        lo[: self.nx] = 0.0
        hi[: self.nx] = 0.0
        defect = (xs[1:] - lin["x_next"]).ravel()
        lo[self._rows_dyn] = defect
        hi[self._rows_dyn] = defect
        lo[self._rows_h] = -INF
        hi[self._rows_h] = -lin["h"].ravel()
        lo[self._rows_wb] = np.maximum((self.w_lo - ws).ravel(), -INF)
        hi[self._rows_wb] = np.minimum((self.w_hi - ws).ravel(), INF)
        xb = xs[1:, self.bidx]
        lo[self._rows_xb] = (self.x_lo - xb).ravel()
        hi[self._rows_xb] = (self.x_hi - xb).ravel()
        lo[self._rows_dyn] *= self.row_scale[self._rows_dyn]
        hi[self._rows_dyn] *= self.row_scale[self._rows_dyn]
        return Px, Ax, qs, lo, hi

    def row_structure(self) -> RowStructure:
        """Equality rows (x0, dynamics), inequality rows (h) and bound rows (w and x boxes)."""
        return RowStructure(np.r_[np.arange(self.nx), self._rows_dyn], self._rows_h.copy(),
                            np.sort(np.r_[self._rows_wb, self._rows_xb]), initial=np.arange(self.nx),
                            dynamics=self._rows_dyn.copy(), stages=(self.N, self.nx, self.nw, self.nh),
                            num_controls=self.ocp.nu)

    def unscale(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deltas (dx (N+1, n_x), dw (N, n_w)) from a scaled QP solution."""
        dz = z * self.scale
        return dz[self.x_index], dz[self.w_index]

    def shift_duals(self, y: np.ndarray) -> np.ndarray:
        """Duals of the next problem from this one's (stage blocks moved one step earlier)."""
        out = y.copy()
        blocks = y[self.nx:].reshape(self.N, self.ms)
        out[: self.nx] = -blocks[0, : self.nx]
        shifted = out[self.nx:].reshape(self.N, self.ms)
        shifted[:-1] = blocks[1:]
        return out
