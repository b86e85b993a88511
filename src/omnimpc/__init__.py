"""omnimpc: friction-compensated MPC for three-wheeled omnidirectional robots.

An implementation of Barreto S., Conceicao, Dorea, Martinez, de Pieri,
"Design and Implementation of Model-Predictive Control With Friction
Compensation on an Omnidirectional Mobile Robot", IEEE/ASME TMech 19(2), 2014.
"""

from .errors import InputError, ParameterError
from .params import TABLE_I, RobotParams, dump_params, load_params

__version__ = "0.1.0"

__all__ = [
    "InputError",
    "ParameterError",
    "RobotParams",
    "TABLE_I",
    "dump_params",
    "load_params",
    "__version__",
]
