"""Resolve the env's keyword arguments (names, dicts or instances) into config objects."""

from __future__ import annotations

from typing import Any

from .camera import Camera
from .errors import ConfigError
from .named import resolve_named
from .platform import Platform
from .presets import get_platform
from .realism import ROBUSTNESS, Realism
from .rewards import RewardWeights
from .scenarios import Scenario, get_scenario
from .simulator import SimulationConfig

REALISM_PRESETS = {"none": Realism, "robustness": lambda: ROBUSTNESS}


def resolve(scenario: str | Scenario, platform: str | Platform, camera: Camera | dict | None,
            realism: Realism | dict | str | None, reward_weights: RewardWeights | dict | None,
            **sim_options: Any) -> tuple[Scenario, Platform, Camera, Realism, SimulationConfig]:
    """Validate and build every part of an env's configuration."""
    scenario_obj = get_scenario(scenario)
    platform_obj = get_platform(platform)
    camera_obj = resolve_named(camera, Camera, "camera", fields=True, none_is_default=True)
    realism_obj = resolve_named(realism, Realism, "realism", REALISM_PRESETS, fields=True, none_is_default=True)
    weights = resolve_named(reward_weights, RewardWeights, "reward_weights", fields=True, none_is_default=True)
    allowed = set(SimulationConfig.__dataclass_fields__) - {"reward_weights"}
    unknown = sorted(set(sim_options) - allowed)
    if unknown:
        raise ConfigError(f"unknown env option(s) {unknown}; allowed: scenario, platform, camera, realism, "
                          f"reward_weights, render_mode, {', '.join(sorted(allowed))}")
    config = SimulationConfig(reward_weights=weights, **sim_options)
    return scenario_obj, platform_obj, camera_obj, realism_obj, config
