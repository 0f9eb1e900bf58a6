"""The per-step glue in C (controllers.glue) computes what the numpy code computes, to the bit."""

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401
from controllers import NMPCConfig, NMPCPolicy, RTIOptions
from controllers.build import compiler_available
from controllers.glue import ActionGlue, ObservationGlue
from controllers.ocp import ParameterLayout
from controllers.plan_check import PlanCheck
from controllers.prediction import horizon_parameters, unpack
from controllers.qp import QPStatus
from uav_perception_env.presets import quad_x

pytestmark = pytest.mark.skipif(not compiler_available(), reason="the glue is compiled C (needs gcc)")

N, DT = 20, 0.015


def _observations(env_id: str, count: int, seed: int):
    """Observations of a short rollout, then perturbed: scaled quaternions, random obstacle masks and motions."""
    env = gym.make(env_id)
    layout = env.unwrapped.observation_layout
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        obs, *_ = env.step(rng.uniform(-0.2, 0.2, 4).astype(np.float32))
        o = obs.copy()
        sl = layout.slices
        o[sl["quaternion"]] *= rng.choice([1e-13, 0.7, 1.0, 3.0])
        if layout.max_obstacles and i % 2:
            o[sl["obstacle_mask"]] = rng.integers(0, 2, layout.max_obstacles)
            o[sl["obstacle_velocities"]] = rng.normal(size=3 * layout.max_obstacles)
        o[sl["target_velocity"]] = rng.normal(size=3) * rng.choice([0.0, 1.0, 10.0])
        out.append(o.astype(obs.dtype))
    env.close()
    return layout, out


@pytest.mark.parametrize("env_id,extra_slots", [("UAVPerception/FollowObstacles-v0", 0),
                                                ("UAVPerception/FollowObstacles-v0", 2),
                                                ("UAVPerception/Follow-v0", 1)])
def test_observe_is_own_state_and_horizon_parameters_to_the_bit(env_id, extra_slots):
    layout, observations = _observations(env_id, 30, seed=3)
    params = ParameterLayout(layout.max_obstacles + extra_slots)
    ps, xs = np.zeros((N + 1, params.size)), np.zeros((N + 1, 13 + layout.num_rotors))
    glue = ObservationGlue(layout, params, N, DT, ps, xs, plan_from=N // 2)
    rng = np.random.default_rng(4)
    for i, obs in enumerate(observations):
        d_target, d_min = rng.uniform(0.5, 5.0), rng.uniform(0.1, 1.0)
        model_error = rng.normal(size=params.model_error.stop - params.model_error.start) if i % 3 else None
        assert not glue.load(obs)  # no reference preview on the follow tasks
        x0 = glue.observe(True, d_target, d_min, model_error)
        assert np.array_equal(x0, layout.own_state(obs))
        want = horizon_parameters(unpack(layout, obs), params, N, DT, d_target=d_target, d_min=d_min,
                                  model_error=model_error)
        assert np.array_equal(ps, want)
    ps[:] = -1.0
    glue.observe(False)  # x_0 alone: the parameters are left as they are
    assert np.all(ps == -1.0)
    with pytest.raises(ValueError, match="shape"):
        glue.load(observations[0][:-1])


@pytest.mark.parametrize("which", ["plan", "state", "recovered"])
def test_peaks_give_the_verdict_of_the_numpy_envelope(which):
    pf = quad_x()
    envelope = getattr(PlanCheck(), which)
    layout, _ = _observations("UAVPerception/Follow-v0", 1, seed=0)
    ps, xs = np.zeros((N + 1, ParameterLayout(0).size)), np.zeros((N + 1, 17))
    glue = ObservationGlue(layout, ParameterLayout(0), N, DT, ps, xs, plan_from=N // 2)
    rng = np.random.default_rng(5)
    verdicts = set()
    for i in range(1500):
        xs[:] = rng.normal(size=xs.shape) * rng.choice([0.01, 0.1, 1.0, 5.0, 20.0])
        xs[:, 3:7] = rng.normal(size=(N + 1, 4)) * rng.choice([1e-7, 1.0, 3.0])
        if i % 4 == 0:  # near level: inside every envelope unless too fast
            xs[:, 3:7] = [1.0, 0.0, 0.0, 0.0] + 0.01 * rng.normal(size=(N + 1, 4))
        if i % 30 == 0:
            xs[rng.integers(N // 2, N + 1), rng.integers(17)] = rng.choice([np.nan, np.inf, -np.inf])
        got = envelope.verdict(pf, glue.plan_peaks())
        assert got == envelope.violation(pf, xs[N // 2:])
        glue.x0[:] = xs[-1]
        assert envelope.verdict(pf, glue.state_peaks()) == envelope.violation(pf, xs[-1])
        verdicts.add(got.split(" ")[0])
    assert {"", "non-finite", "speed", "body", "tilt"} <= verdicts  # every branch was taken


def _rollout(env_id: str, glue: bool, steps: int, **config) -> tuple[NMPCPolicy, list, list, list]:
    env = gym.make(env_id)
    policy = NMPCPolicy.from_env(env, NMPCConfig(rti=RTIOptions(glue=glue), **config), horizon=N)
    obs, info = env.reset(seed=7)
    policy.reset(info)
    actions, plans, params = [], [], []
    for _ in range(steps):
        action, _ = policy.predict(obs)
        actions.append(action)
        plans.append(policy.last_info["predicted_states"])
        params.append(policy.last_info["parameters"])
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    env.close()
    return policy, actions, plans, params


@pytest.mark.slow
@pytest.mark.parametrize("env_id,config", [("UAVPerception/FollowObstacles-v0", {}),
                                           ("UAVPerception/FollowObstaclesRandom-v0", {"disturbance_observer": True}),
                                           # the parameters from the numpy code (a reference path, known paths)
                                           ("UAVPerception/TrackTrajectory-v0", {"prediction": "known"})])
def test_closed_loop_with_the_glue_is_the_numpy_one_to_the_bit(env_id, config):
    fast, *with_glue = _rollout(env_id, True, 60, **config)
    slow, *without = _rollout(env_id, False, 60, **config)
    assert fast._glue is not None and fast.solver.glue is not None
    assert slow._glue is None and slow.solver.glue is None
    for a, b in zip(with_glue, without, strict=True):
        assert len(a) == len(b) == 60
        assert all(np.array_equal(u, v) for u, v in zip(a, b, strict=True))


def test_non_finite_solution_and_model_step_leave_the_guess_as_the_numpy_code_does():
    fast, *_ = _rollout("UAVPerception/Follow-v0", True, 3)
    slow, *_ = _rollout("UAVPerception/Follow-v0", False, 3)
    for policy in (fast, slow):
        assert np.array_equal(policy.solver.xs, fast.solver.xs)
    guess = fast.solver.xs.copy(), fast.solver.ws.copy()
    fast.solver.backend.solution_parts[0][5] = np.nan
    assert fast.solver.glue.apply() is None  # not finite: nothing applied
    assert np.array_equal(fast.solver.xs, guess[0]) and np.array_equal(fast.solver.ws, guess[1])
    for policy in (fast, slow):  # u_{N-1} not finite: x_N is x_{N-1}, not a NaN
        policy.solver.ws[-1, 0] = np.nan
        policy.solver.shift()
    assert np.array_equal(fast.solver.xs, slow.solver.xs) and np.array_equal(fast.solver.ws, slow.solver.ws,
                                                                            equal_nan=True)
    assert np.array_equal(fast.solver.xs[-1], fast.solver.xs[-2])



@pytest.mark.parametrize("mode", ["rate", "acceleration"])
def test_action_glue_is_the_numpy_action_to_the_bit(mode):
    pf, period = quad_x(), 0.015
    glue = ActionGlue(pf, mode, period)
    # NMPCPolicy._action's numpy code on a stand-in policy without the glue (u_0 finite: no hover case)
    numpy_policy = SimpleNamespace(platform=pf, config=SimpleNamespace(action_mode=mode, control_period=period),
                                   _action_glue=None)
    rng = np.random.default_rng(5)
    x0 = np.zeros(13 + pf.num_rotors)
    for i in range(3000):
        omega = rng.uniform(0.5 * pf.omega_min, 1.2 * pf.omega_max, pf.num_rotors)
        x0[13:] = omega**2 * rng.choice([1.0, -1.0], pf.num_rotors, p=[0.9, 0.1])  # a negative gamma: clipped at 0
        u0 = rng.normal(size=pf.num_rotors) * rng.choice([10.0, 1e3, 1e5])  # inside, near and beyond the bounds
        if i % 7 == 0:
            u0[rng.integers(pf.num_rotors)] = (pf.omega_max**2 - x0[13]) / period  # exactly at omega_max
        want = NMPCPolicy._action(numpy_policy, u0, x0)
        got = glue(u0, x0)
        assert got.dtype == np.float32 and np.array_equal(got, want)
    u0[1] = np.nan  # not finite: the policy's hover case, left to the numpy code
    assert glue(u0, x0) is None
    with pytest.raises(ValueError, match="action_mode"):
        ActionGlue(pf, "thrust", period)


def test_feedback_on_the_solver_buffers_rejects_a_non_finite_or_inaccurate_solution():
    policy, *_ = _rollout("UAVPerception/Follow-v0", True, 3)
    solver, backend = policy.solver, policy.solver.backend
    x0 = solver.xs[0] + 0.01
    info = backend._info
    for code, residual, nan, want in ((0, 0.0, True, QPStatus.NON_FINITE),  # solved, but a NaN in the solution
                                      (1, 1.0, False, QPStatus.MAX_ITERATIONS),  # capped, residual above 5e-2
                                      (1, 1e-3, False, QPStatus.MAX_ITERATIONS)):  # capped, residual accepted
        guess = solver.xs.copy(), solver.ws.copy()

        def fake(code=code, residual=residual, nan=nan):
            info[1], info[2], info[3] = 30, 1e-3, residual
            backend.solution_parts[0][:] = np.nan if nan else 0.0
            backend.solution_parts[1][:] = 0.0
            backend.solution_parts[2][:] = 0.0
            return code

        backend._solve_c = fake
        solver.prepare()
        step = solver.feedback(x0)
        assert step.status is want and step.qp_iterations == 30 and step.primal_residual == residual
        assert step.accepted == (residual < 5e-2 and not nan)
        assert np.array_equal(solver.xs, guess[0]) and np.array_equal(solver.ws, guess[1])  # a zero step or none
        assert step.accepted == np.isfinite(step.step_norm)
