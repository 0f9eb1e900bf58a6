"""The RTI step in one C call (controllers.glue.StepGlue.step) is prepare() then feedback(), to the bit."""

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401
from controllers import NMPCConfig, NMPCPolicy, RTIOptions
from controllers.build import compiler_available
from controllers.glue import format_e2, numpy_sum
from controllers.qp import QPStatus
from controllers.riccati import RiccatiSettings

pytestmark = pytest.mark.skipif(not compiler_available(), reason="the glue is compiled C (needs gcc)")

N = 20


def test_numpy_sum_is_np_add_reduce_to_the_bit():
    rng = np.random.default_rng(0)
    for n in [*range(1, 140), 255, 256, 257, 1000, 4099]:
        a = rng.standard_normal(n) * 10.0 ** rng.integers(-8, 8, n)
        assert numpy_sum(a) == np.add.reduce(a)  # the same rounding: the same pairwise order
    big = np.full(9, 1e308)  # finite entries whose sum overflows: the finiteness verdict is numpy's too
    with np.errstate(over="ignore"):
        assert numpy_sum(big) == np.add.reduce(big) == np.inf
    assert np.isnan(numpy_sum(np.array([1.0, np.inf, -np.inf])))
    with pytest.raises(ValueError, match="at least one"):
        numpy_sum(np.zeros(0))


def test_format_e2_is_python_format():
    rng = np.random.default_rng(1)
    values = [0.0, -0.0, 1.125, 1.135, 2.5e-3, 9.995, 9.9949999, 1e-300, 5e-324, 1e308, 123456.0,
              np.inf, -np.inf, np.nan, -np.nan]
    values += list(rng.standard_normal(2000) * 10.0 ** rng.integers(-300, 300, 2000))
    for v in values:
        assert format_e2(float(v)) == f"{float(v):.2e}"


def _pair(env_id: str, riccati: RiccatiSettings | None = None, accept: float = 5e-2):
    """Two identical policies; the second's QP call wrapped, which sends its steps through prepare and feedback."""
    env = gym.make(env_id)
    config = NMPCConfig(rti=RTIOptions(riccati=riccati or RiccatiSettings(), accept_primal_residual=accept))
    fused, split = (NMPCPolicy.from_env(env, config, horizon=N) for _ in range(2))
    calls = [0]
    bound = split.solver.backend._solve_c

    def interposed():
        calls[0] += 1
        return bound()

    split.solver.backend._solve_c = interposed
    return env, fused, split, calls


def _info(policy: NMPCPolicy) -> tuple:
    li = policy.last_info
    return (li["status"], li["accepted"], li["fallback"], li["plan_check"], li["qp_iterations"],
            li["primal_residual"], li["message"], li["predicted_states"].tobytes(), li["slacks"].tobytes(),
            li["control"].tobytes())


@pytest.mark.parametrize("env_id,riccati,accept", [("UAVPerception/FollowObstacles-v0", None, 5e-2),
                                                   # capped QPs: max_iterations, accepted or not by their residual
                                                   ("UAVPerception/Follow-v0", RiccatiSettings(max_iter=2), 1e-3)])
def test_fused_step_is_prepare_and_feedback_to_the_bit(env_id, riccati, accept):
    env, fused, split, calls = _pair(env_id, riccati, accept)
    obs, info = env.reset(seed=4)
    fused.reset(info)
    split.reset(info)
    statuses, steps = set(), 0
    for _ in range(40):
        a, _ = fused.predict(obs)
        b, _ = split.predict(obs)
        assert fused.solver.fused and not split.solver.fused
        assert np.array_equal(a, b) and _info(fused) == _info(split)
        assert np.array_equal(fused.solver.xs, split.solver.xs) and np.array_equal(fused.solver.ws, split.solver.ws)
        statuses.add((fused.last_info["status"], fused.last_info["accepted"]))
        steps += 1
        obs, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            break
    assert calls[0] >= steps  # the wrapper saw every QP of the split policy (and the first step's SQP iterations)
    if riccati is not None:
        assert ("max_iterations", True) in statuses and ("max_iterations", False) in statuses
    env.close()


def test_fused_step_on_a_non_finite_guess_is_the_split_one():
    env, fused, split, _ = _pair("UAVPerception/Follow-v0")
    obs, info = env.reset(seed=2)
    for policy in (fused, split):
        policy.reset(info)
        policy.predict(obs)
    x0 = fused.solver.xs[0].copy()
    for policy in (fused, split):
        policy.solver.ws[3, 0] = np.nan  # the linearisation is not finite: nothing is solved
    a, b = fused.solver.step(x0), split.solver.step(x0)
    assert fused.solver.fused and a.status is b.status is QPStatus.NON_FINITE and not a.accepted
    assert (a.message, a.qp_iterations, set(a.times)) == (b.message, b.qp_iterations, set(b.times))
    assert np.array_equal(fused.solver.xs, split.solver.xs)
    x0[2] = np.inf  # a non-finite x0 likewise
    fused.solver.ws[3, 0] = split.solver.ws[3, 0] = 0.0
    a, b = fused.solver.step(x0), split.solver.step(x0)
    assert a.status is b.status is QPStatus.NON_FINITE and a.message == b.message
    env.close()


def test_bind_outputs_refuses_out_of_range_arguments():
    env = gym.make("UAVPerception/Follow-v0")
    policy = NMPCPolicy.from_env(env, horizon=N)
    glue = policy.solver.glue
    with pytest.raises(ValueError, match="plan_from"):
        glue.bind_outputs(N + 1)
    with pytest.raises(ValueError, match="x0 must have shape"):
        glue.bind_outputs(1, None, np.zeros(3))
    env.close()
