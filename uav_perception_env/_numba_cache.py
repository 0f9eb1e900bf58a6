"""Where numba caches the simulator kernels: one folder per version of their sources, shared.

numba's default cache lives next to each source file (or under ``NUMBA_CACHE_DIR`` in a folder
named after the source's absolute path), so every clone, worktree or virtual environment compiles
the kernels again (about 1-2 minutes). The kernels here are cached instead in
``<root>/<digest>/``, where the root is ``$NUMBA_CACHE_DIR`` if set, else
``$XDG_CACHE_HOME/uav_perception_env/numba`` (``~/.cache/...``), and the digest is
``kernels.SOURCES_DIGEST``, the digest of every source compiled into them. A clone with the same
sources reuses the compiled code; a changed source is a new folder. Within a folder numba's own
checks still apply: the function's file content, its bytecode, the numba version and the CPU
(target triple and features) are part of every cache entry's key, so a shared folder never
serves code compiled for another machine or source.

Only functions in this package's files (and the generated lane integrators) use this locator;
everything else keeps numba's default. Importing this module (the package's ``__init__`` does,
first) installs it, before any kernel is defined. :func:`compile_notice` says on stderr when a
kernel compiles (the first run), so that a minute of silence is explained. :func:`inlined` is how the
kernels' helpers are compiled.
"""

from __future__ import annotations

import hashlib
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numba
from numba.core import caching, event
from numba.core.caching import _CacheLocator, _SourceFileBackedLocatorMixin
from numba.extending import register_jitable

_CacheImpl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # renamed in numba 0.61

_PACKAGE_DIR = Path(__file__).resolve().parent


def inlined(fn: Callable) -> Callable:
    """A helper of the kernels (``register_jitable``, still callable from Python), inlined into every caller
    by LLVM: numba compiles it once per argument types as a function of its own with LLVM's
    ``alwaysinline`` attribute (``forceinline``), and LLVM inlines it when the caller's module is linked.

    numba's own inlining (``inline="always"``) gave the same machine code but typed the callee's IR again
    at every call site, nested helpers at every site of every caller: the kernels' cold compile ran 652
    type inferences and took 295 s on the loaded 2-core machine, against 82 s this way (docs/results.md,
    "First run"). The callees inherit the caller's compile options (fastmath, error model, no NRT).
    """
    return register_jitable(forceinline=True)(fn)


def cache_root() -> Path:
    """``$NUMBA_CACHE_DIR`` (numba's own setting) or ``$XDG_CACHE_HOME/uav_perception_env/numba``."""
    if numba.config.CACHE_DIR:
        return Path(numba.config.CACHE_DIR)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "uav_perception_env" / "numba"


def sources_digest() -> str:
    """``kernels.SOURCES_DIGEST`` (the kernels' module defines it before compiling anything); a digest
    of every module of the package where that is absent."""
    kernels = sys.modules.get(f"{__package__}.kernels")
    digest = getattr(kernels, "SOURCES_DIGEST", None)
    if digest is None:
        digest = hashlib.sha256(b"".join(p.read_bytes() for p in sorted(_PACKAGE_DIR.glob("*.py")))).hexdigest()
    return digest


def kernel_cache_dir() -> Path:
    """The folder of the current sources' compiled kernels."""
    return cache_root() / sources_digest()[:16]


def _is_ours(py_file: str) -> bool:
    path = Path(py_file).resolve()
    return path.parent == _PACKAGE_DIR or path.name.startswith("lane_integrator_k")


class SharedCacheLocator(_SourceFileBackedLocatorMixin, _CacheLocator):
    """numba cache locator for this package's kernels: :func:`kernel_cache_dir`, whatever the path of
    the clone (numba's stamp, the source file's content hash, is kept)."""

    def __init__(self, py_func, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = str(kernel_cache_dir())

    def get_cache_path(self) -> str:
        return self._cache_path

    @classmethod
    def from_function(cls, py_func, py_file: str):
        if not _is_ours(py_file):
            return None
        return super().from_function(py_func, py_file)  # None where the folder is not writable


def install() -> None:
    """Put :class:`SharedCacheLocator` first in numba's locator list (idempotent)."""
    if SharedCacheLocator not in _CacheImpl._locator_classes:
        _CacheImpl._locator_classes.insert(0, SharedCacheLocator)


class _CompileListener(event.Listener):
    """Notes that numba compiles (the ``numba:compile`` event: a cache miss, not a cache load)."""

    def __init__(self) -> None:
        self.compiling = threading.Event()

    def on_start(self, ev) -> None:
        self.compiling.set()

    def on_end(self, ev) -> None:
        pass


@contextmanager
def compile_notice(what: str, after: float = 2.0, every: float = 30.0) -> Iterator[None]:
    """Say on stderr that ``what`` is compiling when numba compiles in the block and it runs longer
    than ``after`` seconds (a load from the cache stays silent), then every ``every`` seconds how
    long it has taken, and at the end the total."""
    done, said = threading.Event(), threading.Event()
    listener = _CompileListener()
    started = time.perf_counter()

    def tell() -> None:
        if done.wait(after):
            return
        while not listener.compiling.is_set():
            if done.wait(0.1):
                return
        said.set()
        print(f"uav_perception_env: compiling {what}, once (both kernels: about 1.5 minutes on a busy 2-core "
              f"machine); later runs load it from {kernel_cache_dir()} ...", file=sys.stderr, flush=True)
        while not done.wait(every):
            print(f"uav_perception_env: ... {time.perf_counter() - started:.0f} s", file=sys.stderr, flush=True)

    thread = threading.Thread(target=tell, name="uavpe-compile-notice", daemon=True)
    with event.install_listener("numba:compile", listener):
        thread.start()
        try:
            yield
        finally:
            done.set()
            thread.join()
    if said.is_set():
        print(f"uav_perception_env: compiled {what} in {time.perf_counter() - started:.0f} s", file=sys.stderr,
              flush=True)


install()
