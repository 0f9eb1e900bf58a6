"""Helpers of the training tests: tiny configs that train in seconds (one torch thread)."""

import torch

from training.config import default_config

torch.set_num_threads(1)


def tiny_config(algo, out, env_id="UAVPerception/Follow-v0", residual=False, base="geometric", **overrides):
    """A few-hundred-step run with small nets, evaluation and checkpoints on."""
    net = {f"{algo}__net_arch": (32, 32)}
    algo_kw = {"ppo__n_steps": 50, "ppo__batch_size": 80, "ppo__n_epochs": 2} if algo == "ppo" else {
        "sac__learning_starts": 100, "sac__batch_size": 32, "sac__buffer_size": 2_000}
    kw = {"total_timesteps": 400, "eval_freq": 200, "eval_episodes": 1, "checkpoint_freq": 200,
          "progress_bar": False, "env__max_episode_steps": 60, "out": str(out), **net, **algo_kw, **overrides}
    return default_config(algo, env_id, residual=residual, base=base, **kw)
