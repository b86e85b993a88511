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

__all__ = ["CONTROLLERS", "EXTRA_OF", "MPC_VARIANTS", "make_controller", "mpc_variant",
           "available"]

# The MPC-COMP family: one C core, options of MPCTuning.  A variant is a function of
# the robot parameters giving (MPCTuning fields, compensation on); variants with the
# robust sign also take the sensor options.  omnimpc.export exports exactly these.
MPC_VARIANTS = {
    # the paper's controller: sgn(0) = 0
    "MPC-COMP": lambda p: ({}, True),
    # the same with the reference's sign where the robot is measured at rest
    "MPC-COMP-REF": lambda p: ({"sign_at_rest": "reference"}, True),
    # per-wheel compensation from the signs of the wheel speeds, with the robust
    # sign (thresholds in encoder counts, hysteresis, reference at rest)
    "MPC-COMP-W": lambda p: ({"compensation_model": _where(p), "sign_at_rest": "robust"}, True),
    # MPC-COMP-W with offset-free action: input disturbance per wheel, Kalman
    # filter, steady-state target (Pannocchia & Rawlings 2003)
    "MPC-COMP-OF": lambda p: ({"compensation_model": _where(p), "sign_at_rest": "robust",
                               "offset_free": True, "ubar": "steady"}, True),
    # the same MPC without friction compensation (u_f = 0)
    "MPC-NOCOMP": lambda p: ({}, False),
}


def mpc_variant(name: str, params: RobotParams, sensor: dict | None = None,
                tuning: dict | None = None) -> tuple:
    """(MPCTuning, compensation) of the MPC variant ``name`` for ``params``.

    ``tuning`` holds MPCTuning fields to start from (a command line's); the
    variant's own fields win, and ``sensor`` (encoder_cpr, noise_std) is added
    where the variant has the robust sign."""
    if name not in MPC_VARIANTS:
        raise ParameterError("controller", name, "does not run in the C core; it runs there: "
                             + ", ".join(MPC_VARIANTS))
    fields, compensation = MPC_VARIANTS[name](params)
    fields = {**(tuning or {}), **fields}
    if fields.get("sign_at_rest") == "robust":
        fields.update(sensor or {})
    return MPCTuning(**fields), compensation


def _mpc(name: str):
    def make(d, p, s):
        t, comp = mpc_variant(name, p, s)
        return MPCComp(d, t, u_max=p.u_max, compensation=comp, name=name, params=p)
    return make


CONTROLLERS = {
    **{name: _mpc(name) for name in MPC_VARIANTS},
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
    ``exported:DIR`` (or ``exported-float:DIR``) is the controller ``omnimpc export``
    wrote into DIR, compiled for this machine (:mod:`omnimpc.sil`: software in the
    loop); its options are those it was exported with.
    """
    from .sil import ExportedController, parse_spec

    spec = parse_spec(name)
    if spec is not None:
        return ExportedController(spec[0], single=spec[1])
    if name not in CONTROLLERS:
        raise ParameterError("controller", name, f"must be one of {', '.join(CONTROLLERS)} "
                             "or exported:DIR")
    sensor = {"noise_std": float(noise_std)}
    if encoder_cpr is not None:
        sensor["encoder_cpr"] = encoder_cpr
    return CONTROLLERS[name](discretize(continuous_model(params)), params, sensor)
