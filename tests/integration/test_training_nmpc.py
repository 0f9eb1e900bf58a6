"""The NMPC as the residual agent's base policy and as a benchmark policy."""

import numpy as np

from controllers import NMPCPolicy
from training.envs import make_env
from training.evaluate import evaluate
from training.residual import BasePolicy, ResidualWrapper

ENV_ID = "UAVPerception/FollowObstaclesRandom-v0"
STEPS = 40


def test_zero_correction_reproduces_the_nmpc_rollout():
    ref_env = make_env(ENV_ID)
    nmpc = NMPCPolicy.from_env(ref_env)
    assert isinstance(nmpc, BasePolicy)
    obs, info = ref_env.reset(seed=2)
    nmpc.reset(info)
    actions = []
    for _ in range(STEPS):
        a, _ = nmpc.predict(obs)
        actions.append(np.asarray(a, np.float32))
        obs, *_ = ref_env.step(a)
    env = make_env(ENV_ID)
    wrapped = ResidualWrapper(env, NMPCPolicy.from_env(env))
    obs, _ = wrapped.reset(seed=2)
    for t in range(STEPS):
        obs, _, term, trunc, info = wrapped.step(np.zeros(env.action_space.shape, np.float32))
        np.testing.assert_array_equal(info["residual_action"], actions[t])
        assert not (term or trunc)


def test_nmpc_runs_through_the_evaluation_path():
    (m,) = evaluate("nmpc", [ENV_ID], [0], max_steps=STEPS)
    assert m.policy == "nmpc" and m.steps == STEPS and m.compute_ms > 0
    assert m.termination_reason == "" and m.in_view_fraction > 0.9
