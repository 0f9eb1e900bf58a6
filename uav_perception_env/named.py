"""One resolver for the arguments that take a preset name or an instance (platform, scenario, camera,
realism, reward weights, NMPC weights)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from .errors import ConfigError

T = TypeVar("T")


def resolve_named(value: Any, cls: type[T], field: str, presets: Mapping[str, Callable[[], T]] | None = None, *,
                  fields: bool = False, none_is_default: bool = False) -> T:
    """``value`` if it is a ``cls``; ``presets[value]()`` for a preset's name; ``cls(**value)`` for a dict
    of its fields (if ``fields``); ``cls()`` for ``None`` (if ``none_is_default``).

    Raises:
        ConfigError: naming ``field`` and what it accepts, for anything else.
    """
    if isinstance(value, cls):
        return value
    if value is None and none_is_default:
        return cls()
    if presets is not None and isinstance(value, str) and value in presets:
        return presets[value]()
    if fields and isinstance(value, dict):
        try:
            return cls(**value)
        except TypeError as exc:
            raise ConfigError(f"{field}: {exc}") from exc
    allowed = [f"a {cls.__name__}"] + (["a dict of its fields"] if fields else []) + (
        [f"one of {sorted(presets)}"] if presets else [])
    text = allowed[0] if len(allowed) == 1 else ", ".join(allowed[:-1]) + " or " + allowed[-1]
    raise ConfigError(f"{field} must be {text} (got {value!r})")
