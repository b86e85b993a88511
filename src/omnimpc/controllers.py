"""The controllers the experiments compare, by name: adding one is one line here.

Each factory takes the controller's model (DiscreteModel at T_s), the
robot parameters it was built from and the sensor options (encoder counts per
wheel revolution, measured noise: the robust sign's thresholds), and returns
an object with ``name``, ``H_p``, ``reset()`` and ``step(x, xbar)`` (see
omnimpc.loop).
"""

from __future__ import annotations

from .discretize import discretize
from .errors import MissingExtraError, ParameterError, has_extra, require_extra
from .model import continuous_model
from .mpc import MPCComp, MPCTuning
from .params import RobotParams

__all__ = ["CONTROLLERS", "EXTRA_OF", "make_controller", "available"]

CONTROLLERS = {
    # the paper's controller: sgn(0) = 0
    "MPC-COMP": lambda d, p, s: MPCComp(d, u_max=p.u_max, params=p),
    # the same with the reference's sign where the robot is measured at rest
    "MPC-COMP-REF": lambda d, p, s: MPCComp(
        d, MPCTuning(sign_at_rest="reference"), u_max=p.u_max, name="MPC-COMP-REF", params=p
    ),
    # per-wheel compensation from the signs of the wheel speeds, with the robust
    # sign (thresholds in encoder counts, hysteresis, reference at rest)
    "MPC-COMP-W": lambda d, p, s: MPCComp(
        d, MPCTuning(compensation_model=_where(p), sign_at_rest="robust", **s),
        u_max=p.u_max, name="MPC-COMP-W", params=p),
    # MPC-COMP-W with offset-free action: input disturbance per wheel, Kalman
    # filter, steady-state target (Pannocchia & Rawlings 2003)
    "MPC-COMP-OF": lambda d, p, s: MPCComp(
        d, MPCTuning(compensation_model=_where(p), sign_at_rest="robust", offset_free=True,
                     ubar="steady", **s),
        u_max=p.u_max, name="MPC-COMP-OF", params=p),
    # the same MPC without friction compensation (u_f = 0)
    "MPC-NOCOMP": lambda d, p, s: MPCComp(d, u_max=p.u_max, compensation=False, params=p),
    # Araujo et al. (2011), the paper's comparison: incremental model, LMI cost bound
    "MPC-LMI": lambda d, p, s: _lmi(d, p),
    # PI per body axis with anti-windup (gains from the model)
    "PID": lambda d, p, s: _pid(d, p),
}


#: controller -> the optional extra it needs (the others need only the plain install)
EXTRA_OF = {"MPC-LMI": "lmi"}


def available(names) -> tuple[list[str], list[str]]:
    """Split ``names`` into those this installation can build and notes on the others.

    A figure runs the controllers it can and says which it skipped and how to add them
    (``MissingExtraError``'s text).
    """
    ok, skipped = [], []
    for n in names:
        extra = EXTRA_OF.get(n)
        if extra is None or has_extra(extra):
            ok.append(n)
        else:
            skipped.append(str(MissingExtraError(n, extra)) + "; skipped")
    return ok, skipped


def _where(p: RobotParams) -> str:
    """Compensate the friction the parameters have: at the wheels (Cw1..3, docs/mpc.md
    sec. 11) if they have any, else on the body axes (eq. 16, Table I)."""
    return "wheel" if any(c > 0 for c in p.C_wheel) else "axis"


def _lmi(d, p):
    require_extra("lmi", "MPC-LMI")  # cvxpy: imported only when used
    from .baselines.lmi import MPCLMI, LMITuning

    return MPCLMI(d, LMITuning(u_max=p.u_max))


def _pid(d, p):
    from .baselines.pid import PID

    return PID(continuous_model(p), d, u_max=p.u_max)


def make_controller(name: str, params: RobotParams, *, encoder_cpr: int | None = None,
                    noise_std: float = 0.0):
    """Build controller ``name`` (a key of :data:`CONTROLLERS`) for a robot.

    ``encoder_cpr`` (counts per wheel revolution; None: 1216) and ``noise_std``
    (measured wheel-speed noise [rad/s]) set the thresholds of the robust sign
    of MPC-COMP-W and MPC-COMP-OF (docs/mpc.md sec. 11); the others ignore them.
    """
    if name not in CONTROLLERS:
        raise ParameterError("controller", name, f"must be one of {', '.join(CONTROLLERS)}")
    sensor = {"noise_std": float(noise_std)}
    if encoder_cpr is not None:
        sensor["encoder_cpr"] = encoder_cpr
    return CONTROLLERS[name](discretize(continuous_model(params)), params, sensor)
