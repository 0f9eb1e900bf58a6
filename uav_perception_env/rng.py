"""A per-world counter-based random stream for the compiled kernels (splitmix64, ziggurat normals).

Each world owns one uint64 state, seeded at reset from that world's ``np_random`` (so a vector
env's world i equals a single env with seed s + i). A draw advances the state by the golden-ratio
increment and returns splitmix64's output (Steele, Lea, Flood 2014: "Fast splittable pseudorandom
number generators"). Normal draws use Marsaglia and Tsang's 128-layer ziggurat (2000, "The
ziggurat method for generating random variables"): one 64-bit draw in the common case (layer
from the low 7 bits, value from the high 32, independent bits), the wedges and the tail by
rejection. The stream of one world never depends on another world or on the shard it is stepped in.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, register_jitable

from ._numba_cache import inlined

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11, _S32 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11), np.uint64(32)
_LAYER_BITS = np.uint64(127)
_TWO_POW_M53 = 1.0 / 9007199254740992.0
_TWO_POW_31 = 2147483648
_UINT64_MAX = np.iinfo(np.uint64).max
ZIGGURAT_R = 3.442619855899  # start of the tail, for 128 layers
_ZIGGURAT_V = 9.91256303526217e-3  # area of each layer


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Marsaglia and Tsang's tables for 128 layers and 32-bit values: thresholds k_i, widths w_i, f(x_i)."""
    kn, wn, fn = np.zeros(128, np.int64), np.zeros(128), np.zeros(128)
    m1 = float(_TWO_POW_31)
    dn = tn = ZIGGURAT_R
    q = _ZIGGURAT_V / math.exp(-0.5 * dn * dn)
    kn[0], kn[1] = int(dn / q * m1), 0
    wn[0], wn[127] = q / m1, dn / m1
    fn[0], fn[127] = 1.0, math.exp(-0.5 * dn * dn)
    for i in range(126, 0, -1):
        dn = math.sqrt(-2.0 * math.log(_ZIGGURAT_V / dn + math.exp(-0.5 * dn * dn)))
        kn[i + 1] = int(dn / tn * m1)
        tn = dn
        fn[i] = math.exp(-0.5 * dn * dn)
        wn[i] = dn / m1
    return kn, wn, fn


ZIGGURAT_K, ZIGGURAT_W, ZIGGURAT_F = _ziggurat_tables()


@inlined
def _mix(s):
    """splitmix64's output of the state ``s`` (uint64): 64 random bits."""
    z = (s ^ (s >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@inlined
def _unit(z):
    """A uniform in [0, 1) from 64 random bits (their high 53)."""
    return float(z >> _S11) * _TWO_POW_M53


@inlined
def next_uint64(rng, b):
    """Advance world b's state in ``rng`` (uint64 array) and return the next 64 random bits."""
    s = rng[b] + _GAMMA
    rng[b] = s
    return _mix(s)


@inlined
def uniform(rng, b):
    """A uniform draw in [0, 1) (53 bits)."""
    return _unit(next_uint64(rng, b))


@register_jitable
def _gaussian_slow(s, hz, iz):
    """The ziggurat's wedges and tail (about 2.5 % of the draws), from state ``s``: (draw, state after it)."""
    while True:
        x = hz * ZIGGURAT_W[iz]
        if iz == 0:  # the tail beyond r (Marsaglia 1964)
            while True:
                s += _GAMMA
                x = -math.log(1.0 - _unit(_mix(s))) / ZIGGURAT_R
                s += _GAMMA
                y = -math.log(1.0 - _unit(_mix(s)))
                if y + y >= x * x:
                    break
            return (ZIGGURAT_R + x if hz > 0 else -ZIGGURAT_R - x), s
        s += _GAMMA
        if ZIGGURAT_F[iz] + _unit(_mix(s)) * (ZIGGURAT_F[iz - 1] - ZIGGURAT_F[iz]) < math.exp(-0.5 * x * x):
            return x, s
        s += _GAMMA
        z = _mix(s)
        iz = np.int64(z & _LAYER_BITS)
        hz = np.int64(z >> _S32) - _TWO_POW_31
        if abs(hz) < ZIGGURAT_K[iz]:
            return hz * ZIGGURAT_W[iz], s


@inlined
def gaussian_next(s):
    """A standard normal draw (ziggurat) from a world's stream state ``s`` and the state after it, ``(x, s)``.

    The same draws as :func:`gaussian`; a loop of draws keeps the state in a register and stores it once
    (``rng[b] = s`` after the loop) instead of a load and a store of ``rng[b]`` per draw.
    """
    s += _GAMMA
    z = _mix(s)
    iz = np.int64(z & _LAYER_BITS)
    hz = np.int64(z >> _S32) - _TWO_POW_31
    if abs(hz) < ZIGGURAT_K[iz]:
        return hz * ZIGGURAT_W[iz], s
    return _gaussian_slow(s, hz, iz)


@inlined
def gaussian(rng, b):
    """A standard normal draw (ziggurat) from world b's stream in ``rng``."""
    x, s = gaussian_next(rng[b])
    rng[b] = s
    return x


def seed_state(rng: np.random.Generator) -> np.uint64 | int:
    """A world's initial stream state, drawn from its generator: ``rng.integers(0, 2**64 - 1, dtype=np.uint64,
    endpoint=True)``, the generator's next 64-bit output.

    For NumPy's PCG64 (Gymnasium's ``np_random``) that draw is its raw output, which ``bit_generator.random_raw()``
    returns in a twentieth of the time (a Python int, the same bits and the same generator state after it;
    ``tests/unit/env/test_rng.py``); other bit generators take the ``integers`` call."""
    bit_generator = rng.bit_generator
    if type(bit_generator) is np.random.PCG64:
        return bit_generator.random_raw()
    return rng.integers(0, _UINT64_MAX, dtype=np.uint64, endpoint=True)


# ---- NumPy generators called from compiled code ------------------------------------------------
# A NumPy BitGenerator's C interface (numpy/random/bitgen.h) is a struct of its state pointer and four functions:
# {void *state; uint64_t (*next_uint64)(void *); uint32_t (*next_uint32)(void *); double (*next_double)(void *);
#  uint64_t (*next_raw)(void *)}. Generator.random, .integers and .bit_generator.random_raw call these.


def _bitgen_function(index: int, result: types.Type, name: str):
    """An intrinsic ``f(address) -> result`` that calls function ``index`` of the bitgen_t struct at ``address``
    (uint64) on its state: what the Generator's methods call, the same draw and the same generator state after it."""

    def typer(typingctx, address):
        def codegen(context, builder, signature, args):
            void_p = ir.IntType(8).as_pointer()
            fields = builder.inttoptr(args[0], void_p.as_pointer())
            function_type = ir.FunctionType(context.get_value_type(result), [void_p])
            function = builder.bitcast(builder.load(builder.gep(fields, [ir.Constant(ir.IntType(32), index)])),
                                       function_type.as_pointer())
            return builder.call(function, [builder.load(fields)])
        return result(types.uint64), codegen

    typer.__name__ = name
    return intrinsic(typer)


bitgen_uint64 = _bitgen_function(1, types.uint64, "bitgen_uint64")
bitgen_uint32 = _bitgen_function(2, types.uint32, "bitgen_uint32")
bitgen_double = _bitgen_function(3, types.float64, "bitgen_double")


def bitgen_addresses(rngs) -> np.ndarray:
    """The addresses of the generators' bitgen_t structs (uint64 (W,)), for :func:`bitgen_double` and its kin.

    Compiled code that calls them takes neither the generator's lock nor a reference to it: the caller holds the
    generators for the call and uses each from one thread (as every env does with its ``np_random``)."""
    return np.array([rng.bit_generator.ctypes.bit_generator.value for rng in rngs], dtype=np.uint64)


@numba.njit(cache=True, nogil=True)
def bitgen_integer(address, low, high):
    """``Generator.integers(low, high + 1)`` (int64, high - low < 2**32 - 1) of the generator at ``address``: no
    draw when low == high, else NumPy's Lemire rejection on 32-bit draws (``buffered_bounded_lemire_uint32``, the
    bit generator's own buffer of a 64-bit output's halves), the same number and generator state."""
    if high == low:
        return low
    span = np.uint64(high - low)
    span_excl = span + np.uint64(1)
    m = np.uint64(bitgen_uint32(address)) * span_excl
    leftover = m & np.uint64(0xFFFFFFFF)
    if leftover < span_excl:
        threshold = (np.uint64(0xFFFFFFFF) - span) % span_excl
        while leftover < threshold:
            m = np.uint64(bitgen_uint32(address)) * span_excl
            leftover = m & np.uint64(0xFFFFFFFF)
    return low + np.int64(m >> _S32)


@numba.njit(cache=True, nogil=True)
def _bitgen_uint64s(bitgens, out):
    for w in range(bitgens.shape[0]):
        out[w] = bitgen_uint64(bitgens[w])


def seed_states(rngs) -> np.ndarray:
    """:func:`seed_state` of each generator (uint64 (W,)), in one compiled call: the full-range ``integers`` draw is
    the bit generator's ``next_uint64`` for every NumPy bit generator (and PCG64's ``random_raw`` the same function)."""
    out = np.empty(len(rngs), dtype=np.uint64)
    _bitgen_uint64s(bitgen_addresses(rngs), out)
    return out
