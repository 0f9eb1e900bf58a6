"""Helpers shared by the env tests (actions from rotor rates, rollouts)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from uav_perception_env import Platform


def rate_action(platform: Platform, omega: np.ndarray | float) -> np.ndarray:
    """The rate-mode action that commands rotor rates ``omega`` [Hz] (inverse of kernels._rotor_input)."""
    omega = np.broadcast_to(np.asarray(omega, dtype=np.float64), (platform.num_rotors,))
    return 2.0 * (omega - platform.omega_min) / (platform.omega_max - platform.omega_min) - 1.0


def hover_action(platform: Platform) -> np.ndarray:
    """Rate-mode action holding every rotor at the platform's hover rate."""
    return rate_action(platform, platform.hover_omega)


def canonical(value: Any) -> Any:
    """A comparable form of an info value: dataclasses (Scenario, Platform) field by field, arrays by content.

    A reset's ``scenario`` and ``plant`` compare by identity otherwise, which fails across the
    processes of an async vector env.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return type(value).__name__, tuple((f.name, canonical(getattr(value, f.name)))
                                           for f in dataclasses.fields(value))
    if isinstance(value, np.ndarray):
        return value.dtype.str, value.shape, tuple(canonical(v) for v in value.ravel().tolist())
    if isinstance(value, tuple | list):
        return tuple(canonical(v) for v in value)
    return value


def assert_info_equal(a: dict, b: dict, path: str = "info") -> None:
    """Two infos (single or vector) have the same keys, dtypes, shapes and values (NaN equal to NaN)."""
    assert sorted(a) == sorted(b), f"{path}: keys {sorted(a)} != {sorted(b)}"
    for key, va in a.items():
        vb = b[key]
        where = f"{path}[{key!r}]"
        if isinstance(va, dict):
            assert isinstance(vb, dict), where
            assert_info_equal(va, vb, where)
        elif isinstance(va, np.ndarray) and va.dtype != object:
            assert isinstance(vb, np.ndarray) and vb.dtype == va.dtype and vb.shape == va.shape, \
                f"{where}: {va.dtype}{va.shape} != {getattr(vb, 'dtype', type(vb))}{getattr(vb, 'shape', '')}"
            np.testing.assert_array_equal(va, vb, err_msg=where)
        else:
            assert type(vb) is type(va), f"{where}: {type(va).__name__} != {type(vb).__name__}"
            ca, cb = canonical(va), canonical(vb)
            assert ca == cb or (isinstance(va, float) and np.isnan(va) and np.isnan(vb)), f"{where}: {va!r} != {vb!r}"


def unstack_info(info: dict, i: int) -> dict:
    """World ``i``'s entries of a vector env's info (the keys its masks mark), as a single env reports them."""
    out = {}
    for key, value in info.items():
        if key.startswith("_") or not info["_" + key][i]:
            continue
        if isinstance(value, dict):
            out[key] = unstack_info(value, i)
        else:
            item = value[i]
            out[key] = item.item() if isinstance(item, np.generic) else item
    return out
