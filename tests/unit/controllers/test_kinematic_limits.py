"""Speed and body-rate limits: soft rows keep the QP feasible when a disturbance pushes the state past them."""

import casadi as ca
import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401
from controllers import NMPCPolicy, OCPOptions, PerceptionOCP
from uav_perception_env.camera import Camera
from uav_perception_env.presets import get_platform
from uav_perception_env.state import RATE, VEL


def test_soft_rows_bound_the_next_state_and_take_their_slack():
    """Rows |v_j(x_1)| / v_max - 1 <= s_v and |omega_j(x_1)| / omega_max - 1 <= s_omega on x_1 = F(x_0, u_0)."""
    pf = get_platform("quad_x")
    ocp = PerceptionOCP(pf, Camera(), OCPOptions())
    assert ocp.slack_names[-2:] == ("s_speed", "s_body_rate")
    assert set(ocp.state_bound_indices) == set(range(13, ocp.nx))  # only the rotor rates stay hard boxes
    h = ca.Function("h", [ocp.x, ocp.w, ocp.p], [ocp.constraints])
    f = ocp.stage_functions()["F"]
    x = np.zeros(ocp.nx)
    x[3] = 1.0
    x[VEL] = [12.0, 0.0, -3.0]
    x[RATE] = [0.0, -1.5, 0.2]
    x[13:] = pf.hover_gamma
    w = np.zeros(ocp.nw)
    w[-2:] = [0.1, 0.25]
    x1 = np.asarray(f(x, w, np.zeros(ocp.np))).ravel()
    rows = np.asarray(h(x, w, np.zeros(ocp.np))).ravel()[-12:]
    v, om = x1[VEL] / pf.max_speed, x1[RATE] / pf.max_body_rate
    np.testing.assert_allclose(rows, np.r_[v - 1.1, -v - 1.1, om - 1.25, -om - 1.25], atol=1e-12)


@pytest.mark.parametrize("form", ["soft", "hard"])
def test_measured_body_rate_past_the_limit(form):
    """x0 with |omega_y| = 1.3 rad/s > 1 rad/s: the hard boxes on x_1 cannot be met (omega_1 is fixed by x0
    to first order), so the QP fails and the controller falls back; the soft rows solve it with a slack."""
    env = gym.make("UAVPerception/Follow-v0")
    policy = NMPCPolicy.from_env(env, kinematic_constraints=form)
    obs, info = env.reset(seed=0)
    policy.reset(info)
    for _ in range(3):
        action, _ = policy.predict(obs)
        obs, *_ = env.step(action)
    obs = obs.copy()
    obs[env.unwrapped.observation_layout.slices["body_rates"]] = [0.0, 1.3, 0.0]
    policy.predict(obs)
    li = policy.last_info
    if form == "soft":
        assert li["accepted"] and li["fallback"] == "none"
        assert li["slacks"][0, -1] > 0.3  # the body-rate slack of stage 0 takes the excess
        assert np.all(np.abs(li["predicted_states"][-1, RATE]) <= 1.01 * env.unwrapped.platform.max_body_rate)
    else:
        assert not li["accepted"] and li["fallback"] != "none"
