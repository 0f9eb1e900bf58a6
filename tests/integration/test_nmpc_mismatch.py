"""The thesis NMPC under model mismatch: the plan check and the recover rung keep a diverging episode alive.

FollowObstaclesRandom-v0, scenario seed 15 (plant thrust / weight 1.14 times the model's, inertia
1.16 times): every QP reports ``solved`` while the plan diverges. Before the episode started at the
perturbed plant's hover rate (issue 11), the UAV left the arena at step ~375 without the plan check;
from that start it no longer leaves, but from step ~210 the plan still goes past the flyable envelope
while its QP reports ``solved``, and the check is what sees it.
"""

import functools
from dataclasses import replace

import gymnasium as gym
import pytest

import uav_perception_env  # noqa: F401
from controllers import NMPCConfig, NMPCPolicy
from controllers.plan_check import PlanCheck

ENV_ID = "UAVPerception/FollowObstaclesRandom-v0"


@functools.lru_cache(maxsize=2)  # one episode serves both tests
def run(seed: int, plan_check: bool) -> tuple[bool, str, list[str], list[str]]:
    env = gym.make(ENV_ID)
    policy = NMPCPolicy.from_env(env, NMPCConfig(plan_check=replace(PlanCheck(), enabled=plan_check)))
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    rungs, statuses = [], []
    while True:
        action, _ = policy.predict(obs)
        rungs.append(policy.last_info["fallback"])
        statuses.append(policy.last_info["status"])
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            env.close()
            return terminated, info.get("termination_reason", ""), rungs, statuses


@pytest.mark.slow
def test_diverging_plan_is_caught_and_the_episode_survives():
    terminated, reason, rungs, statuses = run(15, plan_check=True)
    assert not terminated, reason
    assert "recover" in rungs


@pytest.mark.slow
def test_the_plan_check_rejects_a_plan_whose_qp_solved():
    terminated, reason, rungs, statuses = run(15, plan_check=True)
    first = rungs.index("recover")
    assert set(rungs[:first]) == {"none"}  # no QP failed before: the ladder had nothing to act on
    assert statuses[first] == "solved"  # the QP solved; the plan is what was rejected
