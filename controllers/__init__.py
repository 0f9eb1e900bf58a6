"""Policies for the UAV perception envs: the perception-aware RTI NMPC of the thesis.

``from controllers import NMPCPolicy``; ``NMPCPolicy.from_env(env)`` builds it from an env's
configuration. The modules: :mod:`.model` (CasADi model from the simulator's dynamics),
:mod:`.ocp` (output, weights, constraints), :mod:`.linearization`, :mod:`.qp_structure`,
:mod:`.qp` and :mod:`.riccati` (QP backends), :mod:`.rti` (RTI/SQP), :mod:`.ipopt` (IPOPT reference),
:mod:`.prediction`, :mod:`.policy`, :mod:`.batch` (one NMPC per world of a vector env, over threads),
:mod:`.disturbance` (the model-error estimate of the offset-free
option, ``NMPCConfig(disturbance_observer=True)``, and of the residual agent's observation).
"""

from .batch import BatchNMPCPolicy
from .ocp import OCPOptions, PerceptionOCP
from .policy import FallbackRung, NMPCConfig, NMPCPolicy
from .qp import HPIPMSettings, OSQPSettings, PIQPSettings, QPStatus
from .riccati import RiccatiSettings
from .rti import RTIOptions, RTISolver
from .weights import NMPCWeights, follower, follower_view, tracking

__all__ = ["BatchNMPCPolicy", "FallbackRung", "HPIPMSettings", "NMPCConfig", "NMPCPolicy", "NMPCWeights",
           "OCPOptions", "OSQPSettings", "PIQPSettings", "PerceptionOCP", "QPStatus", "RTIOptions", "RTISolver",
           "RiccatiSettings", "follower", "follower_view", "tracking"]
