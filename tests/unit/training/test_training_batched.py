"""The batched NMPC in evaluation and residual training: the same episodes and transitions as one world at a time."""

import dataclasses

import numpy as np
import pytest
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import DummyVecEnv
from training_test_utils import tiny_config

from training.envs import BatchedBaseVecEnv, _residual_env_fn, make_env
from training.evaluate import WorldPolicies, evaluate, nmpc_base_of, run_episodes_batched, world_policies
from training.train import train

ENV_ID = "UAVPerception/FollowObstaclesRandom-v0"


def _without_times(episodes):
    return [{k: v for k, v in dataclasses.asdict(e).items() if not k.startswith("compute_ms")} for e in episodes]


def test_batched_evaluation_plays_the_serial_episodes():
    # 3 seeds on 2 worlds: world 0 plays seed 0 and then seed 2 while world 1 stops after seed 1.
    seeds = [0, 1, 2]
    serial = evaluate("nmpc_offset_free", [ENV_ID], seeds, max_steps=25, worlds=1)
    batched = evaluate("nmpc_offset_free", [ENV_ID], seeds, max_steps=25, worlds=2, threads=2)
    assert [e.seed for e in batched] == seeds
    assert _without_times(batched) == _without_times(serial)
    assert all(e.compute_ms > 0 for e in batched)


def test_worlds_ending_at_different_steps_keep_their_seeds():
    # Episodes of 12, 30 and 20 steps (env limits), 2 worlds: the short one's world takes the third seed.
    limits = {4: 12, 5: 30, 6: 20}
    envs = [make_env(ENV_ID, {"max_episode_steps": 30}) for _ in range(2)]
    policy = world_policies("nmpc", envs, threads=2)

    class Capped:
        """The env with a per-seed episode limit (what a terminating episode does)."""

        def __init__(self, env):
            self.env, self.spec, self.limit, self.t = env, env.spec, 0, 0

        def reset(self, seed):
            self.limit, self.t = limits[seed], 0
            return self.env.reset(seed=seed)

        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            self.t += 1
            return obs, reward, terminated, truncated or self.t >= self.limit, info

    capped = [Capped(env) for env in envs]
    episodes = run_episodes_batched(capped, policy, list(limits), "nmpc")
    policy.close()
    assert [(e.seed, e.steps) for e in episodes] == list(limits.items())
    reference = []
    for seed, limit in limits.items():
        reference += evaluate("nmpc", [ENV_ID], [seed], max_steps=limit, worlds=1)
    assert _without_times(episodes) == _without_times(reference)


def test_batch_inputs_are_checked():
    with pytest.raises(ValueError, match="worlds must be an integer >= 1"):
        evaluate("nmpc", [ENV_ID], [0], worlds=0)
    with pytest.raises(ValueError, match="threads must be an integer >= 1"):
        evaluate("nmpc", [ENV_ID], [0], threads=1.5)
    assert nmpc_base_of("nmpc_offset_free_view") == "nmpc_offset_free_view"
    assert nmpc_base_of("geometric") is None
    with pytest.raises(ValueError, match="runs no NMPC to batch"):
        world_policies("geometric", [make_env(ENV_ID)])
    with pytest.raises(ValueError, match="together"):
        WorldPolicies([], agents=[])


def _step_both(fns, steps, seed, rng):
    ref, batched = DummyVecEnv(fns), BatchedBaseVecEnv(fns, threads=2)
    for venv in (ref, batched):
        venv.seed(seed)
    a, b = ref.reset(), batched.reset()
    np.testing.assert_array_equal(a, b)
    for info_a, info_b in zip(ref.reset_infos, batched.reset_infos, strict=True):
        np.testing.assert_array_equal(info_a["base_action"], info_b["base_action"])
    ends = 0
    for _ in range(steps):
        correction = rng.uniform(-1, 1, (2, ref.action_space.shape[0])).astype(np.float32)
        oa, ra, da, ia = ref.step(correction)
        ob, rb, db, ib = batched.step(correction)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)
        for x, y in zip(ia, ib, strict=True):
            assert x.keys() == y.keys()
            np.testing.assert_array_equal(x["residual_action"], y["residual_action"])
            np.testing.assert_array_equal(x["base_action"], y["base_action"])
            if "terminal_observation" in x:
                np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
                assert x["episode_metrics"] == y["episode_metrics"]
        ends += int(da.sum())
    batched.close()
    return ends


def test_batched_base_vec_env_makes_the_dummy_vec_env_transitions(tmp_path):
    cfg = tiny_config("sac", tmp_path, env_id=ENV_ID, residual=True, base="nmpc_offset_free",
                      env__max_episode_steps=15, env__n_envs=2, residual__violation_penalty=1.0)
    fns = [_residual_env_fn(cfg) for _ in range(2)]
    # 35 steps of 15-step episodes: both worlds reset twice, the agent's observations carry the estimate.
    assert _step_both(fns, 35, seed=3, rng=np.random.default_rng(0)) == 4


def test_batched_base_vec_env_refuses_other_bases(tmp_path):
    cfg = tiny_config("sac", tmp_path, env_id=ENV_ID, residual=True, base="geometric", env__n_envs=2)
    with pytest.raises(ValueError, match="NMPCPolicy base"):
        BatchedBaseVecEnv([_residual_env_fn(cfg) for _ in range(2)])


@pytest.mark.slow
def test_residual_agent_on_an_nmpc_evaluates_batched_as_serially(tmp_path):
    # A residual SAC trained (briefly) on 2 batched worlds, its actor then randomised so the correction
    # is not zero: the batched evaluation plays the serial episodes.
    cfg = tiny_config("sac", tmp_path / "run", env_id=ENV_ID, residual=True, base="nmpc", total_timesteps=4,
                      eval_freq=0, checkpoint_freq=0, env__n_envs=2)
    result = train(cfg)
    model = SAC.load(result.final_model, device="cpu")
    with torch.no_grad():
        torch.manual_seed(0)
        model.policy.actor.mu.weight.normal_(0.0, 0.3)
    model.save(result.final_model)
    spec = str(result.final_model)
    assert nmpc_base_of(spec) == "nmpc"
    serial = evaluate(spec, [ENV_ID], [0, 1, 2], max_steps=20, worlds=1)
    batched = evaluate(spec, [ENV_ID], [0, 1, 2], max_steps=20, worlds=2)
    assert _without_times(batched) == _without_times(serial)
    nmpc = evaluate("nmpc", [ENV_ID], [0, 1, 2], max_steps=20, worlds=1)
    assert _without_times(nmpc) != _without_times(serial)  # the correction acts


def test_uavpe_evaluate_writes_the_serial_rows_when_batched(tmp_path):
    from training.cli import main
    from training.report import read_episodes_csv

    rows = {}
    for worlds in ("1", "2"):
        out = tmp_path / f"w{worlds}"
        assert main(["evaluate", "--policy", "nmpc", "--env", ENV_ID, "--seeds", "3,5", "--max-steps", "10",
                     "--worlds", worlds, "--threads", "2", "--out", str(out)]) == 0
        rows[worlds] = [{k: v for k, v in row.items() if not k.startswith("compute_ms")}
                        for row in read_episodes_csv(out / "episodes.csv")]
    assert [row["seed"] for row in rows["2"]] == ["3", "5"]
    assert rows["2"] == rows["1"]


@pytest.mark.slow
def test_residual_training_on_batched_worlds_learns_the_per_env_agent(tmp_path, monkeypatch):
    # The same seeded residual SAC run on 2 worlds, their NMPCs batched or one worker per world (here a
    # DummyVecEnv in this process): the same transitions, so the same network after its updates.
    monkeypatch.setattr("training.envs.SubprocVecEnv", lambda env_fns, start_method: DummyVecEnv(env_fns))
    params = []
    for batch_base in (True, False):
        cfg = tiny_config("sac", tmp_path / str(batch_base), env_id=ENV_ID, residual=True, base="nmpc",
                          total_timesteps=120, eval_freq=0, checkpoint_freq=0, env__n_envs=2,
                          env__max_episode_steps=40, sac__learning_starts=40, sac__batch_size=16,
                          residual__batch_base=batch_base)
        model = SAC.load(train(cfg).final_model, device="cpu")
        params.append(torch.cat([p.detach().flatten() for p in model.policy.parameters()]))
    assert torch.equal(params[0], params[1])
