"""OCP terms: weight presets, option validation, finite values and Jacobians at degenerate points."""

import casadi as ca
import numpy as np
import pytest

from controllers.ocp import OCPOptions, PerceptionOCP
from controllers.weights import NMPCWeights, follower, get_weights, tracking
from uav_perception_env.camera import Camera
from uav_perception_env.presets import get_platform
from uav_perception_env.state import hover_state


def test_weight_presets_are_the_thesis_values():
    f = follower()
    assert (f.position, f.velocity, f.acceleration, f.target_distance, f.centering, f.centering_rate,
            f.fov_horizontal, f.fov_vertical, f.obstacle) == (0, 0.1, 0.1, 2, 10, 10, 1e3, 1e3, 1e4)
    t = tracking()
    assert (t.position, t.velocity, t.acceleration, t.target_distance, t.centering, t.centering_rate,
            t.fov_horizontal, t.fov_vertical, t.obstacle) == (1, 0.1, 0.005, 0, 10, 1, 1e3, 1e3, 1e4)
    assert get_weights("tracking") == t


@pytest.mark.parametrize("kwargs, name", [
    ({"horizon": 0}, "horizon"), ({"dt": -0.1}, "dt"), ({"obstacle_form": "cube"}, "obstacle_form"),
    ({"fov_form": "cone"}, "fov_form"), ({"weights": "aggressive"}, "weights"),
    ({"num_obstacles": -1}, "num_obstacles"), ({"max_tilt": 0.0}, "max_tilt"), ({"max_tilt": 3.5}, "max_tilt"),
])
def test_bad_options_name_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        OCPOptions(**kwargs)


def test_negative_weight_rejected():
    with pytest.raises(ValueError, match="obstacle"):
        NMPCWeights(0, 0, 0, 0, 0, 0, 0, 0, -1.0)


def _jacobian_functions(ocp):
    x, w, p = ocp.x, ocp.w, ocp.p
    z = ca.vertcat(x, w)
    exprs = [ocp.residual, ocp.constraints, ocp.x_next]
    exprs = ca.substitute(exprs, [ocp.c], [ca.DM(ocp.default_cost_parameters())])  # the built weights
    return ca.Function("chk", [x, w, p], [e for ex in exprs for e in (ex, ca.jacobian(ex, z))])


@pytest.mark.parametrize("fov_form", ["linear", "fraction"])
@pytest.mark.parametrize("obstacle_form", ["norm", "squared"])
def test_no_nan_at_degenerate_points(fov_form, obstacle_form):
    platform = get_platform("quad_x")
    cam = Camera()
    ocp = PerceptionOCP(platform, cam, OCPOptions(horizon=5, num_obstacles=1, fov_form=fov_form,
                                                  obstacle_form=obstacle_form))
    fun = _jacobian_functions(ocp)
    lay = ocp.params
    x = hover_state(platform, np.zeros(3))
    cam_origin = np.array(cam.offset)  # body = world at hover, yaw 0
    cases = {
        "target at the CoM": np.zeros(3),
        "target at the camera origin": cam_origin,
        "target in the camera's image plane (z^C = 0)": cam_origin + np.array([0.0, 0.7, 0.0]),
    }
    for label, tgt in cases.items():
        for gamma in (platform.hover_gamma, np.zeros(4), -np.ones(4)):
            xx = x.copy()
            xx[13:] = gamma
            p = np.zeros(ocp.np)
            p[lay.target_position] = tgt
            p[lay.obstacles] = xx[0:3]  # obstacle exactly at the vehicle
            p[lay.target_distance] = 1.0
            p[lay.d_min] = 0.5
            w = np.zeros(ocp.nw)
            for out in fun(xx, w, p):
                assert np.all(np.isfinite(np.asarray(ca.DM(out)))), (label, gamma)


def test_obstacle_constraint_norm_form_value():
    platform = get_platform("quad_x")
    ocp = PerceptionOCP(platform, Camera(), OCPOptions(horizon=5, num_obstacles=1))
    h = ocp.stage_functions()["h"]
    lay = ocp.params
    x = hover_state(platform, np.zeros(3))
    p = np.zeros(ocp.np)
    p[lay.target_position] = [3.0, 0.0, 0.0]
    p[lay.obstacles] = [0.0, 2.0, 0.0]
    p[lay.d_min] = 1.0
    w = np.zeros(ocp.nw)
    w[ocp.nu + 3] = 0.25  # obstacle slack
    vals = np.asarray(h(x, w, p)).ravel()
    # rows: 4 FoV, target, obstacle, ...; obstacle row is d_min - ||p - p_obs|| - s (eq. 4.15)
    assert vals[5] == pytest.approx(1.0 - 2.0 - 0.25, abs=1e-5)
    assert vals[4] == pytest.approx(1.0 - 3.0, abs=1e-5)
    # target straight ahead of the camera: both horizontal rows negative (eq. 4.19)
    assert vals[0] < 0 and vals[1] < 0


def test_tilt_limit_row_is_cos_max_tilt_minus_cos_tilt_of_the_next_state():
    """``max_tilt`` adds one slack and one row cos(max_tilt) - R_33(x_{i+1}) - s_tilt; ``None`` adds neither."""
    pf, cam = get_platform("quad_x"), Camera()
    plain = PerceptionOCP(pf, cam, OCPOptions(horizon=5))
    limited = PerceptionOCP(pf, cam, OCPOptions(horizon=5, max_tilt=np.radians(30)))
    assert limited.ns == plain.ns + 1 and limited.nh == plain.nh + 1
    assert limited.slack_names[-1] == "s_tilt" and limited.slack_names[:-1] == plain.slack_names
    x = hover_state(pf, position=(0.0, 0.0, 2.0))
    tilt = np.radians(40)
    x[3:7] = [np.cos(tilt / 2), np.sin(tilt / 2), 0.0, 0.0]  # 40 degrees about body x, at rest
    p = np.zeros(limited.np)
    h = limited.stage_functions()["h"]
    F = limited.stage_functions()["F"]
    w = np.zeros(limited.nw)
    x_next = np.asarray(F(x, w, p)).ravel()
    cos_next = 1 - 2 * (x_next[4] ** 2 + x_next[5] ** 2)
    row = float(h(x, w, p)[-1])
    np.testing.assert_allclose(row, np.cos(np.radians(30)) - cos_next, atol=1e-12)
    assert row > 0.09  # 40 degrees is past the 30-degree limit: the slack has to pay
    w[-1] = 0.5
    np.testing.assert_allclose(float(h(x, w, p)[-1]), row - 0.5, atol=1e-12)
    h_plain = plain.stage_functions()["h"]
    np.testing.assert_array_equal(np.asarray(h_plain(x, np.zeros(plain.nw), p)).ravel(),
                                  np.asarray(h(x, np.zeros(limited.nw), p)).ravel()[:-1])


def test_terminal_velocity_weight_is_the_terminal_nodes_w_v_only():
    """``NMPCWeights.terminal_velocity`` sets w_v of c_N (W_N, eq. 4.29); ``None`` is the thesis's W_N = W."""
    from controllers.weights import FOLLOWER_TERMINAL_VELOCITY, RUNTIME_WEIGHTS
    from uav_perception_env.errors import ConfigError

    ocp = PerceptionOCP(get_platform("quad_x"), Camera(), OCPOptions(horizon=5, num_obstacles=1))
    j = RUNTIME_WEIGHTS.index("velocity")
    c = ocp.cost_parameters(follower().with_changes(terminal_velocity=FOLLOWER_TERMINAL_VELOCITY))
    assert c[-1, j] == FOLLOWER_TERMINAL_VELOCITY and np.all(c[:-1, j] == follower().velocity)
    np.testing.assert_array_equal(np.delete(c, j, axis=1), np.delete(c[:1].repeat(6, 0), j, axis=1))
    thesis = ocp.cost_parameters(follower())
    assert np.all(thesis[:, j] == follower().velocity)
    assert follower().terminal_velocity is None and tracking().terminal_velocity is None
    x = ca.DM(hover_state(ocp.platform, np.zeros(3)))
    x[7] = 2.0  # v_x = 2 m/s, v~ = 0: W_N's velocity term is 1/2 w_v v_x^2 more with the terminal weight
    p = ca.DM(np.zeros(ocp.np))
    diff = float(ocp.terminal_cost(x, p, ca.DM(c[-1])) - ocp.terminal_cost(x, p, ca.DM(thesis[-1])))
    assert diff == pytest.approx(0.5 * (FOLLOWER_TERMINAL_VELOCITY - follower().velocity) * 4.0, rel=1e-12)
    with pytest.raises(ConfigError, match="terminal_velocity"):
        follower().with_changes(terminal_velocity=-1.0)
