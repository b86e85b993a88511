"""The design of MPC-COMP as a pure function: (model, tuning, options) -> the C core's data.

:func:`controller_data` does everything of docs/mpc.md that does not depend on
x(k) and the references: u_f = F sgn(x) with F = -B_d^-1 K_d (eq. 16), the
prediction (17), H and the gradient map of eqs. (20)-(21), and the
condensation of the unbounded moves onto the bounded block.  Its result,
:class:`ControllerData`, holds exactly what ``omc_config`` and ``omc_data``
of ``core/include/omnimpc/mpc.h`` need, as plain arrays and scalars, and is
shared by :class:`omnimpc.mpc.MPCComp` (which hands it to the C core through
the binding) and ``omnimpc export`` (which writes it as C constants).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import _core
from .discretize import DiscreteModel
from .errors import CompensationWarning, ParameterError
from .params import wheel_matrix

__all__ = ["ControllerData", "CompensationWarning", "controller_data", "prediction_matrices",
           "wheel_compensation", "sign_thresholds", "observer_gain",
           "CONFIG_FIELDS", "DATA_FIELDS"]

BOUNDS = {"first": 0, "horizon": 1}
UBAR = {n.removeprefix("OMC_UBAR_").lower(): v for n, v in _core.ENUMS["omc_ubar_mode"].items()}
SIGN = {n.removeprefix("OMC_SIGN_").lower(): v for n, v in _core.ENUMS["omc_sign_mode"].items()}
SOLVERS = {"ipm": _core.METHOD_IPM, "active_set": _core.METHOD_ACTIVE_SET}
COMPENSATION = ("axis", "wheel")

#: Encoder of the robot the robust sign is derived for, by default: 16 CPT x4
#: on the motor, 19:1 gear (the A-max 22's cheap magnetic encoder; docs/mpc.md sec. 11).
DEFAULT_ENCODER_CPR = 1216

# omc_config members (mpc.h) and where ControllerData holds them: the exporter
# writes one initialiser per entry, so a member added to omc_config is one line here.
CONFIG_FIELDS = (
    ("hp", "hp"), ("hu", "hu"), ("bound_all", "bound_all"), ("compensate", "compensate"),
    ("sign_mode", "sign_mode"), ("ubar_mode", "ubar_mode"),
    ("sign_threshold", "sign_threshold"), ("u_max", "u_max"),
    ("qp.method", "method"), ("qp.max_iter", "max_iter"), ("qp.tol", "tol"),
    ("qp.tau", "tau"), ("qp.warm_start", "warm_start"), ("qp.polish", "polish"),
)
# omc_data members (mpc.h), in order; None-valued arrays are NULL pointers.
DATA_FIELDS = ("F", "Mss", "Hr", "Gr", "Pz", "Pp")


def axis_equivalent(model: DiscreteModel, params) -> np.ndarray | None:
    """K_d of eq. (15) for friction that the parameters have at the wheels only.

    A per-axis controller (eq. 16) multiplies sgn(x); wheel friction multiplies the
    signs of the wheel speeds, sgn(G'x) (docs/model.md sec. 11).  For a motion along
    body axis j alone those are sgn(G[j, :]), so column j of the equivalent is
    Kw_d sgn(G[j, :]): exact for single-axis motion, an approximation in between.
    None when there is nothing to convert (axis friction given, or no wheel friction).
    """
    if np.any(model.Kd != 0.0) or model.Kwd is None or not np.any(model.Kwd != 0.0):
        return None
    if params is None:
        raise ParameterError("params", None, "friction at the wheels only: a per-axis "
                             "controller needs the robot's RobotParams to convert it")
    return model.Kwd @ np.sign(wheel_matrix(params.b, params.delta)).T


@dataclass(frozen=True, eq=False)
class ControllerData:
    """What the C core needs for one controller: ``omc_config`` and ``omc_data``.

    Scalars are the members of ``omc_config`` (``method``..``polish`` those of
    its ``omq_settings``); arrays are float64, C-contiguous, row-major as
    ``omc_data`` reads them (``Pz``, ``Pp`` None when every move is bounded).
    ``H`` and ``Gp`` (the uncondensed QP of eqs. 20-21) are kept for
    references and peers; the core does not read them.
    """

    hp: int
    hu: int
    bound_all: int
    compensate: int
    sign_mode: int
    ubar_mode: int
    sign_threshold: tuple
    u_max: float
    method: int
    max_iter: int
    tol: float
    tau: float
    warm_start: int
    polish: int
    F: np.ndarray
    Mss: np.ndarray
    Hr: np.ndarray
    Gr: np.ndarray
    Pz: np.ndarray | None
    Pp: np.ndarray | None
    H: np.ndarray
    Gp: np.ndarray
    # members added to omc_config / omc_data after these (C member name -> value; a
    # tuple is an array member, None an array left NULL): the exporter writes them too
    config_extra: dict = field(default_factory=dict)
    data_extra: dict = field(default_factory=dict)

    @property
    def S(self) -> np.ndarray | None:
        """Sign coordinates z = S x of the robust sign (None: the body axes)."""
        return self.data_extra.get("S")

    @property
    def nz(self) -> int:
        return 3 * self.hu

    @property
    def nb(self) -> int:
        return self.Hr.shape[0]

    @property
    def np_(self) -> int:
        return 6 + 3 * self.hp + 3 * self.hu

    def arrays(self) -> dict:
        """The ``omc_data`` arrays by member name (None for a NULL pointer)."""
        return {**{name: getattr(self, name) for name in DATA_FIELDS}, **self.data_extra}

    def config(self) -> dict:
        """The ``omc_config`` members by C name (``qp.tol``: a member of its settings)."""
        return {**{member: getattr(self, attr) for member, attr in CONFIG_FIELDS},
                **self.config_extra}


def prediction_matrices(model: DiscreteModel, H_p: int, H_u: int):
    """Phi (3H_p x 3) and Theta (3H_p x 3H_u) with X = Phi x(k) + Theta U (eq. 17).

    Inputs after k+H_u-1 are held at u_c(k+H_u-1), so Theta's last block
    column sums the powers that input feeds.
    """
    Ad, Bd = model.Ad, model.Bd
    powers = [np.eye(3)]
    for _ in range(H_p):
        powers.append(Ad @ powers[-1])
    Phi = np.vstack(powers[1:])
    Theta = np.zeros((3 * H_p, 3 * H_u))
    for i in range(1, H_p + 1):  # x(k+i)
        for j in range(i):  # u(k+j) reaches x(k+i) through A_d^(i-1-j) B_d
            m = min(j, H_u - 1)
            Theta[3 * (i - 1) : 3 * i, 3 * m : 3 * m + 3] += powers[i - 1 - j] @ Bd
    return Phi, Theta


def wheel_compensation(model: DiscreteModel, params) -> np.ndarray:
    """F of u_f = F sgn(omega) with friction at the wheels (docs/mpc.md sec. 11).

    -B_d^-1 Kw_d, which is diag(R_a Cw_i/(l K_t)) because B_d = Gamma B and
    Kw_d = Gamma Kw share the left factor Minv G.  A robot whose parameters
    have no wheel friction (Table I) gets the per-wheel equivalent of its
    body-axis friction: for wheel i the largest voltage eq. (16) puts on it
    for motion along one axis, max_j |F_ij|.
    """
    if np.any(params.C_wheel > 0):
        Kwd = model.Kwd if model.Kwd is not None else np.zeros((3, 3))
        return -np.linalg.solve(model.Bd, Kwd)
    F_axis = -np.linalg.solve(model.Bd, model.Kd)
    return np.diag(np.abs(F_axis).max(axis=1))


def sign_thresholds(params, tuning, wheel: bool):
    """(on, off, ref) thresholds of the robust sign (docs/mpc.md sec. 11).

    One encoder count in a sample is q = 2 pi/(cpr T_s) rad/s of wheel
    speed; on = on_counts q + 3 noise_std, off = off_counts q + noise_std,
    ref = ref_counts q.  In body axes (``wheel=False``) each is the largest
    body speed of one wheel showing that wheel speed, per axis.
    """
    q = 2.0 * math.pi / (tuning.encoder_cpr * params.T_s)
    on_c, off_c, ref_c = (float(v) for v in tuning.sign_counts)
    sig = float(tuning.noise_std)
    levels = np.array([on_c * q + 3.0 * sig, off_c * q + sig, ref_c * q])
    if wheel:
        return tuple(np.full(3, lv) for lv in levels)
    T = np.abs(np.linalg.inv(wheel_matrix(params.b, params.delta).T)) * params.r
    per_axis = T.max(axis=1)  # body speed of one wheel's unit speed
    return tuple(lv * per_axis for lv in levels)


def observer_gain(model: DiscreteModel, params, tuning) -> np.ndarray:
    """Steady-state Kalman gain L (6 x 3, filter form) of the disturbance model.

    x(k+1) = A_d x + B_d (u + d) + K_d s, d(k+1) = d, y = x (docs/mpc.md
    sec. 12).  Process noise: independent rim speeds with std sigma_x per
    sample (body covariance T T' sigma_x^2, T = (G')^-1 maps rim speeds to the
    body twist), d with std sigma_d per sample; measurement noise of the rim
    speeds sigma_y (covariance T T' sigma_y^2).  L = P C' (C P C' + R)^-1 with
    P the prior covariance of the filter's discrete Riccati equation.
    """
    from scipy.linalg import solve_discrete_are

    sx, sd, sy = tuning.observer_sigma
    if params is not None:
        T = np.linalg.inv(wheel_matrix(params.b, params.delta).T)  # body twist per rim speed
        if sy is None:
            sy = params.r * 2.0 * math.pi / (tuning.encoder_cpr * params.T_s)
    else:
        T = np.eye(3)
        if sy is None:
            sy = 0.0036
    Qx = sx**2 * T @ T.T
    Ry = sy**2 * T @ T.T
    A = np.block([[model.Ad, model.Bd], [np.zeros((3, 3)), np.eye(3)]])
    C = np.hstack([np.eye(3), np.zeros((3, 3))])
    Qn = np.block([[Qx, np.zeros((3, 3))], [np.zeros((3, 3)), sd**2 * np.eye(3)]])
    P = solve_discrete_are(A.T, C.T, Qn, Ry)
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + Ry)


def _c(a):
    return None if a is None else np.ascontiguousarray(a, dtype=float)


def controller_data(model: DiscreteModel, tuning, *, u_max: float = _core.DEFAULT_U_MAX,
                    compensation: bool = True, params=None) -> ControllerData:
    """The C core's data for MPC-COMP (or MPC-NOCOMP) of ``model`` and ``tuning``.

    Parameters
    ----------
    model : DiscreteModel
        A_d, B_d, K_d of eq. (15).
    tuning : omnimpc.mpc.MPCTuning
        Weights, horizons, bounds, options (validated by MPCTuning itself).
    u_max : float
        Voltage bound [V] when ``tuning.u_max`` is None.
    compensation : bool
        False: u_f = 0 (MPC-NOCOMP).
    params : RobotParams or None
        The robot; needed by ``compensation_model="wheel"`` and
        ``sign_at_rest="robust"`` (and the observer's noise model).  The robust
        sign and the observer go to ``config_extra`` / ``data_extra``.

    Raises
    ------
    ParameterError
        A bad u_max, a rank-deficient B_d or a Hessian that is not positive
        definite.
    """
    t = tuning
    umax = float(t.u_max if t.u_max is not None else u_max)
    if not (math.isfinite(umax) and umax > 0):
        raise ParameterError("u_max", u_max, "must be a finite voltage > 0")
    if np.linalg.matrix_rank(model.Bd) < 3:
        raise ParameterError("Bd", model.Bd.tolist(), "must have full rank (eq. 16)")
    Bd_inv = np.linalg.inv(model.Bd)
    F = -Bd_inv @ model.Kd  # u_f = F sgn(x), eq. (16)
    S = None  # sign coordinates z = S x (None: the body axes)
    wheel = getattr(t, "compensation_model", "axis") == "wheel"
    robust = t.sign_at_rest == "robust"
    if (wheel or robust) and params is None:
        raise ParameterError("params", None, "compensation_model='wheel' and "
                             "sign_at_rest='robust' need the robot's RobotParams")
    if compensation and not wheel:
        # the one check of every verb: a per-axis controller given per-wheel friction
        # (C_v = C_vn = C_w = 0, Cw* > 0) would compensate nothing (issue: identify, then
        # export MPC-COMP): it compensates the per-axis equivalent, and says so
        Kd_eq = axis_equivalent(model, params)
        if Kd_eq is not None:
            F = -Bd_inv @ Kd_eq
            warnings.warn(
                "the parameters have friction at the wheels only (Cw1..3; C_v = C_vn = C_w = "
                "0): a per-axis controller (eq. 16) compensates their per-axis equivalent "
                "(|u_f| up to " + ", ".join(f"{v:.3g}" for v in np.abs(F).sum(axis=1))
                + " V on motors 1..3); MPC-COMP-W and MPC-COMP-OF compensate them at the "
                "wheels",
                CompensationWarning, stacklevel=2)
    if wheel:
        S = wheel_matrix(params.b, params.delta).T / params.r  # omega = G'x/r
        F = wheel_compensation(model, params)
    # friction identified off per wheel: wheel i's compensation voltage scaled
    F = np.asarray(getattr(t, "friction_scale", (1.0, 1.0, 1.0)), dtype=float)[:, None] * F
    Mss = Bd_inv @ (np.eye(3) - model.Ad)  # steady input of eq. (17)
    Phi, Theta = prediction_matrices(model, t.H_p, t.H_u)
    Qc = np.kron(np.eye(t.H_p), t.Qm)
    Rc = np.kron(np.eye(t.H_u), t.Rm)
    E0 = np.zeros((3 * t.H_u, 3))
    E0[:3] = np.eye(3)
    H = 2.0 * (Theta.T @ Qc @ Theta + Rc)  # eq. (20)
    H = 0.5 * (H + H.T)
    # g = Gp @ p, p = [x; u_f; Xbar; Ubar]  (eq. 21)
    Gp = 2.0 * np.hstack([Theta.T @ Qc @ Phi, Rc @ E0, -Theta.T @ Qc, -Rc])
    if np.min(np.linalg.eigvalsh(H)) <= 1e-12 * np.max(np.abs(H)):
        raise ParameterError("Q", t.Q, "with this R the QP Hessian is not positive definite")

    nz = 3 * t.H_u
    nb = nz if t.bound == "horizon" else 3
    Hbb, Hbf, Hff = H[:nb, :nb], H[:nb, nb:], H[nb:, nb:]
    if nb < nz:  # condense the unbounded moves (their minimiser is linear)
        K = np.linalg.solve(Hff, Hbf.T).T  # Hbf Hff^-1
        Hr = Hbb - K @ Hbf.T
        Gr = Gp[:nb] - K @ Gp[nb:]
        Pz = -K.T  # U_f = Pz U_b + Pp p
        Pp = -np.linalg.solve(Hff, Gp[nb:])
    else:
        Hr, Gr, Pz, Pp = Hbb, Gp, None, None
    Hr = 0.5 * (Hr + Hr.T)
    config_extra, data_extra = {}, {}
    if robust:
        on, off, ref = sign_thresholds(params, t, wheel=S is not None)
        config_extra.update(sign_on=on, sign_off=off, sign_ref=ref)
        data_extra.update(S=_c(S))
    if getattr(t, "offset_free", False):
        config_extra.update(observer=1, d_max=umax)
        data_extra.update(Ad=_c(model.Ad), Bd=_c(model.Bd), L=_c(observer_gain(model, params, t)))
    return ControllerData(
        hp=t.H_p, hu=t.H_u, bound_all=int(nb == nz), compensate=int(bool(compensation)),
        sign_mode=SIGN[t.sign_at_rest], ubar_mode=UBAR[t.ubar],
        sign_threshold=tuple(float(v) for v in t.sign_threshold), u_max=umax,
        method=SOLVERS[t.solver], max_iter=int(t.max_iter), tol=float(t.tol),
        tau=float(t.tau), warm_start=int(_core.CONSTANTS["OMQ_DEFAULT_WARM_START"]),
        polish=int(t.polish),
        F=_c(F), Mss=_c(Mss), Hr=_c(Hr), Gr=_c(Gr), Pz=_c(Pz), Pp=_c(Pp), H=_c(H), Gp=_c(Gp),
        config_extra=config_extra, data_extra=data_extra,
    )
