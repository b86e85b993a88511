"""omnimpc: friction-compensated MPC for three-wheeled omnidirectional robots.

An implementation of Barreto S., Conceicao, Dorea, Martinez, de Pieri,
"Design and Implementation of Model-Predictive Control With Friction
Compensation on an Omnidirectional Mobile Robot", IEEE/ASME TMech 19(2), 2014.
"""

from ._core import VERSION as __version__  # OMNIMPC_VERSION of omnimpc/omnimpc.h
from .errors import InputError, ParameterError
from .params import TABLE_I, RobotParams, dump_params, load_params

__all__ = [
    "InputError",
    "ParameterError",
    "RobotParams",
    "TABLE_I",
    "dump_params",
    "load_params",
    "__version__",
]
