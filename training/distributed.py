"""Where Ray runs: a local Ray, or a cluster (the optional ``ray`` extra: ``pip install -e .[ray]``).

:class:`RayOptions` says where; :func:`ray_session` starts (or joins) Ray for the duration of a
sweep or a benchmark. No address and no ``RAY_ADDRESS`` starts a local Ray on ``num_cpus`` CPUs
(``None``: all of them); an address (``"auto"``, ``"ray://head:10001"``, ``"10.0.0.1:6379"``) or
``RAY_ADDRESS`` joins that cluster, whose CPUs are its own (``num_cpus`` must then be ``None``).
On a cluster this package's code travels with the job (Ray's ``py_modules``); its dependencies
must be installed on the nodes, and run directories and model paths must be on a file system
every node sees.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from types import ModuleType

from uav_perception_env.errors import ConfigError

LOCAL = "local"
"""The address that starts a new local Ray even where ``RAY_ADDRESS`` is set (Ray's own convention)."""


@dataclass(frozen=True)
class RayOptions:
    """Where Ray runs.

    Attributes:
        address: a cluster to join; ``None``: ``$RAY_ADDRESS`` if set, else a new local Ray;
            ``"local"``: a new local Ray in any case.
        num_cpus: CPUs of a new local Ray (``None``: all); not allowed with a cluster.
    """

    address: str | None = None
    num_cpus: int | None = None

    def __post_init__(self) -> None:
        if self.num_cpus is not None and not (isinstance(self.num_cpus, int) and self.num_cpus >= 1):
            raise ConfigError(f"num_cpus must be an integer >= 1 or None (got {self.num_cpus!r})")
        if self.address is not None and not (isinstance(self.address, str) and self.address.strip()):
            raise ConfigError(f"ray address must be a non-empty string or None (got {self.address!r})")

    def cluster_address(self) -> str | None:
        """The cluster this joins, or ``None`` for a new local Ray."""
        address = self.address if self.address is not None else os.environ.get("RAY_ADDRESS") or None
        return None if address == LOCAL else address


class MissingExtraError(ImportError):
    """An optional dependency (extra) is not installed; the message says how to install it."""


def import_ray() -> ModuleType:
    """``ray`` (with Tune), or a :class:`MissingExtraError` that says how to install it."""
    try:
        import ray
        from ray import tune  # noqa: F401
    except ImportError as exc:
        raise MissingExtraError("this needs Ray Tune: pip install 'uav-perception-env[ray]'") from exc
    return ray


@contextmanager
def ray_session(options: RayOptions) -> Iterator[ModuleType]:
    """Ray, initialised as ``options`` say for the ``with`` block (a Ray already initialised by the
    caller is used as it is and left running)."""
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    address = options.cluster_address()
    if address is not None:
        if options.num_cpus is not None:
            raise ConfigError(f"num_cpus is for a new local Ray; the cluster at {address!r} has its own CPUs "
                              f"(got num_cpus={options.num_cpus})")
        import controllers
        import training
        import uav_perception_env

        ray.init(address=address, log_to_driver=False,
                 runtime_env={"py_modules": [uav_perception_env, controllers, training]})
    else:
        ray.init(address=LOCAL, num_cpus=options.num_cpus, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()
