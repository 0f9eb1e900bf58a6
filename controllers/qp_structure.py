"""The RTI's QP: stage by stage (:class:`StageQP`, what every backend is fed) and flattened.

:class:`StageQP` holds the QP in the deltas of the guess, per stage (eq. 3.15-3.16 with the
Gauss-Newton cost), in scaled variables (gamma by 1e3, gamma_dot by ``control_scale``), in one
buffer. :class:`SparseQP` is the adapter for the general sparse solvers (OSQP, PIQP, HPIPM through
CasADi): one matrix over z = (x_0, w_0, ..., x_N) with a fixed pattern, whose values are taken
from the stage QP's buffer by index maps computed once. Rows: x_0 = x0 (set in the feedback
phase), then per stage the dynamics, the stage constraints, the box on w_i and the box on x_{i+1}.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from uav_perception_env.state import GAMMA_START

from .ocp import PerceptionOCP
from .qp import RowStructure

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

    and s_k >= lbs_k (the guess's slack plus its delta stays >= 0; the Riccati backend drops this
    bound, redundant with the cost Z s^2), with R_k, Z_k diagonal (stored as vectors) and no x-u
    cross term (the Gauss-Newton Hessian of the output cost has none). Rows with ``sidx < 0``
    have no slack; bounds at or beyond
    ``BOUND_LIMIT`` are absent. Every array is a C-ordered view of one buffer (the compiled
    linearisation checks them all by one sum); matrices are row-major per stage. Dimensions are checked once here.
    """

    FIELDS = ("A", "B", "b", "Q", "q", "R", "r", "Z", "z", "C", "D", "d", "lbu", "ubu", "lbs", "lbx", "ubx")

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
                  "d": (N, ng), "lbu": (N, nu), "ubu": (N, nu), "lbs": (N, ns), "lbx": (N, nbx), "ubx": (N, nbx)}
        self.shapes = shapes
        self.data = np.zeros(sum(int(np.prod(v)) for v in shapes.values()))
        start = 0
        for name in self.FIELDS:
            size = int(np.prod(shapes[name]))
            setattr(self, name, self.data[start:start + size].reshape(shapes[name]))
            start += size
        self.x0 = np.zeros(nx)

    def set_initial_state(self, x0: np.ndarray, x_guess: np.ndarray) -> None:
        """The x0 row (the only x0-dependent data, the feedback phase): x_0 = D_x^-1 (x0 - x_guess_0)."""
        np.subtract(x0, x_guess, out=self.x0)
        self.x0 /= self.scale_x

    def deltas(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dx (N+1, n_x), dw (N, n_w)) of a solution z = (x_0..x_N, u_0..u_{N-1}, s_0..s_{N-1}), unscaled."""
        n, nx, nu, ns = self.N, self.nx, self.nu, self.ns
        ix, iu = (n + 1) * nx, (n + 1) * nx + n * nu
        dx = z[:ix].reshape(n + 1, nx) * self.scale_x
        dw = np.empty((n, nu + ns))
        dw[:, :nu] = z[ix:iu].reshape(n, nu) * self.scale_u
        dw[:, nu:] = z[iu:].reshape(n, ns) * self.scale_s
        return dx, dw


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
    """The stage QP as one sparse QP, min 1/2 z'Pz + q'z s.t. l <= Az <= u (P upper triangular, CSC).

    ``patterns`` are the structural nonzeros (boolean masks) of A_k (n_x, n_x), B_k (n_x, n_u),
    Q_k (n_x, n_x), C_k (n_h, n_x) and D_k (n_h, n_u); the pattern of P and A is fixed by them.
    """

    def __init__(self, qp: StageQP, patterns: dict[str, np.ndarray]) -> None:
        self.stage = qp
        n, nx, nu, ns, nh, nbx = qp.N, qp.nx, qp.nu, qp.ns, qp.ng, qp.nbx
        nw = nu + ns
        self.N, self.nx, self.nw, self.nh, self.nbx = n, nx, nw, nh, nbx
        self.ms = nx + nh + nw + nbx
        self.nv = n * (nx + nw) + nx
        self.m = nx + n * self.ms
        stages = np.arange(n)
        ox = stages * (nx + nw)
        r0 = nx + stages * self.ms
        self.r0 = r0
        self.x_index = (np.arange(n + 1) * (nx + nw))[:, None] + np.arange(nx)[None, :]
        self.w_index = (ox + nx)[:, None] + np.arange(nw)[None, :]
        offsets, start = {}, 0
        for name in StageQP.FIELDS:
            offsets[name] = start
            start += int(np.prod(qp.shapes[name]))
        # entries: (rows, cols, source index into the stage buffer or -1, constant where -1)
        rows, cols, src, const = [], [], [], []

        def add(r, c, s=None, v=0.0):
            rows.append(np.ravel(r))
            cols.append(np.ravel(c))
            src.append(np.full(np.size(r), -1) if s is None else np.ravel(s))
            const.append(np.full(np.size(r), v))

        def block(name, mask, roff, coff, ncols):
            i, j = np.nonzero(mask)
            k = stages[:, None]
            add(roff[:, None] + i, coff[:, None] + j, offsets[name] + k * mask.size + i * ncols + j)

        eye_x = np.arange(nx)
        add(eye_x, eye_x, v=1.0)
        block("A", patterns["A"], r0, ox, nx)
        block("B", patterns["B"], r0, ox + nx, nu)
        add(r0[:, None] + eye_x, (ox + nx + nw)[:, None] + eye_x, v=-1.0)
        block("C", patterns["C"], r0 + nx, ox, nx)
        block("D", patterns["D"], r0 + nx, ox + nx, nu)
        soft = np.flatnonzero(qp.sidx >= 0)
        add(r0[:, None] + nx + soft, (ox + nx + nu)[:, None] + qp.sidx[soft], v=-1.0)
        add(r0[:, None] + nx + nh + np.arange(nw), (ox + nx)[:, None] + np.arange(nw), v=1.0)
        add(r0[:, None] + nx + nh + nw + np.arange(nbx), (ox + nx + nw)[:, None] + qp.idxbx, v=1.0)
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        self.A_pattern, perm = _csc_map(rows, cols, (self.m, self.nv))
        self._a_src, self._a_const = np.concatenate(src)[perm], np.concatenate(const)[perm]
        self._a_from = np.flatnonzero(self._a_src >= 0)
        # P: upper triangle of Q_k (k = 0..N), diagonals R_k and Z_k
        iq, jq = np.nonzero(np.triu(patterns["Q"]))
        k1 = np.arange(n + 1)[:, None]
        oxn = np.arange(n + 1) * (nx + nw)
        prow = [(oxn[:, None] + iq).ravel(), self.w_index[:, :nu].ravel(), self.w_index[:, nu:].ravel()]
        pcol = [(oxn[:, None] + jq).ravel(), *prow[1:]]
        psrc = [(offsets["Q"] + k1 * nx * nx + iq * nx + jq).ravel(), offsets["R"] + np.arange(n * nu),
                offsets["Z"] + np.arange(n * ns)]
        self.P_pattern, pperm = _csc_map(np.concatenate(prow), np.concatenate(pcol), (self.nv, self.nv))
        self._p_src = np.concatenate(psrc)[pperm]
        self._q_rows = np.r_[self.x_index.ravel(), self.w_index[:, :nu].ravel(), self.w_index[:, nu:].ravel()]
        self._q_src = np.r_[offsets["q"] + np.arange((n + 1) * nx), offsets["r"] + np.arange(n * nu),
                            offsets["z"] + np.arange(n * ns)]
        self._rows_dyn = (r0[:, None] + eye_x).ravel()
        self._rows_h = (r0[:, None] + nx + np.arange(nh)).ravel()
        self._rows_wb = (r0[:, None] + nx + nh + np.arange(nw)).ravel()
        self._rows_xb = (r0[:, None] + nx + nh + nw + np.arange(nbx)).ravel()
        self._rows_u = (r0[:, None] + nx + nh + np.arange(nu)).ravel()
        self._rows_s = (r0[:, None] + nx + nh + nu + np.arange(ns)).ravel()
        self.l = np.zeros(self.m)
        self.u = np.zeros(self.m)
        self.l[self._rows_h] = -INF
        self.u[self._rows_s] = INF

    def assemble(self) -> tuple[np.ndarray, ...]:
        """(Px, Ax, q, l, u) from the stage QP's current values; the x0 rows hold a zero placeholder."""
        qp = self.stage
        data = qp.data
        Ax = self._a_const.copy()
        Ax[self._a_from] = data[self._a_src[self._a_from]]
        Px = data[self._p_src]
        q = np.zeros(self.nv)
        q[self._q_rows] = data[self._q_src]
        lo, hi = self.l, self.u
        lo[: self.nx] = 0.0
        hi[: self.nx] = 0.0
        lo[self._rows_dyn] = -qp.b.ravel()
        hi[self._rows_dyn] = lo[self._rows_dyn]
        hi[self._rows_h] = qp.d.ravel()
        lo[self._rows_u] = qp.lbu.ravel()
        hi[self._rows_u] = qp.ubu.ravel()
        lo[self._rows_s] = qp.lbs.ravel()
        lo[self._rows_xb] = qp.lbx.ravel()
        hi[self._rows_xb] = qp.ubx.ravel()
        return Px, Ax, q, lo, hi

    def row_structure(self) -> RowStructure:
        """Equality rows (x0, dynamics), inequality rows (h) and bound rows (w and x boxes)."""
        return RowStructure(np.r_[np.arange(self.nx), self._rows_dyn], self._rows_h.copy(),
                            np.sort(np.r_[self._rows_wb, self._rows_xb]), initial=np.arange(self.nx),
                            dynamics=self._rows_dyn.copy(), stages=(self.N, self.nx, self.nw, self.nh),
                            num_controls=self.stage.nu)

    def stage_solution(self, z: np.ndarray) -> np.ndarray:
        """z in the stage order (x_0..x_N, u_0..u_{N-1}, s_0..s_{N-1}) of :meth:`StageQP.deltas`."""
        nu = self.stage.nu
        return np.r_[z[self.x_index].ravel(), z[self.w_index[:, :nu]].ravel(), z[self.w_index[:, nu:]].ravel()]

    def shift_duals(self, y: np.ndarray) -> np.ndarray:
        """Duals of the next problem from this one's (stage blocks moved one step earlier)."""
        out = y.copy()
        blocks = y[self.nx:].reshape(self.N, self.ms)
        out[: self.nx] = -blocks[0, : self.nx]
        shifted = out[self.nx:].reshape(self.N, self.ms)
        shifted[:-1] = blocks[1:]
        return out
