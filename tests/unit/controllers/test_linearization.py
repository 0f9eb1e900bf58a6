"""The gcc-compiled linearisation equals CasADi's virtual machine; the QP pattern is fixed."""

import numpy as np

from controllers.linearization import Linearizer
from controllers.ocp import OCPOptions, PerceptionOCP
from controllers.qp_structure import SparseQP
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
    qp = SparseQP(ocp, compiled)
    p1 = qp.assemble(a, xs, ws)
    pattern_a, pattern_p = qp.A_pattern.indices.copy(), qp.P_pattern.indices.copy()
    p2 = qp.assemble(compiled.evaluate(xs * 1.1, ws, ps), xs * 1.1, ws)
    assert p1[0].shape == p2[0].shape and p1[1].shape == p2[1].shape
    assert np.array_equal(pattern_a, qp.A_pattern.indices) and np.array_equal(pattern_p, qp.P_pattern.indices)


def test_stage_qp_equals_the_sparse_qp_block_by_block():
    from controllers.linearization import StageLinearizer

    platform = get_platform("quad_x")
    ocp = PerceptionOCP(platform, Camera(), OCPOptions(horizon=5, num_obstacles=1, kinematic_constraints="hard"))
    rng = np.random.default_rng(1)
    n, nx, nu, nh = 5, ocp.nx, ocp.nu, ocp.nh
    xs = rng.normal(size=(n + 1, nx))
    xs[:, 13:] = rng.uniform(300, 10000, (n + 1, 4))
    ws = rng.normal(size=(n, ocp.nw))
    ps = rng.normal(size=(n + 1, ocp.np))
    lin = Linearizer(ocp, compiled=True)
    sparse = SparseQP(ocp, lin)
    Px, Ax, q, lo, hi = sparse.assemble(lin.evaluate(xs, ws, ps), xs, ws)
    A = sparse.A_pattern.copy()
    A.data = Ax
    A = A.toarray()
    P = sparse.P_pattern.copy()
    P.data = Px
    P = P.toarray()
    P = P + np.triu(P, 1).T
    stage = StageLinearizer(ocp, compiled=True)
    assert stage.evaluate(xs, ws, ps)
    qp = stage.qp
    close = dict(rtol=1e-12, atol=1e-9)
    for k in range(n):
        r, c = sparse.r0[k], k * (nx + ocp.nw)
        np.testing.assert_allclose(qp.A[k], A[r:r + nx, c:c + nx], **close)
        np.testing.assert_allclose(qp.B[k], A[r:r + nx, c + nx:c + nx + nu], **close)
        np.testing.assert_allclose(qp.b[k], -lo[r:r + nx], **close)
        np.testing.assert_allclose(qp.C[k], A[r + nx:r + nx + nh, c:c + nx], **close)
        np.testing.assert_allclose(qp.D[k], A[r + nx:r + nx + nh, c + nx:c + nx + nu], **close)
        np.testing.assert_allclose(qp.d[k], hi[r + nx:r + nx + nh], **close)
        slack = A[r + nx:r + nx + nh, c + nx + nu:c + nx + ocp.nw]
        expected = np.zeros_like(slack)
        rows = np.flatnonzero(qp.sidx >= 0)
        expected[rows, qp.sidx[rows]] = -1.0
        np.testing.assert_array_equal(slack, expected)
        np.testing.assert_allclose(qp.Q[k], P[c:c + nx, c:c + nx], **close)
        np.testing.assert_allclose(qp.R[k], np.diag(P)[c + nx:c + nx + nu], **close)
        np.testing.assert_allclose(qp.Z[k], np.diag(P)[c + nx + nu:c + nx + ocp.nw], **close)
        np.testing.assert_allclose(qp.q[k], q[c:c + nx], **close)
        np.testing.assert_allclose(qp.r[k], q[c + nx:c + nx + nu], **close)
        rb = r + nx + nh
        coef_u = np.diag(A[rb:rb + nu, c + nx:c + nx + nu])
        np.testing.assert_allclose(qp.lbu[k], lo[rb:rb + nu] / coef_u, **close)
        np.testing.assert_allclose(qp.ubu[k], hi[rb:rb + nu] / coef_u, **close)
        rx = rb + ocp.nw
        coef_x = A[rx:rx + qp.nbx, c + nx + ocp.nw + qp.idxbx].diagonal()
        np.testing.assert_allclose(qp.lbx[k], lo[rx:rx + qp.nbx] / coef_x, **close)
        np.testing.assert_allclose(qp.ubx[k], hi[rx:rx + qp.nbx] / coef_x, **close)
    c = n * (nx + ocp.nw)
    np.testing.assert_allclose(qp.Q[n], P[c:c + nx, c:c + nx], **close)
    np.testing.assert_allclose(qp.q[n], q[c:c + nx], **close)
    # a NaN in the guess reaches the QP, and the one check in C sees it
    xs[2, 0] = np.nan
    assert not stage.evaluate(xs, ws, ps)
