"""The same OCP solved by IPOPT (CasADi ``nlpsol``), for comparison with the RTI/SQP.

Same model, objective, constraints and bounds as :class:`~controllers.rti.RTISolver`
(built from one :class:`~controllers.ocp.PerceptionOCP`), exact Hessian, variables scaled
like the QP's (gamma by 1e3, gamma_dot by ``control_scale``). The cost parameters (the runtime
weights per stage, :meth:`~controllers.ocp.PerceptionOCP.cost_parameters`) are parameters of the NLP.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from uav_perception_env.state import GAMMA_START

from .ocp import PerceptionOCP
from .qp_structure import GAMMA_SCALE
from .weights import NMPCWeights


@dataclass
class IpoptResult:
    xs: np.ndarray
    ws: np.ndarray
    objective: float
    success: bool
    status: str
    iterations: int
    solve_time: float


class IpoptOCPSolver:
    """IPOPT on the full multiple-shooting NLP; built once, solved with new x0 and parameters."""

    def __init__(self, ocp: PerceptionOCP, max_iter: int = 200, tol: float = 1e-8, print_level: int = 0) -> None:
        self.ocp = ocp
        n, nx, nw, npar = ocp.options.horizon, ocp.nx, ocp.nw, ocp.np
        self.N = n
        dx = np.ones(nx)
        dx[GAMMA_START:] = GAMMA_SCALE
        dw = np.ones(nw)
        dw[: ocp.nu] = ocp.options.control_scale
        self._dx, self._dw = dx, dw
        fns = ocp.stage_functions()
        x, w, p, c = ocp.x, ocp.w, ocp.p, ocp.c
        stage_cost = ca.Function("l", [x, w, p, c], [ocp.stage_cost(x, w, p, c)])
        term_cost = ca.Function("lN", [x, p, c], [ocp.terminal_cost(x, p, c)])
        Xs = ca.MX.sym("Xs", nx, n + 1)
        Ws = ca.MX.sym("Ws", nw, n)
        X = ca.diag(dx) @ Xs
        W = ca.diag(dw) @ Ws
        P = ca.MX.sym("P", npar, n + 1)
        C = ca.MX.sym("C", ocp.nc, n + 1)
        x0 = ca.MX.sym("x0", nx)
        obj = ca.sum2(stage_cost.map(n)(X[:, :n], W, P[:, :n], C[:, :n])) + term_cost(X[:, n], P[:, n], C[:, n])
        dyn = fns["F"].map(n)(X[:, :n], W, P[:, :n]) - X[:, 1:]
        h = fns["h"].map(n)(X[:, :n], W, P[:, :n])
        g = ca.vertcat(X[:, 0] - x0, ca.vec(dyn), ca.vec(h))
        self._ng_eq = nx + nx * n
        self._nh = ocp.nh * n
        nlp = {"x": ca.vertcat(ca.vec(Xs), ca.vec(Ws)), "p": ca.vertcat(x0, ca.vec(P), ca.vec(C)), "f": obj, "g": g}
        opts = {"expand": True, "print_time": False,
                "ipopt": {"max_iter": max_iter, "tol": tol, "print_level": print_level, "sb": "yes"}}
        self.solver = ca.nlpsol("ipopt_ocp", "ipopt", nlp, opts)
        # bounds (scaled variables)
        xlo = np.full((n + 1, nx), -np.inf)
        xhi = np.full((n + 1, nx), np.inf)
        lo, hi = ocp.state_bounds()
        xlo[1:, ocp.state_bound_indices] = lo
        xhi[1:, ocp.state_bound_indices] = hi
        wlo, whi = ocp.input_bounds()
        self.lbx = np.r_[(xlo / dx).ravel(), (np.tile(wlo, (n, 1)) / dw).ravel()]
        self.ubx = np.r_[(xhi / dx).ravel(), (np.tile(whi, (n, 1)) / dw).ravel()]
        self.lbg = np.r_[np.zeros(self._ng_eq), np.full(self._nh, -np.inf)]
        self.ubg = np.zeros(self._ng_eq + self._nh)

    def solve(self, x0: np.ndarray, ps: np.ndarray, xs_guess: np.ndarray, ws_guess: np.ndarray,
              cost_parameters: NMPCWeights | np.ndarray | None = None) -> IpoptResult:
        """Solve from the guess (xs (N+1, n_x), ws (N, n_w)) with parameters ps (N+1, n_p) and the weights
        ``cost_parameters`` (see :meth:`~controllers.ocp.PerceptionOCP.cost_parameters`; ``None``: the built ones)."""
        n = self.N
        ocp = self.ocp
        cs = ocp.cost_parameters(ocp.weights if cost_parameters is None else cost_parameters)
        z0 = np.r_[(xs_guess / self._dx).ravel(), (ws_guess / self._dw).ravel()]
        par = np.r_[x0, ps.ravel(), cs.ravel()]
        t0 = time.perf_counter()
        sol = self.solver(x0=z0, p=par, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        elapsed = time.perf_counter() - t0
        stats = self.solver.stats()
        z = np.asarray(sol["x"]).ravel()
        nxs = (n + 1) * self.ocp.nx
        xs = z[:nxs].reshape(n + 1, self.ocp.nx) * self._dx
        ws = z[nxs:].reshape(n, self.ocp.nw) * self._dw
        return IpoptResult(xs, ws, float(sol["f"]), bool(stats.get("success", False)),
                           str(stats.get("return_status", "")), int(stats.get("iter_count", -1)), elapsed)
