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

Other processes (other checkouts, other code versions) share the cache while a process runs, so
(docs/nmpc.md, "The compile cache under concurrent writers"):

- a library's name is ``<name>_<key>.so`` with ``key`` a digest of everything its code is made from
  (the C source text the caller holds, flags, defines, CPU identity; :data:`KEY_SCHEME` keeps these
  names apart from those of earlier versions of this module);
- each library carries its own name as a stamp (the symbol ``uavpe_library_stamp``), checked on every
  load: a file under a name it was not built for (by another code version, a copy, a truncated
  write) is not used but compiled again and loaded from a path of its own, since ``dlopen`` hands
  back the object already loaded under a path, whatever the file there is now;
- :func:`shared_library` loads each library once per process and hands the same handle to every
  later caller, so a policy built in a running process never reads the cache again.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
import threading
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

CACHE_ENV = "UAVPE_CACHE_DIR"
COMPILER = "gcc"
KEY_SCHEME = "stamped-1"  # part of every key: libraries named by an earlier scheme (without a stamp) are not read
STAMP_SYMBOL = "uavpe_library_stamp"
NO_COMPILER_MESSAGE = (
    "gcc was not found on PATH: the NMPC falls back to the PIQP QP solver and CasADi's virtual machine, "
    "about 50-75 ms per control step, above the 15 ms control period (the Riccati solver with the compiled "
    "linearisation takes about 4 ms). Install gcc (e.g. `apt install gcc`) to run in real time.")
_warned_no_compiler = False


class CacheSecurityError(RuntimeError):
    """The compiled-code cache (or a library in it) could be written by someone else."""


class StaleLibraryError(RuntimeError):
    """A cached library's stamp is not the name it was loaded under (built from other code)."""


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
    """A 20-hex-digit digest of :data:`KEY_SCHEME` and the parts (source, flags, dimensions, CPU identity)."""
    h = hashlib.sha256()
    for p in (KEY_SCHEME, *parts):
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


def _write_stamp(tmp: Path, stamp: str) -> Path:
    path = tmp / f"{STAMP_SYMBOL}.c"
    path.write_text(f'const char {STAMP_SYMBOL}[] = "{stamp}";\n')
    return path


def _compile_staged(folder: Path, lib: Path, write_source: Callable[[Path], Path], flags: Sequence[str]) -> Path:
    """Compile into a temporary directory; the library (stamped ``lib.stem``) copied to a new private file in
    ``folder`` whose path is returned (not yet in place)."""
    with tempfile.TemporaryDirectory() as tmp:
        src = write_source(Path(tmp))
        out = Path(tmp) / lib.name
        cmd = [COMPILER, "-shared", "-fPIC", *flags, "-o", str(out), str(src), str(_write_stamp(Path(tmp), lib.stem)),
               "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise CompileError(cmd, proc.returncode, proc.stderr)
        fd, staged = tempfile.mkstemp(prefix=f".{lib.stem}.", suffix=".so", dir=folder)
        try:
            with os.fdopen(fd, "wb") as dst, open(out, "rb") as srcf:
                shutil.copyfileobj(srcf, dst)
                dst.flush()
                os.fsync(dst.fileno())
            os.chmod(staged, 0o700)
        except BaseException:
            os.unlink(staged)
            raise
    return Path(staged)


def compile_shared(name: str, key: str, write_source: Callable[[Path], Path], flags: Sequence[str]) -> Path:
    """Path of the cached library ``<name>_<key>.so``, compiled with gcc on a miss.

    ``write_source(tmpdir)`` writes the C source into ``tmpdir`` and returns its path; ``key`` must
    cover everything that source is made from (:func:`cache_key`). The library is stamped with its
    name (:func:`library_stamp`). A failed compile raises :class:`CompileError` with gcc's stderr;
    an unsafe cache raises :class:`CacheSecurityError`.
    """
    folder = private_cache_dir()
    lib = folder / f"{name}_{key}.so"
    if os.path.lexists(lib):
        return checked_library(lib)
    staged = _compile_staged(folder, lib, write_source, flags)
    os.replace(staged, lib)
    return checked_library(lib)


def library_stamp(lib: ctypes.CDLL) -> str | None:
    """The name a library was built under (its ``uavpe_library_stamp``), or ``None`` when it has none."""
    try:
        first = ctypes.c_char.in_dll(lib, STAMP_SYMBOL)  # a char array: its address is the string's
    except ValueError:
        return None
    return ctypes.string_at(ctypes.addressof(first)).decode(errors="replace")


def load_library(path: Path, stamp: str | None = None) -> ctypes.CDLL:
    """``ctypes.CDLL`` of a library in the cache, after :func:`checked_library`; :class:`StaleLibraryError` unless
    its stamp is ``stamp`` (default: the file's name without ``.so``, as :func:`compile_shared` names it)."""
    lib = ctypes.CDLL(str(checked_library(path)))
    want = Path(path).stem if stamp is None else stamp
    got = library_stamp(lib)
    if got != want:
        raise StaleLibraryError(f"the library {path} was built as {got!r}, not as {want!r} (another code version "
                                f"wrote it, or it is a copy); it is compiled again")
    return lib


_loaded: dict[str, ctypes.CDLL] = {}
_loading = threading.Lock()


def _reset_lock_in_child() -> None:
    global _loading
    _loading = threading.Lock()  # a fork while another thread compiled must not leave the child's lock held


os.register_at_fork(after_in_child=_reset_lock_in_child)


def shared_library(name: str, key: str, write_source: Callable[[Path], Path], flags: Sequence[str]) -> ctypes.CDLL:
    """The library ``<name>_<key>.so`` loaded (compiled on a miss, see :func:`compile_shared`), once per process.

    Every later call with the same name and key returns the same handle without reading the cache, so
    what other processes write there later cannot reach a running process. A cached file whose stamp
    does not match is compiled again and loaded from a fresh path (then moved into place for others).
    """
    stem = f"{name}_{key}"
    with _loading:
        lib = _loaded.get(stem)
        if lib is not None:
            return lib
        path = compile_shared(name, key, write_source, flags)
        try:
            lib = load_library(path)
        except StaleLibraryError as exc:
            warnings.warn(str(exc), RuntimeWarning, stacklevel=2)
            staged = _compile_staged(path.parent, path, write_source, flags)
            lib = load_library(staged, stamp=stem)  # a path no library of this process was loaded from
            os.replace(staged, path)
        _loaded[stem] = lib
        return lib
