"""Runtime weights (cost parameters c_i): a change equals a freshly built NMPC, per stage, validated, no codegen."""

from dataclasses import replace

import casadi as ca
import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401  (registers the ids)
from controllers import NMPCConfig, NMPCPolicy, OCPOptions
from controllers.ipopt import IpoptOCPSolver
from controllers.ocp import OUTPUT_WEIGHT_NAMES, PerceptionOCP
from controllers.rti import RTISolver
from controllers.weights import RUNTIME_WEIGHTS, follower, follower_view
from uav_perception_env.camera import Camera
from uav_perception_env.errors import ConfigError
from uav_perception_env.presets import get_platform
from uav_perception_env.state import hover_state

HORIZON = 10
OTHER = follower().with_changes(target_distance=5.0, centering=3.0, centering_rate=0.5, velocity=0.7,
                                fov_horizontal=2e2, fov_vertical=4e3, obstacle=3e3)


def _ocp(weights=None):
    return PerceptionOCP(get_platform("quad_x"), Camera(),
                         OCPOptions(horizon=HORIZON, num_obstacles=1, weights=weights or follower()))


def _guess(ocp, seed=0):
    rng = np.random.default_rng(seed)
    xs = np.tile(hover_state(ocp.platform, np.zeros(3)), (HORIZON + 1, 1))
    xs += 0.05 * rng.normal(size=(HORIZON + 1, ocp.nx))
    xs[:, 13:] = ocp.platform.hover_gamma * (1.0 + 0.05 * rng.normal(size=(HORIZON + 1, ocp.nu)))
    ws = np.abs(rng.normal(size=(HORIZON, ocp.nw)))
    lay = ocp.params
    ps = np.zeros((HORIZON + 1, ocp.np))
    ps[:, lay.target_position] = [2.0, 0.5, 0.3]
    ps[:, lay.target_velocity] = [0.3, -0.2, 0.0]
    ps[:, lay.obstacles] = [0.3, 0.6, 0.0]
    ps[:, lay.target_distance] = 1.5
    ps[:, lay.d_min] = 1.0
    return xs, ws, ps


def _stage_qp(solver, xs, ws, ps):
    solver.xs[:], solver.ws[:] = xs, ws
    solver.set_parameters(ps)
    solver.prepare()
    return solver.stage.qp.data.copy()


def test_changed_weights_give_the_qp_and_step_of_a_solver_built_with_them():
    xs, ws, ps = _guess(_ocp())
    changed, fresh = RTISolver(_ocp(follower())), RTISolver(_ocp(OTHER))
    before = _stage_qp(changed, xs, ws, ps)
    changed.set_cost_parameters(OTHER)
    after, reference = _stage_qp(changed, xs, ws, ps), _stage_qp(fresh, xs, ws, ps)
    assert not np.allclose(before, reference)
    np.testing.assert_allclose(after, reference, rtol=1e-13, atol=1e-13)
    x0 = xs[0] + 0.01
    a, b = changed.feedback(x0), fresh.feedback(x0)
    assert a.accepted and b.accepted
    np.testing.assert_allclose(changed.ws, fresh.ws, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(changed.objective(), fresh.objective(), rtol=1e-12)


def test_per_stage_weights_give_each_stage_the_qp_of_its_weights():
    xs, ws, ps = _guess(_ocp(), seed=1)
    sets = (follower(), OTHER)
    refs = [_stage_qp(RTISolver(_ocp(w)), xs, ws, ps) for w in sets]
    solver = RTISolver(_ocp())
    cs = np.array([_ocp().cost_parameters(sets[k % 2])[k] for k in range(HORIZON + 1)])  # W_N's w_v included
    solver.set_cost_parameters(cs)
    np.testing.assert_array_equal(solver.cost_parameters, cs)
    _stage_qp(solver, xs, ws, ps)
    qp, ref_qps = solver.stage.qp, [RTISolver(_ocp(w)).stage.qp for w in sets]
    for ref_qp, data in zip(ref_qps, refs, strict=True):
        ref_qp.data[:] = data
    for k in range(HORIZON + 1):
        ref = ref_qps[k % 2]
        fields = ("Q", "q") if k == HORIZON else ("Q", "q", "R", "r", "Z", "z", "A", "C", "d")
        for name in fields:
            np.testing.assert_allclose(getattr(qp, name)[k], getattr(ref, name)[k], rtol=1e-13, atol=1e-13,
                                       err_msg=f"{name}[{k}]")


def test_cost_is_the_weighted_output_error_with_the_runtime_weights():
    """1/2 sum_j W_j (eta_j - eta~_j)^2 + 1/2 sum w_s s^2 (eq. 4.29): each runtime weight on its own rows."""
    ocp = _ocp()
    xs, ws, ps = _guess(ocp, seed=2)
    rng = np.random.default_rng(3)
    cs = rng.uniform(0.1, 10.0, (HORIZON + 1, ocp.nc))
    solver = RTISolver(ocp)
    solver.set_cost_parameters(cs)
    solver.xs[:], solver.ws[:] = xs, ws
    solver.set_parameters(ps)
    lin = solver.linearizer.evaluate(xs, ws, ps)
    err = ca.Function("e", [ocp.x, ocp.p], [ocp.output(ocp.x, ocp.p) - ocp.output_reference(ocp.p)])
    fixed = ocp.weights
    names = ocp.slack_weight_names
    reg = fixed.control_regularisation / ocp.options.control_scale**2
    for k in range(HORIZON + 1):
        weight = {n: cs[k, RUNTIME_WEIGHTS.index(n)] if n in RUNTIME_WEIGHTS else getattr(fixed, n)
                  for n in set(OUTPUT_WEIGHT_NAMES) | set(names)}
        e = np.asarray(err(xs[k], ps[k])).ravel()
        expected = 0.5 * sum(weight[n] * e[j] ** 2 for j, n in enumerate(OUTPUT_WEIGHT_NAMES))
        if k == HORIZON:
            np.testing.assert_allclose(lin["costN"], expected, rtol=1e-12)
            continue
        s = ws[k, ocp.nu:]
        expected += 0.5 * sum(weight[n] * s[j] ** 2 for j, n in enumerate(names))
        expected += 0.5 * reg * np.sum(ws[k, : ocp.nu] ** 2)
        np.testing.assert_allclose(lin["cost"][k], expected, rtol=1e-12)


def test_ipopt_with_cost_parameters_equals_ipopt_built_with_those_weights():
    ocp_a, ocp_b = _ocp(follower()), _ocp(OTHER)
    xs, ws, ps = _guess(ocp_a, seed=4)
    x0 = xs[0]
    a = IpoptOCPSolver(ocp_a, max_iter=30).solve(x0, ps, xs, ws, cost_parameters=OTHER)
    b = IpoptOCPSolver(ocp_b, max_iter=30).solve(x0, ps, xs, ws)
    assert a.iterations == b.iterations
    np.testing.assert_allclose(a.objective, b.objective, rtol=1e-10)
    np.testing.assert_allclose(a.ws, b.ws, rtol=1e-8, atol=1e-6)


@pytest.mark.parametrize(("value", "match"), [
    (np.r_[np.ones(6), -1.0], "'obstacle' at stage 0"),
    (np.r_[1.0, np.nan, np.ones(5)], "'centering' at stage 0"),
    (np.where(np.arange(HORIZON + 1)[:, None] == 4, -2.0, np.ones((HORIZON + 1, 7))), "'target_distance' at stage 4"),
    (np.ones(6), r"shape \(7,\) or \(11, 7\)"),
    (follower().with_changes(position=1.0), "NMPCWeights.position is compiled"),
    (follower().with_changes(kinematic=1.0), "NMPCWeights.kinematic is compiled"),
])
def test_bad_cost_parameters_name_the_parameter(value, match):
    solver = RTISolver(_ocp())
    before = solver.cost_parameters
    with pytest.raises((ConfigError, ValueError), match=match):
        solver.set_cost_parameters(value)
    np.testing.assert_array_equal(solver.cost_parameters, before)


def _env():
    return gym.make("UAVPerception/FollowRandom-v0")


def _rollout(policy, env, steps, scenario_change=None):
    obs, info = env.reset(seed=100)
    info = dict(info)
    if scenario_change:
        info["scenario"] = replace(info["scenario"], **scenario_change)
    policy.reset(info)
    actions = []
    for _ in range(steps):
        action, _ = policy.predict(obs)
        actions.append(action)
        obs, *_ = env.step(action)
    return np.array(actions)


def test_policy_set_weights_flies_like_a_fresh_policy_with_those_weights_and_distance():
    env = _env()
    config = NMPCConfig(disturbance_observer=True)
    changed = NMPCPolicy.from_env(env, config, weights=follower_view())
    changed.set_weights(OTHER, target_distance=1.4)
    fresh = NMPCPolicy.from_env(env, config, weights=OTHER)
    a = _rollout(changed, env, 30)
    b = _rollout(fresh, env, 30, scenario_change={"d_target": 1.4})
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)
    assert np.all(changed.last_info["parameters"][:, changed.ocp.params.target_distance] == 1.4)
    base = _rollout(NMPCPolicy.from_env(env, config, weights=follower_view()), env, 30)
    assert np.max(np.abs(a - base)) > 1e-3


def test_set_weights_compiles_nothing(monkeypatch):
    env = _env()
    policy = NMPCPolicy.from_env(env, weights=follower_view())
    obs, info = env.reset(seed=101)
    policy.reset(info)
    policy.predict(obs)
    native = policy.solver.stage._native

    def refuse(*args, **kwargs):
        raise AssertionError("code generation on a weight change")

    monkeypatch.setattr("controllers.codegen.compiled_library", refuse)
    monkeypatch.setattr("controllers.build.compile_shared", refuse)
    monkeypatch.setattr("controllers.linearization.compile_native", refuse)
    cs = np.tile(policy.ocp.default_cost_parameters(), (HORIZON * 5 + 1, 1))
    cs[25:, RUNTIME_WEIGHTS.index("centering")] = 5.0
    policy.set_weights(cs, target_distance=np.linspace(1.0, 2.0, 51))
    for _ in range(3):
        obs, *_ = env.step(policy.predict(obs)[0])
    assert policy.last_info["accepted"] and policy.solver.stage._native is native
    np.testing.assert_array_equal(policy.solver.cost_parameters, cs)


@pytest.mark.parametrize(("distance", "match"), [(0.0, "target_distance"), (np.ones(3), "target_distance"),
                                                 (np.nan, "target_distance")])
def test_policy_bad_target_distance_is_refused(distance, match):
    policy = NMPCPolicy.from_env(_env(), weights=follower_view())
    with pytest.raises(ConfigError, match=match):
        policy.set_weights(follower_view(), target_distance=distance)
