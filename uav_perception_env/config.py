"""Resolve the env's keyword arguments (names, dicts or instances) into config objects."""

from __future__ import annotations

from typing import Any

from .camera import Camera
from .errors import ConfigError
from .platform import Platform
from .presets import get_platform
from .realism import ROBUSTNESS, Realism
from .rewards import RewardWeights
from .scenarios import Scenario, get_scenario
from .simulator import SimulationConfig

REALISM_PRESETS = {"none": Realism(), "robustness": ROBUSTNESS}


def _from(value: Any, cls: type, name: str, presets: dict | None = None):
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        try:
            return cls(**value)
        except TypeError as exc:
            raise ConfigError(f"{name}: {exc}") from exc
    if presets is not None and isinstance(value, str) and value in presets:
        return presets[value]
    allowed = f"a {cls.__name__}, a dict of its fields" + (f" or one of {sorted(presets)}" if presets else "")
    raise ConfigError(f"{name} must be {allowed} (got {value!r})")


def resolve(scenario: str | Scenario, platform: str | Platform, camera: Camera | dict | None,
            realism: Realism | dict | str | None, reward_weights: RewardWeights | dict | None,
            **sim_options: Any) -> tuple[Scenario, Platform, Camera, Realism, SimulationConfig]:
    """Validate and build every part of an env's configuration."""
    scenario_obj = get_scenario(scenario)
    platform_obj = get_platform(platform)
    camera_obj = _from(camera, Camera, "camera")
    realism_obj = _from(realism, Realism, "realism", REALISM_PRESETS)
    weights = _from(reward_weights, RewardWeights, "reward_weights")
    allowed = set(SimulationConfig.__dataclass_fields__) - {"reward_weights"}
    unknown = sorted(set(sim_options) - allowed)
    if unknown:
        raise ConfigError(f"unknown env option(s) {unknown}; allowed: scenario, platform, camera, realism, "
                          f"reward_weights, render_mode, {', '.join(sorted(allowed))}")
    config = SimulationConfig(reward_weights=weights, **sim_options)
    return scenario_obj, platform_obj, camera_obj, realism_obj, config
