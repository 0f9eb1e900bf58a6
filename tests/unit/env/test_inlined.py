"""The kernels' helpers (``_numba_cache.inlined``): callable from Python, compiled once per argument types,
and inlined by LLVM into a compiled caller."""

from __future__ import annotations

import re

import numba

from uav_perception_env._numba_cache import inlined


@inlined
def _scaled_sum(a, b):
    return 2.0 * a + b


def _call_twice(x):
    return _scaled_sum(x, 1.0) + _scaled_sum(1.0, x)


def test_an_inlined_helper_is_python_and_leaves_no_call_in_the_callers_code():
    assert _scaled_sum(1.0, 2.0) == 4.0  # the plain function
    jitted = numba.njit(_call_twice)
    assert jitted(3.0) == _call_twice(3.0) == 12.0
    (ir,) = jitted.inspect_llvm().values()
    caller = re.search(r"define [^\n]*_call_twice[^\n]*\{.*?\n\}", ir, re.S).group(0)
    assert "_scaled_sum" not in caller  # inlined by LLVM (the helper's own copy may remain, unused)
    assert "_scaled_sum" in ir  # it was compiled as a function of its own, then inlined

