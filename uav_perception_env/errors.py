"""Errors raised for invalid configuration or input."""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration value is outside its allowed range.

    The message always names the offending field and what is allowed, e.g.
    ``Platform.mass must be > 0 (got -1.0)``.
    """


def require(condition: bool, field: str, allowed: str, got: object) -> None:
    """Raise :class:`ConfigError` naming ``field`` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(f"{field} must be {allowed} (got {got!r})")
