"""The controllers the experiments compare, by name: adding one is one line here.

Each factory takes the controller's model (DiscreteModel at T_s) and the
robot parameters it was built from, and returns an object with ``name``,
``H_p``, ``reset()`` and ``step(x, xbar)`` (see omnimpc.loop).
"""

from __future__ import annotations

from .discretize import discretize
from .errors import ParameterError
from .model import continuous_model
from .mpc import MPCComp, MPCTuning
from .params import RobotParams

__all__ = ["CONTROLLERS", "make_controller"]

CONTROLLERS = {
    # the paper's controller: sgn(0) = 0
    "MPC-COMP": lambda d, p: MPCComp(d, u_max=p.u_max, params=p),
    # the same with the reference's sign where the robot is measured at rest
    "MPC-COMP-REF": lambda d, p: MPCComp(
        d, MPCTuning(sign_at_rest="reference"), u_max=p.u_max, name="MPC-COMP-REF", params=p
    ),
    # the same MPC without friction compensation (u_f = 0)
    "MPC-NOCOMP": lambda d, p: MPCComp(d, u_max=p.u_max, compensation=False, params=p),
    # Araujo et al. (2011), the paper's comparison: incremental model, LMI cost bound
    "MPC-LMI": lambda d, p: _lmi(d, p),
    # PI per body axis with anti-windup (gains from the model)
    "PID": lambda d, p: _pid(d, p),
}


def _lmi(d, p):
    try:  # cvxpy: imported only when used, and only installed with the extra
        from .baselines.lmi import MPCLMI, LMITuning
    except ImportError as exc:
        if exc.name not in ("cvxpy", "clarabel"):
            raise
        raise ParameterError("controller", "MPC-LMI", "needs the optional extra: "
                             "pip install 'omnimpc[lmi]'") from exc

    return MPCLMI(d, LMITuning(u_max=p.u_max))


def _pid(d, p):
    from .baselines.pid import PID

    return PID(continuous_model(p), d, u_max=p.u_max)


def make_controller(name: str, params: RobotParams):
    """Build controller ``name`` (a key of :data:`CONTROLLERS`) for a robot."""
    if name not in CONTROLLERS:
        raise ParameterError("controller", name, f"must be one of {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name](discretize(continuous_model(params)), params)
