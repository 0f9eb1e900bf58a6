"""The compiled linearisation equals CasADi's VM; the stage QP is the scaled linearisation; fixed sparse pattern."""

import numpy as np

from controllers.linearization import Linearizer, StageLinearizer
from controllers.ocp import OCPOptions, PerceptionOCP
from controllers.qp_structure import SparseQP, variable_scales
from uav_perception_env.camera import Camera
from uav_perception_env.presets import get_platform


def test_compiled_equals_virtual_machine_and_pattern_is_fixed():
    platform = get_platform("quad_x")
    ocp = PerceptionOCP(platform, Camera(), OCPOptions(horizon=6, num_obstacles=2))
    compiled = Linearizer(ocp, compiled=True)
    vm = Linearizer(ocp, compiled=False)
    rng = np.random.default_rng(0)
    xs = rng.normal(size=(7, ocp.nx))
    xs[:, 13:] = rng.uniform(300, 10000, (7, 4))
    ws = rng.normal(size=(6, ocp.nw))
    ps = rng.normal(size=(7, ocp.np))
    a = {k: np.array(v, copy=True) for k, v in compiled.evaluate(xs, ws, ps).items()}
    b = vm.evaluate(xs, ws, ps)
    for key in a:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=1e-12, err_msg=key)
    stage = StageLinearizer(ocp, compiled=True)
    qp = SparseQP(stage.qp, stage.patterns)
    stage.evaluate(xs, ws, ps)
    p1 = [v.copy() for v in qp.assemble()]
    pattern_a, pattern_p = qp.A_pattern.indices.copy(), qp.P_pattern.indices.copy()
    stage.evaluate(xs * 1.1, ws, ps)
    p2 = qp.assemble()
    assert p1[0].shape == p2[0].shape and p1[1].shape == p2[1].shape
    assert np.array_equal(pattern_a, qp.A_pattern.indices) and np.array_equal(pattern_p, qp.P_pattern.indices)
    assert not np.allclose(p1[1], p2[1])


def _dense(pattern, rows, cols, values):
    """A dense block from a Jacobian's structural nonzeros."""
    out = np.zeros((rows, cols))
    out[pattern.rows, pattern.cols] = values
    return out


def test_stage_qp_is_the_scaled_linearisation_and_the_sparse_qp_holds_its_blocks():
    platform = get_platform("quad_x")
    ocp = PerceptionOCP(platform, Camera(), OCPOptions(horizon=5, num_obstacles=1, kinematic_constraints="hard"))
    rng = np.random.default_rng(1)
    n, nx, nu, nw, nh = 5, ocp.nx, ocp.nu, ocp.nw, ocp.nh
    xs = rng.normal(size=(n + 1, nx))
    xs[:, 13:] = rng.uniform(300, 10000, (n + 1, 4))
    ws = rng.normal(size=(n, nw))
    ps = rng.normal(size=(n + 1, ocp.np))
    lin = Linearizer(ocp, compiled=True)
    ref = lin.evaluate(xs, ws, ps)
    pat = lin.patterns
    stage = StageLinearizer(ocp, compiled=True)
    assert stage.evaluate(xs, ws, ps)
    qp = stage.qp
    dx, dw = variable_scales(ocp)
    du = dw[:nu]
    close = dict(rtol=1e-12, atol=1e-9)
    w_lo, w_hi = ocp.input_bounds()
    x_lo, x_hi = ocp.state_bounds()
    for k in range(n):
        A = _dense(pat["A"], nx, nx, ref["A"][k])
        np.testing.assert_allclose(qp.A[k], A * dx[None, :] / dx[:, None], **close)
        B = _dense(pat["B"], nx, nu, ref["B"][k])
        np.testing.assert_allclose(qp.B[k], B * du[None, :] / dx[:, None], **close)
        np.testing.assert_allclose(qp.b[k], (ref["x_next"][k] - xs[k + 1]) / dx, **close)
        H = _dense(pat["H"], nx, nx, ref["H"][k])
        H = H + np.triu(H, 1).T
        np.testing.assert_allclose(qp.Q[k], H * np.outer(dx, dx), **close)
        np.testing.assert_allclose(qp.q[k], ref["g"][k] * dx, **close)
        Hx = _dense(pat["Hx"], nh, nx, ref["Hx"][k])
        Hw = _dense(pat["Hw"], nh, nw, ref["Hw"][k])
        np.testing.assert_allclose(qp.C[k], Hx * dx[None, :], **close)
        np.testing.assert_allclose(qp.D[k], Hw[:, :nu] * du[None, :], **close)
        expected = np.zeros((nh, ocp.ns))
        soft = np.flatnonzero(qp.sidx >= 0)
        expected[soft, qp.sidx[soft]] = -1.0
        np.testing.assert_array_equal(Hw[:, nu:], expected)
        np.testing.assert_allclose(qp.d[k], -ref["h"][k], **close)
        np.testing.assert_allclose(qp.lbu[k], (w_lo[:nu] - ws[k, :nu]) / du, **close)
        np.testing.assert_allclose(qp.ubu[k], (w_hi[:nu] - ws[k, :nu]) / du, **close)
        np.testing.assert_allclose(qp.lbs[k], -ws[k, nu:], **close)
        np.testing.assert_allclose(qp.lbx[k], (x_lo - xs[k + 1, qp.idxbx]) / dx[qp.idxbx], **close)
        np.testing.assert_allclose(qp.ubx[k], (x_hi - xs[k + 1, qp.idxbx]) / dx[qp.idxbx], **close)
    HN = _dense(pat["H"], nx, nx, ref["HN"])
    np.testing.assert_allclose(qp.Q[n], (HN + np.triu(HN, 1).T) * np.outer(dx, dx), **close)
    np.testing.assert_allclose(qp.q[n], ref["gN"] * dx, **close)
    # the sparse adapter: the same blocks at their rows and columns
    sparse = SparseQP(qp, stage.patterns)
    Px, Ax, q, lo, hi = sparse.assemble()
    Am = sparse.A_pattern.copy()
    Am.data = Ax
    Am = Am.toarray()
    Pm = sparse.P_pattern.copy()
    Pm.data = Px
    Pm = Pm.toarray()
    for k in range(n):
        r, c = sparse.r0[k], k * (nx + nw)
        np.testing.assert_array_equal(Am[r:r + nx, c:c + nx], qp.A[k])
        np.testing.assert_array_equal(Am[r:r + nx, c + nx:c + nx + nu], qp.B[k])
        np.testing.assert_array_equal(Am[r:r + nx, c + nx + nw:c + 2 * nx + nw], -np.eye(nx))
        np.testing.assert_array_equal(lo[r:r + nx], -qp.b[k])
        np.testing.assert_array_equal(Am[r + nx:r + nx + nh, c:c + nx], qp.C[k])
        np.testing.assert_array_equal(Am[r + nx:r + nx + nh, c + nx + nu:c + nx + nw], expected)
        np.testing.assert_array_equal(hi[r + nx:r + nx + nh], qp.d[k])
        np.testing.assert_array_equal(np.triu(Pm[c:c + nx, c:c + nx]), np.triu(qp.Q[k]))
        np.testing.assert_array_equal(np.diag(Pm)[c + nx:c + nx + nw], np.r_[qp.R[k], qp.Z[k]])
        np.testing.assert_array_equal(q[c:c + nw + nx], np.r_[qp.q[k], qp.r[k], qp.z[k]])
    # a NaN in the guess reaches the QP, and the one check in C sees it
    xs[2, 0] = np.nan
    assert not stage.evaluate(xs, ws, ps)
