"""Compile CasADi functions to C once (gcc), cache the library, call it through ctypes.

The cache key is a hash of the function's serialised expression graph, the CasADi version and the
code generator's options, so a changed problem (platform, camera, options, CasADi version) gets its
own library; each library is loaded once per process (:func:`~controllers.build.shared_library`).
The library's entry point is called directly with preallocated numpy buffers (no per-call conversion). Without a C
compiler the caller falls back to CasADi's virtual machine (same numbers, about 10x slower),
with a warning. Compiling, caching and loading: :mod:`.build`.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

import casadi as ca
import numpy as np

from .build import CACHE_ENV, cache_dir, cache_key, compile_shared, compiler_available, shared_library, warn_no_compiler

__all__ = ["CACHE_ENV", "NativeFunction", "cache_dir", "check_dense", "compile_native", "compiled_library",
           "compiler_available"]

CODEGEN_OPTIONS = {"with_header": False, "casadi_int": "long long int"}
FLAGS = ("-O2",)
_int = ctypes.c_longlong  # casadi_int


def _library_args(fun: ca.Function, flags: tuple[str, ...]) -> tuple:
    """(name, key, write_source, flags) of ``fun``'s library for :mod:`.build`."""
    name = fun.name()

    def write_source(tmp: Path) -> Path:
        cg = ca.CodeGenerator(f"{name}.c", CODEGEN_OPTIONS)
        cg.add(fun)
        cg.generate(str(tmp) + os.sep)
        return tmp / f"{name}.c"

    key = cache_key(fun.serialize(), repr(flags), ca.__version__, repr(sorted(CODEGEN_OPTIONS.items())))
    return name, key, write_source, flags


def compiled_library(fun: ca.Function, flags: tuple[str, ...] = FLAGS) -> Path:
    """Path of the shared library of ``fun`` (generated and compiled on a cache miss, see :mod:`.build`)."""
    return compile_shared(*_library_args(fun, flags))


class NativeFunction:
    """A compiled CasADi function called with fixed numpy input and output buffers."""

    def __init__(self, fun: ca.Function, lib: ctypes.CDLL) -> None:
        self.name = fun.name()
        self._lib = lib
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
        self._in_sizes = [fun.numel_in(i) for i in range(self._n_in)]
        self._out_sizes = [fun.numel_out(i) for i in range(self._n_out)]
        self._keep: list[np.ndarray] = []

    def bind(self, inputs: list[np.ndarray], outputs: list[np.ndarray]) -> None:
        """Use these (Fortran-ordered, float64) arrays as the inputs and outputs of every call."""
        if len(inputs) != self._n_in or len(outputs) != self._n_out:
            raise ValueError(f"{self.name}: expected {self._n_in} inputs and {self._n_out} outputs")
        for a in inputs + outputs:
            if a.dtype != np.float64 or not (a.flags.f_contiguous or a.ndim == 1):
                raise ValueError(f"{self.name}: buffers must be float64 and Fortran-contiguous")
        for kind, arrays, sizes in (("input", inputs, self._in_sizes), ("output", outputs, self._out_sizes)):
            for i, (a, size) in enumerate(zip(arrays, sizes, strict=True)):
                if a.size != size:
                    raise ValueError(f"{self.name}: {kind} {i} needs a buffer of {size} entries (got {a.size})")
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


def check_dense(fun: ca.Function) -> None:
    """Refuse a function with a sparse input or output.

    The generated C reads and writes the structural nonzeros only, so a sparse output bound to a
    dense buffer would pack its nonzeros into the first entries (a Gauss-Newton gradient whose
    zero-weight rows were structural zeros once put d||p_tgt - p|| / dp on omega_z). Densify it.
    """
    for kind, n, sparsity, name in (("input", fun.n_in(), fun.sparsity_in, fun.name_in),
                                    ("output", fun.n_out(), fun.sparsity_out, fun.name_out)):
        for i in range(n):
            if not sparsity(i).is_dense():
                raise ValueError(f"{fun.name()}: {kind} {name(i)!r} is sparse ({sparsity(i).nnz()} of "
                                 f"{sparsity(i).numel()} entries); compiled buffers are dense, densify it")


def compile_native(fun: ca.Function) -> NativeFunction | None:
    """``fun`` compiled (cached) and loaded, or ``None`` (with a one-time warning) without a C compiler.

    Every input and output must be dense (:func:`check_dense`).
    """
    check_dense(fun)
    if not compiler_available():
        warn_no_compiler()
        return None
    return NativeFunction(fun, shared_library(*_library_args(fun, FLAGS)))
