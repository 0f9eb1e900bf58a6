"""Compile CasADi functions to C once (gcc), cache the library, call it through ctypes.

The cache key is a hash of the function's serialised expression graph, so a changed problem
(platform, camera, options, CasADi version) gets its own library. The library's entry point
is called directly with preallocated numpy buffers (no per-call conversion). Without a C
compiler the caller falls back to CasADi's virtual machine (same numbers, slower).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

CACHE_ENV = "UAVPE_CACHE_DIR"
CODEGEN_VERSION = "1:casadi_int=long long"
_int = ctypes.c_longlong  # casadi_int


def cache_dir() -> Path:
    """``$UAVPE_CACHE_DIR`` or ``$XDG_CACHE_HOME/uav_perception_env/casadi`` (``~/.cache/...``)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "uav_perception_env" / "casadi"


def compiler_available() -> bool:
    return shutil.which("gcc") is not None


def compiled_library(fun: ca.Function, flags: tuple[str, ...] = ("-O2",)) -> Path:
    """Path of the shared library of ``fun`` (generated and compiled on a cache miss)."""
    digest = hashlib.sha256((fun.serialize() + repr(flags) + CODEGEN_VERSION).encode()).hexdigest()[:20]
    name = fun.name()
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    lib = folder / f"{name}_{digest}.so"
    if not lib.exists():
        with tempfile.TemporaryDirectory() as tmp:
            src = Path(tmp) / f"{name}.c"
            cg = ca.CodeGenerator(src.name, {"with_header": False, "casadi_int": "long long int"})
            cg.add(fun)
            cg.generate(tmp + os.sep)
            out = Path(tmp) / lib.name
            subprocess.run(["gcc", "-shared", "-fPIC", *flags, "-o", str(out), str(src), "-lm"], check=True,
                           capture_output=True)
            # Atomic move: concurrent processes may compile the same library.
            shutil.move(str(out), str(lib) + f".{os.getpid()}")
            os.replace(str(lib) + f".{os.getpid()}", lib)
    return lib


class NativeFunction:
    """A compiled CasADi function called with fixed numpy input and output buffers."""

    def __init__(self, fun: ca.Function, lib: Path) -> None:
        self.name = fun.name()
        self._lib = ctypes.CDLL(str(lib))
        self._fun = getattr(self._lib, self.name)
        self._fun.restype = ctypes.c_int
        self._fun.argtypes = [ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_void_p),
                              ctypes.POINTER(_int), ctypes.POINTER(ctypes.c_double), ctypes.c_int]
        work = getattr(self._lib, self.name + "_work")
        work.restype = ctypes.c_int
        sz = [_int() for _ in range(4)]
        work(*[ctypes.byref(s) for s in sz])
        n_arg, n_res, n_iw, n_w = (int(s.value) for s in sz)
        self._iw = np.zeros(max(n_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(n_w, 1))
        self._arg = (ctypes.c_void_p * max(n_arg, 1))()
        self._res = (ctypes.c_void_p * max(n_res, 1))()
        self._n_in, self._n_out = fun.n_in(), fun.n_out()
        self._keep: list[np.ndarray] = []

    def bind(self, inputs: list[np.ndarray], outputs: list[np.ndarray]) -> None:
        """Use these (Fortran-ordered, float64) arrays as the inputs and outputs of every call."""
        if len(inputs) != self._n_in or len(outputs) != self._n_out:
            raise ValueError(f"{self.name}: expected {self._n_in} inputs and {self._n_out} outputs")
        for a in inputs + outputs:
            if a.dtype != np.float64 or not (a.flags.f_contiguous or a.ndim == 1):
                raise ValueError(f"{self.name}: buffers must be float64 and Fortran-contiguous")
        self._keep = inputs + outputs
        for i, a in enumerate(inputs):
            self._arg[i] = a.ctypes.data
        for i, a in enumerate(outputs):
            self._res[i] = a.ctypes.data
        self._call = (self._arg, self._res, self._iw.ctypes.data_as(ctypes.POINTER(_int)),
                      self._w.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), 0)

    def __call__(self) -> None:
        flag = self._fun(*self._call)
        if flag != 0:
            raise RuntimeError(f"{self.name}: compiled evaluation returned {flag}")


def compile_native(fun: ca.Function) -> NativeFunction | None:
    """``fun`` compiled (cached) and loaded, or ``None`` where no C compiler is available."""
    if not compiler_available():
        return None
    return NativeFunction(fun, compiled_library(fun))
