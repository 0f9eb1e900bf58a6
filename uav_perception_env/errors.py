"""Errors raised for invalid configuration or input."""

from __future__ import annotations

import numbers

import numpy as np


class ConfigError(ValueError):
    """A configuration value is outside its allowed range.

    The message always names the offending field and what is allowed, e.g.
    ``Platform.mass must be > 0 (got -1.0)``.
    """


def require(condition: bool, field: str, allowed: str, got: object) -> None:
    """Raise :class:`ConfigError` naming ``field`` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(f"{field} must be {allowed} (got {got!r})")


def require_number(value: object, field: str, *, integer: bool = False) -> None:
    """Raise :class:`ConfigError` naming ``field`` unless ``value`` is a real number (an integer if
    ``integer``); a bool or a numeric string is refused, so a typo fails here rather than deep in numpy."""
    kind = numbers.Integral if integer else numbers.Real
    if isinstance(value, bool | np.bool_) or not isinstance(value, kind):
        expected = "an integer" if integer else "a real number"
        raise ConfigError(f"{field} must be {expected} (got {value!r} of type {type(value).__name__})")
