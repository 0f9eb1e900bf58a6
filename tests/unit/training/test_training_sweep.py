"""Ray: where it runs (``RayOptions``), the Tune sweep on a Ray cluster found through ``RAY_ADDRESS``, and
the benchmark on a local 2-CPU Ray, whose episodes equal the serial run's (skipped only where the optional
extra is absent)."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")

from training.benchmark import run_benchmark  # noqa: E402
from training.distributed import RayOptions, ray_session  # noqa: E402
from training.sweep import run_sweep, trial_name  # noqa: E402

TIMINGS = ("compute_ms", "compute_ms_max")


def test_trial_names():
    assert trial_name(0, {}) == "seed0"
    assert trial_name(1, {"ppo.learning_rate": 0.001}) == "seed1-ppo.learning_rate=0.001"


def test_where_ray_runs(monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert RayOptions().cluster_address() is None
    assert RayOptions(address="10.0.0.1:6379").cluster_address() == "10.0.0.1:6379"
    monkeypatch.setenv("RAY_ADDRESS", "head:6379")
    assert RayOptions().cluster_address() == "head:6379"
    assert RayOptions(address="local").cluster_address() is None
    with pytest.raises(ValueError, match="num_cpus is for a new local Ray; the cluster at 'head:6379'"):
        with ray_session(RayOptions(num_cpus=2)):
            pass
    with pytest.raises(ValueError, match="num_cpus must be an integer >= 1"):
        RayOptions(num_cpus=0)


def test_bad_sweep_input(tmp_path):
    with pytest.raises(ValueError, match="seeds must name at least one seed"):
        run_sweep("ppo", "UAVPerception/Follow-v0", [], 128, tmp_path)
    with pytest.raises(ValueError, match="unknown config field"):
        run_sweep("ppo", "UAVPerception/Follow-v0", [0], 128, tmp_path, grid={"ppo.nope": [1]})
    with pytest.raises(ValueError, match="residual.base must be one of"):  # every grid point is checked
        run_sweep("sac", "UAVPerception/Follow-v0", [0], 128, tmp_path, residual=True,
                  grid={"residual.base": ["geometric", "pid"]})


@pytest.fixture
def ray_cluster():
    """A one-node Ray cluster with 2 CPUs (``ray start --head``) on the loopback interface, stopped afterwards; yields
    its address. Without ``--node-ip-address`` the head registers the machine's first interface address, which a
    sandboxed machine may not route to itself (the driver then waits for it forever)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ray_cli = Path(sys.executable).with_name("ray")
    head = subprocess.Popen([str(ray_cli), "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1",
                             "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats", "--block"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        yield f"127.0.0.1:{port}"
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        head.wait(120)


def _join(address: str, timeout: float = 120.0) -> None:
    import ray

    deadline = time.monotonic() + timeout
    while True:
        try:
            ray.init(address=address, log_to_driver=False)
            ray.shutdown()
            return
        except ConnectionError:
            if time.monotonic() > deadline:
                raise
            time.sleep(2)


@pytest.mark.slow
def test_sweep_on_the_cluster_in_ray_address(tmp_path, ray_cluster, monkeypatch):
    """The cluster comes from RAY_ADDRESS (which failed with 'num_cpus and num_gpus must not be provided')."""
    _join(ray_cluster)  # wait for the head to accept drivers
    monkeypatch.setenv("RAY_ADDRESS", ray_cluster)
    rows = run_sweep("ppo", "UAVPerception/Follow-v0", [0, 1], 128, tmp_path, grid={"ppo.learning_rate": [1e-3]},
                     ppo__n_steps=64, ppo__batch_size=64, ppo__n_epochs=1, ppo__net_arch=[16, 16],
                     env__n_envs=2, eval_freq=64, eval_episodes=1, checkpoint_freq=0, env__max_episode_steps=40)
    assert sorted(r["seed"] for r in rows) == [0, 1]
    for r in rows:
        assert r["timesteps"] == 128
        assert r["final_eval_return"] is not None
        cfg = json.loads((tmp_path / trial_name(r["seed"], {"ppo.learning_rate": 1e-3}) / "config.json").read_text())
        assert cfg["seed"] == r["seed"] and cfg["ppo"]["learning_rate"] == 1e-3
        assert (tmp_path / trial_name(r["seed"], {"ppo.learning_rate": 1e-3}) / "final_model.zip").exists()


@pytest.mark.slow
def test_benchmark_on_a_local_ray_equals_the_serial_run(tmp_path, monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    # Serially the NMPC plays its 4 seeds on batched worlds; each Ray task plays its block one after another.
    args = dict(policies={"geometric": "geometric", "random": "random", "nmpc": "nmpc"},
                env_ids=["UAVPerception/FollowObstaclesRandom-v0"], seeds=[0, 1, 2, 3], max_steps=40,
                n_resamples=200, progress=False)
    serial, serial_summary = run_benchmark(out=tmp_path / "serial", **args)
    on_ray, ray_summary = run_benchmark(out=tmp_path / "ray", ray_options=RayOptions(num_cpus=2), **args)
    assert [(e.policy, e.seed) for e in on_ray] == [(e.policy, e.seed) for e in serial]
    for a, b in zip(on_ray, serial, strict=True):
        ra, rb = a.as_row(), b.as_row()
        for key in TIMINGS:
            ra.pop(key), rb.pop(key)
        assert json.dumps(ra, sort_keys=True) == json.dumps(rb, sort_keys=True)  # NaN == NaN in JSON
    assert len({e.episode_return for e in serial if e.policy == "geometric"}) == 4  # the seeds differ
    for policy, metrics in serial_summary["policies"].items():
        for metric, interval in metrics.items():
            if metric != "compute_ms":
                assert str(ray_summary["policies"][policy][metric]) == str(interval), (policy, metric)
