"""The NMPC as the residual agent's base policy and as a benchmark policy."""

import numpy as np
import pytest

from controllers import NMPCPolicy, follower_view
from training.envs import make_env
from training.evaluate import evaluate
from training.residual import BasePolicy, ResidualWrapper, make_base_policy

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


@pytest.mark.slow
def test_view_weights_keep_the_target_in_view_longer_under_mismatch():
    """``nmpc_offset_free_view`` (w_tgt 40) against ``nmpc_offset_free`` (w_tgt 10) on a held-out
    FollowRandom-v0 scenario of the weight sweep: measured 1.000 against 0.861 of the steps in view."""
    env_id = "UAVPerception/FollowRandom-v0"
    env = make_env(env_id)
    view = make_base_policy("nmpc_offset_free_view", env)
    assert view.config.ocp.weights == follower_view() and view.config.ocp.model_error
    (plain,) = evaluate("nmpc_offset_free", [env_id], [104])
    (tuned,) = evaluate("nmpc_offset_free_view", [env_id], [104])
    assert plain.termination_reason == tuned.termination_reason == ""
    assert tuned.in_view_fraction > plain.in_view_fraction + 0.08
    assert tuned.fov_violation_steps < 0.5 * plain.fov_violation_steps


def test_view_weights_refuse_a_tracking_task():
    with pytest.raises(ValueError, match="tuned for the follow tasks"):
        make_base_policy("nmpc_offset_free_view", make_env("UAVPerception/TrackTrajectory-v0"))
