"""MPC-COMP: linear MPC on the body velocities with friction compensation (eqs. 16-23).

Per step the input is u(k) = u_c(k) + u_f(k) with B_d u_f = -K_d sgn(x(k))
(eq. 16), so the prediction is linear in u_c (eq. 17):
x(k+i+1) = A_d x(k+i) + B_d u_c(k+i), inputs held after H_u.  The cost (18)

    sum_{i=1..H_p} |x(k+i) - xbar(k+i)|_Q^2 + sum_{j=0..H_u-1} |u(k+j) - ubar(k+j)|_R^2

with u(k) = u_c(k) + u_f(k) and u(k+j) = u_c(k+j) for j > 0 (why R_c of
eq. 20 couples the first and last blocks) is a QP in U = [u_c(k), ...,
u_c(k+H_u-1)] once u_f is eliminated: eq. (16) has the unique solution
u_f = -B_d^-1 K_d sgn(x) (B_d has full rank), which is the equality
constraint A_E u_a = b_E of eq. (22).  Then

    H = 2 (Theta' Q_c Theta + R_c)        (eq. 20, factor 2 for the 1/2 U'HU form)
    g = 2 (Theta' Q_c (Phi x - Xbar) + R_c (E_0 u_f - Ubar))      (eq. 21 = -G)

and eq. (23) becomes bounds -u_max - u_f <= u_c(k) <= u_max - u_f.  (The
paper's eq. 21 writes u_a where it means ubar.)  Everything but x, the
references and sgn(x) is fixed, so H, its condensation onto the bounded
block and every gradient map are computed here once; the step is one C
call (core/src/mpc.c) that runs the interior-point method of eqs. (24)-(29)
or the exact active-set method on the bounded block only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import _core
from .contracts import Status
from .design import (  # noqa: F401  (re-exported: the design helpers lived here)
    BOUNDS,
    COMPENSATION,
    DEFAULT_ENCODER_CPR,
    SIGN,
    SOLVERS,
    UBAR,
    controller_data,
    observer_gain,
    prediction_matrices,
    sign_thresholds,
    wheel_compensation,
)
from .discretize import DiscreteModel
from .errors import ParameterError
from .params import RobotParams, check_sample_time

__all__ = ["MPCTuning", "MPCComp", "Status", "StepResult"]

StepResult = _core.StepResult


_BOUNDS, _UBAR, _SIGN, _SOLVERS = BOUNDS, UBAR, SIGN, SOLVERS
_COMPENSATION = COMPENSATION


def _weight(name: str, value) -> np.ndarray:
    W = np.asarray(value, dtype=float)
    if W.ndim == 0:
        W = W * np.eye(3)
    elif W.ndim == 1 and W.shape == (3,):
        W = np.diag(W)
    if W.shape != (3, 3) or not np.all(np.isfinite(W)):
        raise ParameterError(name, value, "must be a scalar, 3 diagonal values or a 3x3 matrix")
    if not np.allclose(W, W.T, rtol=1e-12, atol=1e-14):
        raise ParameterError(name, value, "must be symmetric")
    if np.min(np.linalg.eigvalsh(W)) < 0.0:
        raise ParameterError(name, value, "must be positive semidefinite")
    return W


@dataclass(frozen=True)
class MPCTuning:
    """Tuning of MPC-COMP; the defaults are the paper's (Sec. IV).

    Attributes
    ----------
    Q, R : float, (3,) or (3, 3)
        State and input weights (scalar -> scalar * I).  Paper: Q = 100 I, R = 0.01 I.
    H_p, H_u : int
        Prediction and control horizons [samples], 1 <= H_u <= H_p, H_u <=
        ``_core.HU_MAX`` (16), H_p <= ``_core.HP_MAX`` (64).  Paper: 3, 3.
    u_max : float or None
        Voltage bound [V]; None takes the robot's ``u_max`` (6 V).
    bound : {"first", "horizon"}
        ``"first"`` bounds u(k) only (the paper, eq. 23); ``"horizon"`` also
        bounds u(k+1..k+H_u-1).
    ubar : {"zero", "steady", "given"}
        Input reference: 0 (the paper); the steady-state input of the
        reference, B_d^-1 ((I - A_d) xbar - K_d sgn(xbar)) for u(k) and
        B_d^-1 (I - A_d) xbar for the later, compensation-free moves; or
        passed to ``step``.
    sign_at_rest : {"zero", "reference"}
        ``"zero"``: sgn(0) = 0 as in the paper, so a robot measured at rest
        gets no compensation.  ``"reference"``: where |x_i| <= sign_threshold_i
        the sign of xbar_i(k+1) is used instead.
    sign_threshold : (3,)
        [m/s, m/s, rad/s] for ``"reference"``; default (0.01, 0.01, 0.05),
        ``OMC_DEFAULT_SIGN_THRESHOLD_*``.
    solver : {"ipm", "active_set"}
        The paper's primal-dual interior-point method (eqs. 24-29, Mehrotra
        predictor-corrector, tau = 0.995) or the exact active-set method.
    max_iter, tol, tau : int, float, float
        Solver iteration limit (1..``_core.MAX_ITER_LIMIT``), KKT tolerance,
        fraction to the boundary (eq. 29); defaults ``OMQ_DEFAULT_*`` of
        ``omnimpc/boxqp.h`` (50, 1e-10, 0.995).
    compensation_model : {"axis", "wheel"}
        ``"axis"``: u_f = -B_d^-1 K_d sgn(x) (eq. 16, the paper).  ``"wheel"``:
        friction at the wheels, u_f,i = (R_a/(l K_t)) Cw_i sgn(omega_i) from
        the sign of wheel i's speed omega = G'x/r (docs/mpc.md sec. 11; needs
        ``params`` in :class:`MPCComp`).
    encoder_cpr : int
        Encoder counts per wheel revolution the robust sign is derived for
        (default 1216).  One count in a sample is q = 2 pi/(cpr T_s) rad/s.
    noise_std : float
        Measured noise of the wheel speeds [rad/s] (std), added to the thresholds.
    sign_counts : (on, off, ref)
        ``sign_at_rest="robust"``: a wheel (or axis) speed moves once it is
        >= on q + 3 noise_std, keeps moving while > off q + noise_std
        (hysteresis), and at rest takes the sign of the reference's next step
        where that is > ref q.  Default (2.5, 0.5, 0.5) counts per sample.
    offset_free : bool
        Offset-free MPC (docs/mpc.md sec. 12): a constant input disturbance d
        per wheel, estimated by a steady-state Kalman filter on
        x+ = A_d x + B_d (u + d) + K_d s, d+ = d; every move gets -d_hat.
    observer_sigma : (x, d, y)
        Kalman filter standard deviations: process noise on the rim speeds
        [m/s per sample], random walk of d [V per sample], measurement noise of
        the rim speeds [m/s]; the y entry None uses one encoder count, r q.
    friction_scale : (3,)
        The identified friction against the model's, per wheel: the compensation's
        voltage on wheel i (row i of F, u_f = F sgn) is scaled by friction_scale[i].
        Default (1, 1, 1); (0.5, 1, 2) is friction identified 50 % low at wheel 1 and
        100 % high at wheel 3 (the robustness study of benchmarks/sweep_friction.toml).
    polish : {0, 1, 2}
        Interior point only: 0 is the paper's method alone (eqs. 24-29);
        1 adds a crossover to the active set after convergence (exact
        solution); 2 (default) also tries the active set the iterates point at
        once mu is small, which ends most solves in 2-3 Newton steps.  Without
        polish an IPM converges like sqrt(mu) on degenerate steps (a bound
        active with a zero multiplier): use tol <= 1e-14 for 1e-6 V.
    """

    Q: object = 100.0
    R: object = 0.01
    H_p: int = _core.DEFAULT_HP
    H_u: int = _core.DEFAULT_HU
    u_max: float | None = None
    bound: str = "first"
    ubar: str = "zero"
    sign_at_rest: str = "zero"
    sign_threshold: tuple = _core.DEFAULT_SIGN_THRESHOLD
    solver: str = "ipm"
    max_iter: int = _core.DEFAULT_MAX_ITER
    tol: float = _core.DEFAULT_TOL
    tau: float = _core.DEFAULT_TAU
    polish: int = _core.DEFAULT_POLISH
    compensation_model: str = "axis"
    encoder_cpr: int = DEFAULT_ENCODER_CPR
    noise_std: float = 0.0
    sign_counts: tuple = (2.5, 0.5, 0.5)
    offset_free: bool = False
    observer_sigma: tuple = (0.01, 0.05, None)
    friction_scale: tuple = (1.0, 1.0, 1.0)
    Qm: np.ndarray = field(init=False, repr=False, compare=False)
    Rm: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "Qm", _weight("Q", self.Q))
        object.__setattr__(self, "Rm", _weight("R", self.R))
        for name, lo, hi in (("H_u", 1, _core.HU_MAX), ("H_p", 1, _core.HP_MAX)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise ParameterError(name, v, f"must be an integer in {lo}..{hi}")
        if self.H_p < self.H_u:
            raise ParameterError("H_p", self.H_p, f"must be >= H_u = {self.H_u}")
        if self.u_max is not None and not (math.isfinite(self.u_max) and self.u_max > 0):
            raise ParameterError("u_max", self.u_max, "must be a finite voltage > 0")
        for name, table in (("bound", _BOUNDS), ("ubar", _UBAR), ("sign_at_rest", _SIGN),
                            ("solver", _SOLVERS)):
            if getattr(self, name) not in table:
                raise ParameterError(name, getattr(self, name), f"must be one of {list(table)}")
        thr = np.asarray(self.sign_threshold, dtype=float)
        if thr.shape != (3,) or not np.all(np.isfinite(thr)) or np.any(thr < 0):
            raise ParameterError("sign_threshold", self.sign_threshold, "need 3 values >= 0")
        if not (isinstance(self.max_iter, int) and 1 <= self.max_iter <= _core.MAX_ITER_LIMIT):
            raise ParameterError("max_iter", self.max_iter,
                                 f"must be an integer in 1..{_core.MAX_ITER_LIMIT}")
        if not (0.0 < self.tol < 1.0):
            raise ParameterError("tol", self.tol, "must be in (0, 1)")
        if not (0.0 < self.tau < 1.0):
            raise ParameterError("tau", self.tau, "must be in (0, 1)")
        if self.polish not in (0, 1, 2):
            raise ParameterError("polish", self.polish, "must be 0, 1 or 2")
        if self.compensation_model not in _COMPENSATION:
            raise ParameterError("compensation_model", self.compensation_model,
                                 f"must be one of {list(_COMPENSATION)}")
        cpr = self.encoder_cpr
        if isinstance(cpr, bool) or not isinstance(cpr, (int, np.integer)) or cpr < 1:
            raise ParameterError("encoder_cpr", cpr, "must be a positive integer")
        if not (isinstance(self.noise_std, (int, float)) and math.isfinite(self.noise_std)
                and self.noise_std >= 0):
            raise ParameterError("noise_std", self.noise_std, "must be a finite number >= 0")
        sc = np.asarray(self.sign_counts, dtype=float)
        if sc.shape != (3,) or not np.all(np.isfinite(sc)) or np.any(sc < 0) or sc[0] < sc[1]:
            raise ParameterError("sign_counts", self.sign_counts,
                                 "need (on, off, ref) >= 0 with on >= off")
        if not isinstance(self.offset_free, bool):
            raise ParameterError("offset_free", self.offset_free, "must be True or False")
        fs = np.asarray(self.friction_scale, dtype=float)
        if fs.shape != (3,) or not np.all(np.isfinite(fs)) or np.any(fs < 0):
            raise ParameterError("friction_scale", self.friction_scale, "need 3 values >= 0")
        osg = tuple(self.observer_sigma)
        if len(osg) != 3 or any(v is not None and not (isinstance(v, (int, float))
                                                       and math.isfinite(v) and v > 0)
                                for v in osg) or osg[0] is None or osg[1] is None:
            raise ParameterError("observer_sigma", self.observer_sigma,
                                 "need (x, d, y) > 0 (y may be None: one encoder count)")


class MPCComp:
    """The friction-compensated MPC of the paper (MPC-COMP), built once per robot.

    Parameters
    ----------
    model : DiscreteModel
        A_d, B_d, K_d of eq. (15) at the controller's sample time.
    tuning : MPCTuning
        Weights, horizons, bounds and options (paper defaults).
    u_max : float
        Voltage bound [V] used when ``tuning.u_max`` is None (default
        ``OMC_DEFAULT_U_MAX``, 6 V).
    compensation : bool
        True: MPC-COMP.  False: the same MPC with u_f = 0 (MPC-NOCOMP).
    name : str or None
        Label in logs and plots; default "MPC-COMP" / "MPC-NOCOMP".
    params : RobotParams or None
        The robot the model was built for.  Its ``T_s`` owns the sample
        time: ``model.T_s`` must equal it.

    Raises
    ------
    ParameterError
        For a bad tuning, a rank-deficient B_d, a Hessian that is not
        positive definite, or a model sampled at another T_s than ``params``.

    Notes
    -----
    :meth:`step` is one C call (``omc_step`` in ``core/src/mpc.c``);
    :meth:`step_into` is the same step without a result object.  Inputs
    follow :func:`omnimpc.arrays.as_float64`: any integer or floating numpy
    dtype, byte order or layout, or nested lists/tuples of numbers (converted
    once; native float64 in C order and lists of floats are read as they are);
    anything else is a ``TypeError`` naming the argument.

    Thread safety: a step reads its inputs into its own memory first and then
    runs without releasing the GIL, so threads may share a controller and each
    gets the answer to its own inputs.  The steps then run one after another,
    and the stored plan (the fallback) is the last step's, whoever made it.
    """

    def __init__(
        self,
        model: DiscreteModel,
        tuning: MPCTuning | None = None,
        *,
        u_max: float = _core.DEFAULT_U_MAX,
        compensation: bool = True,
        name: str | None = None,
        params: RobotParams | None = None,
    ) -> None:
        if params is not None:
            check_sample_time("model.T_s", model.T_s, params)
        t = tuning or MPCTuning()
        self.params = params
        self.model = model
        self.tuning = t
        self.compensation = bool(compensation)
        self.name = name or ("MPC-COMP" if compensation else "MPC-NOCOMP")
        self.u_max = float(t.u_max if t.u_max is not None else u_max)
        if not (math.isfinite(self.u_max) and self.u_max > 0):
            raise ParameterError("u_max", u_max, "must be a finite voltage > 0")
        self.H_p, self.H_u = t.H_p, t.H_u
        d = controller_data(model, t, u_max=self.u_max, compensation=self.compensation,
                            params=params)
        self.data = d
        self.F, self.Mss, self.H, self.Gp = d.F, d.Mss, d.H, d.Gp
        self.Hr, self.Gr, self.Pz, self.Pp = d.Hr, d.Gr, d.Pz, d.Pp
        # the robust sign and the observer (docs/mpc.md sec. 11-12)
        self.S = d.S  # sign coordinates z = S x (None: the body axes)
        self.sign_on = d.config_extra.get("sign_on")
        self.sign_off = d.config_extra.get("sign_off")
        self.sign_ref = d.config_extra.get("sign_ref")
        self.L = d.data_extra.get("L")
        self._ctrl = _core.Controller(
            hp=d.hp, hu=d.hu, bound_all=d.bound_all, compensate=d.compensate,
            sign_mode=d.sign_mode, ubar_mode=d.ubar_mode,
            sign_threshold=np.asarray(d.sign_threshold, dtype=float), u_max=d.u_max,
            method=d.method, max_iter=d.max_iter, tol=d.tol, tau=d.tau,
            F=d.F, Mss=d.Mss, Hr=d.Hr, Gr=d.Gr, Pz=d.Pz, Pp=d.Pp, polish=d.polish,
            **d.config_extra, **d.data_extra,
        )
        # bound once: the per-step call is then one attribute load away from C
        self._step = self._ctrl.step
        self._step_into = self._ctrl.step_into

    @property
    def T_s(self) -> float:
        """Sample time of the controller's model [s]."""
        return self.model.T_s

    def step(self, x, xbar, ubar=None) -> StepResult:
        """One MPC-COMP step: u(k) = u_c(k) + u_f(k) for the measured x(k).

        Parameters
        ----------
        x : array_like (3,)
            Measured body velocities [v, v_n, w] [m/s, m/s, rad/s].
        xbar : array_like (H_p, 3)
            References x(k+1..k+H_p), row by row (any float64 buffer or
            nested sequence of 3 H_p numbers).
        ubar : array_like (H_u, 3) or None
            Input references u(k..k+H_u-1) [V]; required with
            ``MPCTuning(ubar="given")``, not allowed otherwise.

        Returns
        -------
        StepResult
            ``u``, ``u_c``, ``u_f`` (tuples of 3 [V]), ``status`` (an int;
            :class:`Status` names it), ``iterations``, ``fallback``,
            ``solve_time`` [s] of the C step, and ``sgn``, ``prim_res``,
            ``dual_res``, ``gap``.

        Raises
        ------
        ValueError
            Wrong number of values in ``x``, ``xbar`` or ``ubar``.
        TypeError
            Values that are not numbers.

        Notes
        -----
        One C call (``omc_step``): no allocation besides the result.  When
        the solve fails or an input is NaN, infinite or larger than
        ``_core.INPUT_LIMIT`` (1e6), ``u`` is the previous plan shifted one
        step and clipped to +-u_max (zero once the plan is used up) and
        ``fallback`` is True; ``u`` is always finite and within +-u_max.
        """
        return self._step(x, xbar, ubar)

    def step_into(self, out, x, xbar, ubar=None) -> int:
        """The step of :meth:`step` writing u(k) into ``out``; returns the status.

        Parameters
        ----------
        out : writable float64 buffer of 3 values (e.g. ``np.empty(3)``)
            Receives u(k) [V]: a C-contiguous, native-endian float64 array (or
            a buffer of format ``d``); any other dtype, byte order, layout, or
            a read-only array is a ``TypeError`` naming ``out`` (nothing is
            written).
        x, xbar, ubar
            As for :meth:`step`.

        Returns
        -------
        int
            The status (:class:`Status` names it).  No object is created:
            the fast path for loops and benchmarks.
        """
        return self._step_into(out, x, xbar, ubar)

    def reset(self) -> None:
        """Forget the stored plan, the sign's memory and the observer's estimate."""
        self._ctrl.reset()

    def plan(self) -> np.ndarray:
        """The last solved input plan u(k..k+H_u-1), shape (H_u, 3) [V]."""
        return np.array(self._ctrl.plan()).reshape(self.H_u, 3)

    def __repr__(self) -> str:
        t = self.tuning
        return (f"MPCComp(name={self.name!r}, H_p={t.H_p}, H_u={t.H_u}, "
                f"u_max={self.u_max}, solver={t.solver!r}, bound={t.bound!r})")
