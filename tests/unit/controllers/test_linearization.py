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
