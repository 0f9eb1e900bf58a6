"""The compiled-code cache: private, checked before loading, written atomically; compiler failures shown."""

from __future__ import annotations

import ctypes
import os
import shutil
import stat
import subprocess
import tempfile
import threading
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from controllers import build, codegen
from controllers.build import CacheSecurityError, CompileError, compile_shared, private_cache_dir

needs_gcc = pytest.mark.skipif(not build.compiler_available(), reason="needs gcc")
C_SOURCE = "double twice(double x) { return 2.0 * x; }\n"


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "home" / "cache"
    monkeypatch.setenv(build.CACHE_ENV, str(folder))
    os.chmod(tmp_path, 0o755)
    return folder


def _source(tmp: Path, text: str = C_SOURCE) -> Path:
    path = tmp / "twice.c"
    path.write_text(text)
    return path


def test_the_cache_directory_is_created_private(cache):
    assert not cache.exists()
    assert private_cache_dir() == cache
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700


@pytest.mark.parametrize("mode", [0o770, 0o777, 0o722])
def test_a_cache_directory_others_can_write_is_refused(cache, mode):
    cache.mkdir(parents=True)
    os.chmod(cache, mode)
    with pytest.raises(CacheSecurityError, match=rf"cache directory {cache} is writable .* `chmod 700 {cache}`"):
        private_cache_dir()


def test_a_parent_others_can_write_is_refused_unless_sticky(cache):
    cache.mkdir(parents=True)
    os.chmod(cache, 0o700)
    os.chmod(cache.parent, 0o777)
    with pytest.raises(CacheSecurityError, match=f"parent directory {cache.parent}"):
        private_cache_dir()
    os.chmod(cache.parent, 0o777 | stat.S_ISVTX)  # as /tmp: others cannot rename what is ours
    assert private_cache_dir() == cache


def test_a_cache_that_is_a_symlink_is_refused(cache, tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir(mode=0o700)
    cache.parent.mkdir(parents=True)
    cache.symlink_to(target)
    with pytest.raises(CacheSecurityError, match="not a directory"):
        private_cache_dir()


@needs_gcc
def test_a_library_is_written_atomically_private_and_reused(cache):
    lib = compile_shared("twice", "k1", _source, ["-O1"])
    assert lib.parent == cache and lib.name == "twice_k1.so"
    assert stat.S_IMODE(lib.stat().st_mode) == 0o700
    assert sorted(p.name for p in cache.iterdir()) == ["twice_k1.so"]  # no staging file left behind
    mtime = lib.stat().st_mtime_ns
    assert compile_shared("twice", "k1", lambda tmp: pytest.fail("recompiled a cached library"), ["-O1"]) == lib
    assert lib.stat().st_mtime_ns == mtime
    assert build.load_library(lib).twice is not None


@needs_gcc
def test_concurrent_compiles_of_one_library_leave_one_complete_file(cache):
    results, errors = [], []

    def work():
        try:
            results.append(compile_shared("twice", "k2", _source, ["-O1"]))
        except Exception as exc:  # collected and asserted below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(set(results)) == 1
    assert [p.name for p in cache.iterdir()] == ["twice_k2.so"]


@needs_gcc
@pytest.mark.parametrize("mode", [0o720, 0o702])
def test_a_library_others_can_write_is_not_loaded(cache, mode):
    lib = compile_shared("twice", "k3", _source, ["-O1"])
    os.chmod(lib, mode)
    with pytest.raises(CacheSecurityError, match=rf"library {lib} is writable .* `chmod go-w {lib}`"):
        compile_shared("twice", "k3", _source, ["-O1"])
    with pytest.raises(CacheSecurityError, match=str(lib)):
        build.load_library(lib)


def test_a_planted_symlink_is_not_loaded(cache, tmp_path):
    private_cache_dir()
    planted = tmp_path / "evil.so"
    planted.write_bytes(b"\x7fELF")
    (cache / "twice_k4.so").symlink_to(planted)
    with pytest.raises(CacheSecurityError, match="not a regular file"):
        compile_shared("twice", "k4", _source, ["-O1"])


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a file to another user needs root")
def test_a_library_owned_by_another_user_is_not_loaded(cache):
    private_cache_dir()
    lib = cache / "twice_k5.so"
    lib.write_bytes(b"\x7fELF")
    os.chmod(lib, 0o700)
    os.chown(lib, 65534, 65534)
    with pytest.raises(CacheSecurityError, match=rf"library {lib} belongs to uid 65534"):
        compile_shared("twice", "k5", _source, ["-O1"])
    os.chown(cache, 65534, 65534)
    with pytest.raises(CacheSecurityError, match=rf"cache directory {cache} belongs to uid 65534"):
        private_cache_dir()


@needs_gcc
def test_a_compile_error_shows_gccs_stderr(cache):
    with pytest.raises(CompileError, match=r"exit status 1(.|\n)*twice\.c:1:.*error") as info:
        compile_shared("broken", "k6", lambda tmp: _source(tmp, "double twice(double x) { return x +; }\n"), [])
    assert "error" in info.value.stderr and info.value.returncode == 1
    assert isinstance(info.value, subprocess.CalledProcessError)  # callers catching the old error still do
    assert not any(cache.iterdir())


def _fake_gcc(folder: Path, script: str) -> None:
    folder.mkdir()
    gcc = folder / "gcc"
    gcc.write_text("#!/bin/sh\n" + script)
    gcc.chmod(0o755)


def test_a_broken_gcc_raises_with_its_stderr(cache, tmp_path, monkeypatch):
    _fake_gcc(tmp_path / "bin", "echo 'gcc: fatal error: cannot execute cc1: No such file' >&2\nexit 4\n")
    monkeypatch.setenv("PATH", str(tmp_path / "bin"))
    with pytest.raises(CompileError, match="exit status 4(.|\n)*cannot execute cc1"):
        compile_shared("twice", "k7", _source, [])


def test_without_gcc_the_fallback_warns_once_with_the_consequence(tmp_path, monkeypatch):
    (tmp_path / "empty").mkdir()
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.setattr(build, "_warned_no_compiler", False)
    x = ca.SX.sym("x")
    fun = ca.Function("twice", [x], [2 * x])
    with pytest.warns(RuntimeWarning, match="gcc was not found.*PIQP.*virtual machine.*15 ms control period"):
        assert codegen.compile_native(fun) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert codegen.compile_native(fun) is None  # once per process


@needs_gcc
def test_compile_native_runs_the_generated_code(cache):
    x = ca.SX.sym("x", 2)
    fun = ca.Function("scaled_sum", [x], [3 * x[0] + x[1]])
    native = codegen.compile_native(fun)
    inp, out = np.array([1.5, -2.0]), np.zeros(1)
    native.bind([inp], [out])
    native()
    assert out[0] == pytest.approx(2.5)
    assert [p.name for p in cache.iterdir()] == [codegen.compiled_library(fun).name]


def test_the_cpu_identity_is_stable_and_has_no_clock():
    ident = build.cpu_identity()
    assert "MHz" not in ident and "bogomips" not in ident.lower()
    assert ident == build.cpu_identity()
    if Path("/proc/cpuinfo").exists() and "flags" in Path("/proc/cpuinfo").read_text():
        assert "flags=" in ident and "model name=" in ident


# -- other processes writing the cache while this one runs (docs/nmpc.md, "The compile cache under concurrent writers")

@pytest.fixture
def fresh_process(cache, monkeypatch) -> Path:
    """A private cache and an empty per-process table of loaded libraries (as in a new process)."""
    monkeypatch.setattr(build, "_loaded", {}, raising=False)
    return cache


def _twice(lib: ctypes.CDLL, x: float) -> float:
    fun = lib.twice
    fun.restype, fun.argtypes = ctypes.c_double, [ctypes.c_double]
    return fun(x)


def _planted(cache: Path, name: str, text: str, stamped: bool) -> None:
    """What another code version leaves under ``name``: a library of other source (stamped as built, or not at all)."""
    with tempfile.TemporaryDirectory() as tmp:
        src = _source(Path(tmp), text)
        if stamped:
            lib = compile_shared("twice", "another_version", lambda t: Path(shutil.copy(src, t / src.name)), ["-O1"])
        else:
            lib = Path(tmp) / "plain.so"
            subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
        staged = cache / f".planted.{name}"
        shutil.copy(lib, staged)
        os.chmod(staged, 0o700)
        os.replace(staged, cache / name)


@needs_gcc
@pytest.mark.parametrize("stamped", [True, False], ids=["other-key", "no-stamp"])
def test_a_library_written_under_our_name_by_other_code_is_compiled_again(fresh_process, stamped):
    cache = fresh_process
    private_cache_dir()
    _planted(cache, "twice_k8.so", "double twice(double x) { return 3.0 * x; }\n", stamped)
    with pytest.warns(RuntimeWarning, match=r"twice_k8\.so was built as .*not as 'twice_k8'"):
        lib = build.shared_library("twice", "k8", _source, ["-O1"])
    assert _twice(lib, 2.0) == 4.0  # our source, not the planted one
    assert build.library_stamp(lib) == "twice_k8"
    on_disk = cache.parent / "copy.so"  # a new path: dlopen of the cache's path would return the planted handle
    shutil.copy(cache / "twice_k8.so", on_disk)
    assert build.library_stamp(ctypes.CDLL(str(on_disk))) == "twice_k8"  # the good build moved into place
    assert sorted(p.name for p in cache.iterdir()) == ["twice_another_version.so", "twice_k8.so"][int(not stamped):]
    if stamped:
        with pytest.raises(build.StaleLibraryError, match="'twice_another_version', not as 'twice_k8'"):
            build.load_library(cache / "twice_another_version.so", stamp="twice_k8")


@needs_gcc
def test_a_running_process_keeps_its_library_when_another_process_rewrites_the_cache(fresh_process):
    cache = fresh_process
    lib = build.shared_library("twice", "k9", _source, ["-O1"])
    assert _twice(lib, 1.5) == 3.0
    _planted(cache, "twice_k9.so", "double twice(double x) { return -x; }\n", stamped=False)  # replaced
    again = build.shared_library("twice", "k9", lambda tmp: pytest.fail("read the cache again"), ["-O1"])
    assert again is lib and _twice(again, 1.5) == 3.0
    (cache / "twice_k9.so").unlink()  # or removed
    assert build.shared_library("twice", "k9", lambda tmp: pytest.fail("read the cache again"), ["-O1"]) is lib


@needs_gcc
def test_a_new_solver_in_a_running_process_is_built_from_the_source_its_bindings_were_imported_with(
        fresh_process, tmp_path, monkeypatch):
    """The incident of issue 12 section 3: a merge rewrote the checkout's riccati_ipm.c (its argument struct grown)
    during a run; each policy built after it compiled the new file, which read the old struct wrongly, so every QP
    of it was ``invalid_args`` (status ``error``)."""
    from controllers import riccati

    grown = "    int N, max_iter;\n    double added_by_a_merge;\n"
    imported = riccati.SOURCE.read_text()
    merged = imported.replace("    int N, max_iter;\n", grown, 1)
    assert merged != imported
    changed = tmp_path / "riccati_ipm.c"
    changed.write_text(merged)
    monkeypatch.setattr(riccati, "SOURCE", changed)  # the checkout's file, now another version
    dims, N = riccati.RiccatiDims(nx=2, nu=1, ns=0, ng=0, nbx=0), 5
    sizes = dims.buffer_sizes(N)
    bufs = {k: np.zeros(n) for k, n in sizes.items()}
    bufs["A"][:] = np.tile(np.eye(2).ravel(), N)
    bufs["B"][:] = np.tile([0.0, 1.0], N)
    bufs["Q"][:] = np.tile(np.eye(2).ravel(), N + 1)
    bufs["R"][:] = 1.0
    bufs["lbu"][:], bufs["ubu"][:] = -10.0, 10.0
    bufs["x0"][:] = [1.0, -0.5]
    lib = riccati.RiccatiLibrary(dims)
    bufs.update(sidx=np.zeros(0, np.int32), idxbx=np.zeros(0, np.int32), work=np.zeros(lib.work_size(N)))
    code = lib.bind(N, riccati.RiccatiSettings(), bufs)()
    assert riccati.RiccatiStatus(code) is riccati.RiccatiStatus.SOLVED
    np.testing.assert_allclose(bufs["x"][:2], [1.0, -0.5])
    assert abs(bufs["u"][0]) > 0.1  # it steers x toward 0


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_a_process_forked_while_a_library_loads_can_load_libraries():
    with build._loading:  # another thread compiling at the moment of the fork
        pid = os.fork()
        if pid == 0:  # the child: its lock must be free
            os._exit(0 if build._loading.acquire(timeout=5) else 1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
