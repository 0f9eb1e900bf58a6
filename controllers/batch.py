"""One NMPC per world of a vector env, stepped over threads (stable-baselines3's ``predict`` shape).

:class:`BatchNMPCPolicy` holds ``B`` independent :class:`~controllers.policy.NMPCPolicy` objects
(each its own warm start, fallback ladder, disturbance estimate and ``last_info``) and calls
their ``predict`` from a thread pool. The per-world work is compiled C called through ctypes
(the linearisation and the Riccati QP solver in one call, :meth:`controllers.glue.StepGlue.step`),
which releases the GIL, so worlds run in parallel on as many cores as there are threads; what
holds the GIL is the Python around that call (docs/nmpc.md, "Batch speed, ninth round": 0.29-0.32 ms
of a 5.6-6.0 ms world step on the shared machine, where main held 0.54-0.63 ms). World ``i``'s actions are those of an
``NMPCPolicy`` fed world ``i``'s observations alone (same code, same buffers: equal to the bit).

Scheduling (docs/nmpc.md, "Batch speed, eighth round"): the calling thread works too, beside
``threads - 1`` helper threads that get one task each per ``predict``; all of them take the worlds one
at a time from one shared queue. (One task per world woke a thread and blocked on a future per world:
2.5-4x the context switches per ``predict``.)
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from uav_perception_env.camera import Camera
from uav_perception_env.errors import ConfigError
from uav_perception_env.observation import ObservationLayout
from uav_perception_env.platform import Platform
from uav_perception_env.scenarios import Scenario

from .policy import NMPCConfig, NMPCPolicy


def _single_env(vec_env: Any) -> Any:
    """The object holding one world's configuration: ``envs[0]`` of a ``SyncVectorEnv``, else the env."""
    envs = getattr(vec_env, "envs", None)
    return envs[0] if envs else vec_env


def world_info(infos: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None, i: int) -> dict[str, Any] | None:
    """World ``i``'s entries of a vector env's info: a dict of arrays (with ``_key`` masks) or a list of dicts."""
    if infos is None:
        return None
    if isinstance(infos, Mapping):
        out = {}
        for key, value in infos.items():
            if key.startswith("_"):
                continue
            present = infos.get("_" + key)
            if present is not None and not bool(present[i]):
                continue
            if isinstance(value, Mapping):
                out[key] = world_info(value, i)
            else:
                try:
                    out[key] = value[i]
                except (TypeError, IndexError, KeyError):
                    continue
        return out
    return dict(infos[i])


class BatchNMPCPolicy:
    """``num_worlds`` NMPC policies acting on a batch of observations, the per-world work over threads."""

    def __init__(self, policies: Sequence[NMPCPolicy], threads: int | None = None) -> None:
        if len(policies) < 1:
            raise ConfigError("BatchNMPCPolicy needs at least one policy (got 0)")
        if len({id(p) for p in policies}) != len(policies):
            raise ConfigError("BatchNMPCPolicy: each world needs its own NMPCPolicy object (got repeats)")
        dims = {p.layout.size for p in policies}
        if len(dims) != 1:
            raise ConfigError(f"BatchNMPCPolicy: the policies' observation sizes differ ({sorted(dims)})")
        if threads is None:
            threads = min(len(policies), os.cpu_count() or 1)
        if not (isinstance(threads, int) and threads >= 1):
            raise ConfigError(f"BatchNMPCPolicy.threads must be an integer >= 1 (got {threads!r})")
        self.policies = list(policies)
        self.threads = threads
        self.obs_dim = dims.pop()
        self.num_actions = self.policies[0].platform.num_rotors
        # the calling thread is one of the ``threads``
        self._pool = ThreadPoolExecutor(max_workers=threads - 1, thread_name_prefix="nmpc") if threads > 1 else None

    @classmethod
    def from_config(cls, num_worlds: int, platform: Platform, camera: Camera, layout: ObservationLayout,
                    scenario: Scenario, config: NMPCConfig | None = None,
                    preview_times: tuple[float, ...] = (0.0, 0.25, 0.5), threads: int | None = None) -> BatchNMPCPolicy:
        """``num_worlds`` policies of one env configuration (the arguments of :class:`NMPCPolicy`)."""
        if not (isinstance(num_worlds, int) and num_worlds >= 1):
            raise ConfigError(f"BatchNMPCPolicy num_worlds must be an integer >= 1 (got {num_worlds!r})")
        return cls([NMPCPolicy(platform, camera, layout, scenario, config, preview_times) for _ in range(num_worlds)],
                   threads)

    @classmethod
    def from_env(cls, vec_env: Any, config: NMPCConfig | None = None, threads: int | None = None,
                 **ocp_overrides: Any) -> BatchNMPCPolicy:
        """One policy per world of ``vec_env`` (``num_envs``), each as ``NMPCPolicy.from_env`` builds it."""
        num_worlds = getattr(vec_env, "num_envs", None)
        if not (isinstance(num_worlds, int) and num_worlds >= 1):
            raise ConfigError(f"BatchNMPCPolicy.from_env needs a vector env with num_envs >= 1 (got {num_worlds!r})")
        single = _single_env(vec_env)
        first = NMPCPolicy.from_env(single, config, **ocp_overrides)
        rest = [NMPCPolicy(first.platform, first.camera, first.layout, first.default_scenario, first.config,
                           first.preview_times) for _ in range(num_worlds - 1)]
        return cls([first, *rest], threads)

    @property
    def num_worlds(self) -> int:
        return len(self.policies)

    @property
    def last_info(self) -> list[dict[str, Any]]:
        """Each world's ``NMPCPolicy.last_info`` (QP status, fallback rung, times, plan)."""
        return [p.last_info for p in self.policies]

    def reset(self, infos: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
              mask: np.ndarray | Sequence[bool] | None = None) -> None:
        """Start an episode in every world, or in those where ``mask`` is true (autoreset).

        ``infos`` is the vector env's info (dict of arrays, or a list of per-world dicts); each
        world's ``"scenario"`` entry is used where present, as ``NMPCPolicy.reset`` does.
        """
        if mask is None:
            worlds = range(self.num_worlds)
        else:
            m = np.asarray(mask, dtype=bool)
            if m.shape != (self.num_worlds,):
                raise ValueError(f"mask must have shape ({self.num_worlds},) (got {m.shape})")
            worlds = np.flatnonzero(m)
        for i in worlds:
            self.policies[i].reset(world_info(infos, int(i)))

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """Actions (B, K) for observations (B, obs_dim); ``episode_start`` (B,) restarts those worlds first."""
        obs = np.asarray(observation)
        if obs.shape != (self.num_worlds, self.obs_dim):
            raise ValueError(f"observation must have shape ({self.num_worlds}, {self.obs_dim}) (got {obs.shape})")
        starts = [None] * self.num_worlds
        if episode_start is not None:
            e = np.asarray(episode_start, dtype=bool)
            if e.shape != (self.num_worlds,):
                raise ValueError(f"episode_start must have shape ({self.num_worlds},) (got {e.shape})")
            starts = list(e)
        actions = np.empty((self.num_worlds, self.num_actions), dtype=np.float32)
        policies = self.policies
        queue = iter(range(self.num_worlds))  # one queue for all threads: an iterator hands each world out once

        def drain() -> None:
            for i in queue:
                actions[i] = policies[i].predict(obs[i], episode_start=starts[i])[0]

        if self._pool is None:
            drain()
        else:
            helpers = [self._pool.submit(drain) for _ in range(self.threads - 1)]
            try:
                drain()
            finally:  # the helpers write into ``actions``: wait for them before returning or raising
                for future in helpers:
                    future.exception()
            for future in helpers:
                future.result()
        return actions, None

    def close(self) -> None:
        """Stop the worker threads (the policies stay usable, serially)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __enter__(self) -> BatchNMPCPolicy:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
