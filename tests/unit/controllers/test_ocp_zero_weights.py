"""Zero weights (the perception terms off): the compiled QP equals CasADi's VM, and the plan is the physical one.

A zero weight makes rows of the residual, and so entries of the Gauss-Newton gradient g = J'r and of
the slack gradient, structural zeros. The generated C writes structural nonzeros only: before the
outputs were densified, the compiled stage QP held the distance term's gradient on omega_z, and the
perception-off NMPC flew away from the target (docs/nmpc.md, "Perception off").
"""

import casadi as ca
import numpy as np
import pytest

from controllers.codegen import compile_native
from controllers.linearization import Linearizer, StageLinearizer
from controllers.ocp import OCPOptions, PerceptionOCP
from controllers.rti import RTISolver
from controllers.weights import follower
from uav_perception_env.camera import Camera
from uav_perception_env.presets import get_platform
from uav_perception_env.state import RATE, hover_state

PERCEPTION_OFF = follower().with_changes(centering=0.0, centering_rate=0.0, fov_horizontal=0.0, fov_vertical=0.0)


def test_compile_native_refuses_a_sparse_output():
    x = ca.SX.sym("x", 3)
    fun = ca.Function("sparse_out", [x], [ca.vertcat(x[0], ca.SX(1, 1), x[2])])
    assert not fun.sparsity_out(0).is_dense()
    with pytest.raises(ValueError, match="sparse"):
        compile_native(fun)


def test_zero_weights_compiled_stage_qp_equals_the_virtual_machine():
    platform = get_platform("quad_x")
    weights = PERCEPTION_OFF.with_changes(control_regularisation=0.0)  # r = R u is then structurally zero too
    ocp = PerceptionOCP(platform, Camera(), OCPOptions(horizon=3, num_obstacles=1, weights=weights))
    rng = np.random.default_rng(0)
    xs = rng.normal(size=(4, ocp.nx))
    xs[:, 13:] = rng.uniform(300, 10000, (4, 4))
    ws = rng.normal(size=(3, ocp.nw))
    ps = rng.normal(size=(4, ocp.np))
    compiled, vm = StageLinearizer(ocp, compiled=True), StageLinearizer(ocp, compiled=False)
    assert compiled.compiled
    compiled.evaluate(xs, ws, ps)
    vm.evaluate(xs, ws, ps)
    for name in compiled.qp.FIELDS:
        np.testing.assert_allclose(getattr(compiled.qp, name), getattr(vm.qp, name), rtol=1e-12, atol=1e-12,
                                   err_msg=name)
    assert np.all(compiled.qp.q[:, RATE] == 0.0)  # no output term reads omega with the rate weight 0
    a = {k: np.array(v, copy=True) for k, v in Linearizer(ocp, compiled=True).evaluate(xs, ws, ps).items()}
    b = Linearizer(ocp, compiled=False).evaluate(xs, ws, ps)
    for key in a:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=1e-12, err_msg=key)


def test_perception_off_plan_towards_a_target_ahead_stays_in_its_vertical_plane():
    # Hover at the origin, the target 4 m ahead on +x at the same height, desired distance 1 m: the
    # problem is symmetric about the x-z plane and strictly convex in the inputs, so the plan has no
    # roll, no yaw and flies towards the target. With the gradient misplaced it rolled and yawed
    # (|omega_x| 1 rad/s, |omega_z| 0.26 rad/s) and the third SQP iteration was primal infeasible.
    platform = get_platform("quad_x")
    ocp = PerceptionOCP(platform, Camera(), OCPOptions(horizon=20, num_obstacles=0, weights=PERCEPTION_OFF))
    solver = RTISolver(ocp)
    lay = ocp.params
    ps = np.zeros((21, ocp.np))
    ps[:, lay.target_position] = (4.0, 0.0, 1.0)
    ps[:, lay.reference_position] = (0.0, 0.0, 1.0)
    ps[:, lay.target_distance] = 1.0
    ps[:, lay.d_min] = 0.5
    x0 = hover_state(platform, np.array([0.0, 0.0, 1.0]))
    solver.set_parameters(ps)
    solver.initialize(x0)
    cost_hover = solver.objective()
    info = solver.solve(x0, max_iterations=15, tolerance=1e-6)
    assert info.accepted and info.step_norm < 1e-6
    assert solver.objective() < cost_hover
    xs = solver.xs
    assert np.max(np.abs(xs[:, RATE.start])) < 1e-6 and np.max(np.abs(xs[:, RATE.start + 2])) < 1e-6
    assert np.max(np.abs(xs[:, 1])) < 1e-6  # no lateral motion
    assert xs[-1, 7] > 0.03  # towards the target (0.067 m/s after 0.3 s)
