"""A learning test (stable-baselines3 ``tests/test_identity.py`` style): a tiny PPO budget on
Follow-v0 with the hover band must beat both a random policy and its own untrained self."""

import numpy as np
import pytest
import torch
from training_test_utils import tiny_config

from training.agents import AgentPolicy
from training.envs import make_env
from training.evaluate import run_episode
from training.train import ALGORITHMS, build_agent, train

EPISODE_STEPS = 200


class _Stochastic(AgentPolicy):
    """An AgentPolicy that samples from its Gaussian (deterministic=False), seeded."""

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return super().predict(obs, deterministic=False)


def _returns(policy, env, seeds):
    episodes = [run_episode(env, policy, s, max_steps=EPISODE_STEPS) for s in seeds]
    return np.array([e.episode_return for e in episodes]), np.array([e.steps for e in episodes])


@pytest.mark.slow
def test_ppo_learns_to_fly_with_the_hover_band(tmp_path):
    # The tuned PPO defaults (training.config), a 100k-step budget (~30 s on one core).
    cfg = tiny_config("ppo", tmp_path / "learn", total_timesteps=100_000, env__max_episode_steps=EPISODE_STEPS,
                      env__n_envs=8, ppo__n_steps=512, ppo__batch_size=256, ppo__n_epochs=10,
                      ppo__net_arch=(128, 128), eval_freq=0, checkpoint_freq=0, seed=0)
    # The untrained agent, saved in the same format, as the "before" policy.
    untrained_dir = tmp_path / "untrained"
    untrained_dir.mkdir()
    cfg_untrained = cfg.replace(out=str(untrained_dir))
    cfg_untrained.save(untrained_dir / "config.json")
    from training.envs import make_vec_env

    venv = make_vec_env(cfg_untrained)
    build_agent(cfg_untrained, venv).save(untrained_dir / "final_model.zip")
    venv.save(str(untrained_dir / "vecnormalize.pkl"))

    result = train(cfg)
    env = make_env(cfg.env.env_id)
    seeds = range(3)
    torch.manual_seed(0)
    trained, trained_steps = _returns(AgentPolicy(result.final_model, env), env, seeds)
    trained_stochastic, _ = _returns(_Stochastic(result.final_model, env), env, seeds)
    untrained_stochastic, _ = _returns(_Stochastic(untrained_dir / "final_model.zip", env), env, seeds)
    random_env = make_env(cfg.env.env_id, hover_band=cfg.env.hover_band)
    random_env.action_space.seed(0)

    class _Random:
        def reset(self, info=None):
            pass

        def predict(self, obs):
            return random_env.action_map(random_env.action_space.sample()).astype(np.float32), None

    random, random_steps = _returns(_Random(), env, seeds)
    assert ALGORITHMS["ppo"] is type(AgentPolicy(result.final_model, env).model)
    # Measured (seed 0): trained flies 148 of 200 steps, return -9; random 54-103 steps, return -57 to -66.
    assert trained_steps.mean() > 1.5 * random_steps.mean(), (trained_steps, random_steps)
    assert trained.mean() > random.mean() + 30, (trained, random)
    assert trained_stochastic.mean() > untrained_stochastic.mean() + 25, (trained_stochastic, untrained_stochastic)
