"""Compile C source to a shared library once, in a private cache, and load it safely.

Used by :mod:`controllers.codegen` (CasADi-generated C) and :mod:`controllers.riccati` (the
QP solver). ``ctypes`` runs whatever library sits at the path it is given, so the cache is
guarded as ssh guards ``~/.ssh``:

- the cache directory (``$UAVPE_CACHE_DIR``, else ``$XDG_CACHE_HOME/uav_perception_env/casadi``,
  ``~/.cache/...``) is created with mode 0700;
- a directory or library is used only when it is owned by the current user and nobody else
  (group or other) can write it, and every ancestor directory is owned by the user or root and
  is not writable by others (unless sticky, as ``/tmp``): otherwise :class:`CacheSecurityError`
  names the path and the fix;
- each library is compiled in a temporary directory and moved into the cache with one
  ``os.replace``, so a reader never sees a partly written file (concurrent processes may
  compile the same library).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

CACHE_ENV = "UAVPE_CACHE_DIR"
COMPILER = "gcc"
NO_COMPILER_MESSAGE = (
    "gcc was not found on PATH: the NMPC falls back to the PIQP QP solver and CasADi's virtual machine, "
    "about 50-75 ms per control step, above the 15 ms control period (the Riccati solver with the compiled "
    "linearisation takes about 4 ms). Install gcc (e.g. `apt install gcc`) to run in real time.")
_warned_no_compiler = False


class CacheSecurityError(RuntimeError):
    """The compiled-code cache (or a library in it) could be written by someone else."""


class CompileError(subprocess.CalledProcessError):
    """The C compiler failed; unlike its base class, the message shows the compiler's stderr."""

    def __init__(self, command: Sequence[str], returncode: int, stderr: str) -> None:
        super().__init__(returncode, list(command), stderr=stderr)

    def __str__(self) -> str:
        return (f"{self.cmd[0]} failed with exit status {self.returncode}: {' '.join(self.cmd)}\n"
                f"{self.stderr.strip() or '(no output on stderr)'}")


def cache_dir() -> Path:
    """``$UAVPE_CACHE_DIR`` or ``$XDG_CACHE_HOME/uav_perception_env/casadi`` (``~/.cache/...``)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "uav_perception_env" / "casadi"


def compiler_available() -> bool:
    """True when ``gcc`` is on ``PATH``."""
    return shutil.which(COMPILER) is not None


def warn_no_compiler() -> None:
    """Warn (once per process) that without gcc the NMPC runs slower than its control period."""
    global _warned_no_compiler
    if not _warned_no_compiler:
        _warned_no_compiler = True
        warnings.warn(NO_COMPILER_MESSAGE, RuntimeWarning, stacklevel=3)


def _writable_by_others(mode: int) -> bool:
    return bool(mode & (stat.S_IWGRP | stat.S_IWOTH))


def _check_owned_private(path: Path, st: os.stat_result, what: str) -> None:
    uid = os.getuid()
    if st.st_uid != uid:
        raise CacheSecurityError(
            f"refusing to load compiled code: the {what} {path} belongs to uid {st.st_uid}, not to you "
            f"(uid {uid}), so its owner could replace the code that runs. Remove it, or set ${CACHE_ENV} to a "
            f"directory of your own.")
    if _writable_by_others(st.st_mode):
        raise CacheSecurityError(
            f"refusing to load compiled code: the {what} {path} is writable by its group or by others "
            f"(mode {stat.filemode(st.st_mode)}), so another user could plant a library there. Fix it with "
            f"`chmod {'700' if stat.S_ISDIR(st.st_mode) else 'go-w'} {path}`, or set ${CACHE_ENV} to a private "
            f"directory.")


def _check_ancestors(folder: Path) -> None:
    uid = os.getuid()
    for parent in folder.parents:
        st = parent.stat()
        sticky = bool(st.st_mode & stat.S_ISVTX)
        if st.st_uid not in (uid, 0) or (_writable_by_others(st.st_mode) and not sticky):
            raise CacheSecurityError(
                f"refusing to use the compiled-code cache {folder}: its parent directory {parent} "
                f"(owner uid {st.st_uid}, mode {stat.filemode(st.st_mode)}) lets another user rename or "
                f"replace the cache. Set ${CACHE_ENV} to a directory under one that only you (or root) can "
                f"write, or fix the parent with `chmod go-w {parent}`.")


def private_cache_dir() -> Path:
    """The cache directory, created with mode 0700 and checked (see the module docstring)."""
    folder = cache_dir().expanduser().absolute()
    if not folder.exists():
        folder.parent.mkdir(parents=True, exist_ok=True)
        try:
            folder.mkdir(mode=0o700)
        except FileExistsError:  # created by a concurrent process: checked below like any other
            pass
    st = os.lstat(folder)
    if not stat.S_ISDIR(st.st_mode):
        raise CacheSecurityError(f"the compiled-code cache {folder} is not a directory (a symbolic link or a "
                                 f"file); remove it or set ${CACHE_ENV} to a directory of your own")
    _check_owned_private(folder, st, "cache directory")
    _check_ancestors(folder)
    return folder


def checked_library(path: Path) -> Path:
    """``path`` after checking that it is a regular file owned by the user and writable by no one else."""
    st = os.lstat(path)
    if not stat.S_ISREG(st.st_mode):
        raise CacheSecurityError(f"refusing to load compiled code: {path} is not a regular file (a symbolic "
                                 f"link?); remove it so that it is compiled again")
    _check_owned_private(path, st, "library")
    return path


def cache_key(*parts: str) -> str:
    """A 20-hex-digit digest of the parts (source, flags, dimensions, CPU identity)."""
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode())
        h.update(b"\0")
    return h.hexdigest()[:20]


def cpu_identity() -> str:
    """What a ``-march=native`` build depends on: the CPU's model name and feature flags, not its clock."""
    import platform

    fields = []
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                if key.strip() in ("vendor_id", "cpu family", "model", "model name", "flags", "Features",
                                   "CPU implementer", "CPU part"):
                    fields.append(f"{key.strip()}={value.strip()}")
                elif not line.strip() and fields:  # the first processor's block is enough
                    break
    except OSError:
        pass
    return platform.machine() + "|" + "|".join(fields)


def compile_shared(name: str, key: str, write_source: Callable[[Path], Path], flags: Sequence[str]) -> Path:
    """Path of the cached library ``<name>_<key>.so``, compiled with gcc on a miss.

    ``write_source(tmpdir)`` writes the C source into ``tmpdir`` and returns its path. A failed
    compile raises :class:`CompileError` with gcc's stderr; an unsafe cache raises
    :class:`CacheSecurityError`.
    """
    folder = private_cache_dir()
    lib = folder / f"{name}_{key}.so"
    if os.path.lexists(lib):
        return checked_library(lib)
    with tempfile.TemporaryDirectory() as tmp:
        src = write_source(Path(tmp))
        out = Path(tmp) / lib.name
        cmd = [COMPILER, "-shared", "-fPIC", *flags, "-o", str(out), str(src), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise CompileError(cmd, proc.returncode, proc.stderr)
        fd, staged = tempfile.mkstemp(prefix=f".{lib.name}.", dir=folder)
        try:
            with os.fdopen(fd, "wb") as dst, open(out, "rb") as srcf:
                shutil.copyfileobj(srcf, dst)
                dst.flush()
                os.fsync(dst.fileno())
            os.chmod(staged, 0o700)
            os.replace(staged, lib)
        except BaseException:
            if os.path.exists(staged):
                os.unlink(staged)
            raise
    return checked_library(lib)


def load_library(path: Path) -> ctypes.CDLL:
    """``ctypes.CDLL`` of a library in the cache, after :func:`checked_library`."""
    return ctypes.CDLL(str(checked_library(path)))
