"""uav-perception-env: Gymnasium envs for multirotors that keep a target in view.

Importing the package registers the ids (``UAVPerception/Follow-v0`` and friends). It does not
import CasADi (the NMPC in ``controllers`` does).
"""

from . import _numba_cache  # noqa: F401  (first: the kernels' shared numba cache, before any kernel is defined)
from .autopilot import AutopilotGains, multirotor_flight
from .camera import Camera
from .env import UAVPerceptionEnv
from .errors import ConfigError
from .motion import BodyPath, constant_velocity, static, waypoints
from .observation import ObservationLayout
from .platform import Platform
from .presets import PRESETS, get_platform
from .realism import ROBUSTNESS, Realism
from .registration import ENV_IDS, register_envs
from .rewards import RewardWeights
from .scenarios import SCENARIOS, Randomization, Scenario, get_scenario
from .sensing import Sensing
from .simulator import SimulationConfig
from .vector_env import UAVPerceptionVectorEnv

register_envs()

__all__ = [
    "AutopilotGains",
    "BodyPath",
    "Camera",
    "ConfigError",
    "ENV_IDS",
    "ObservationLayout",
    "PRESETS",
    "Platform",
    "ROBUSTNESS",
    "Randomization",
    "Realism",
    "RewardWeights",
    "SCENARIOS",
    "Scenario",
    "Sensing",
    "SimulationConfig",
    "UAVPerceptionEnv",
    "UAVPerceptionVectorEnv",
    "constant_velocity",
    "get_platform",
    "get_scenario",
    "multirotor_flight",
    "register_envs",
    "static",
    "waypoints",
]
__version__ = "0.1.0"
