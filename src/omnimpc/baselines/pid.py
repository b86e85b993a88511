"""PID per body axis with anti-windup, and optional static friction feed-forward.

Each axis (v, v_n, w) has a PI(D) on its velocity error; the three outputs
c [m/s, m/s, rad/s equivalents] are mapped to wheel voltages through the
wheel kinematics, u = k Gᵀ c (each wheel gets the voltage its rim speed
needs), then saturated at +-u_max.  Default gains come from the model: the
PI zero cancels the axis pole -A_ii and the crossover is ``bandwidth``.
Anti-windup by conditional integration: while a wheel is saturated the
integrators stop in every axis whose error would push further into the
saturation.  With ``friction_feedforward`` the static compensation of
eq. (16), u_f = -B_d^-1 K_d sgn(x), is added before saturation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .._core import DEFAULT_U_MAX
from ..contracts import ControlResult, Status
from ..discretize import DiscreteModel
from ..errors import ParameterError
from ..model import ContinuousModel
from ..params import wheel_matrix

__all__ = ["PIDTuning", "PID"]


@dataclass(frozen=True)
class PIDTuning:
    """Gains per axis [v, v_n, w]; None derives them from the model (see module doc).

    Attributes
    ----------
    Kp, Ki, Kd : sequence of 3 floats or None
        Proportional [1], integral [1/s], derivative [s] gains on the velocity
        errors, in units of the axis command c.
    bandwidth : float
        Crossover [rad/s] for the derived gains, default 8.
    friction_feedforward : bool
        Add the static compensation u_f of eq. (16). Default False.
    """

    Kp: tuple | None = None
    Ki: tuple | None = None
    Kd: tuple | None = None
    bandwidth: float = 8.0
    friction_feedforward: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.bandwidth) and self.bandwidth > 0):
            raise ParameterError("bandwidth", self.bandwidth, "must be > 0 [rad/s]")
        for name in ("Kp", "Ki", "Kd"):
            g = getattr(self, name)
            if g is not None:
                a = np.asarray(g, dtype=float)
                if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a < 0):
                    raise ParameterError(name, g, "need 3 finite gains >= 0")


class PID:
    """Per-axis PID on body velocities, behind the runner's step interface.

    Parameters
    ----------
    model : ContinuousModel
        For the default gains and the wheel mixing.
    dmodel : DiscreteModel
        For the sample time and the friction feed-forward.
    tuning : PIDTuning
    u_max : float
        Saturation [V].
    """

    H_p = 1

    def __init__(self, model: ContinuousModel, dmodel: DiscreteModel,
                 tuning: PIDTuning | None = None, u_max: float = DEFAULT_U_MAX, name: str = "PID"):
        t = tuning or PIDTuning()
        p = model.params
        self.name, self.tuning, self.u_max, self.T_s = name, t, float(u_max), dmodel.T_s
        G = wheel_matrix(p.b, p.delta)
        self.mix = G.T  # c (body) -> wheel voltages
        # plant seen by each axis command: dx/dt = A x + (B G') c, diagonal for this geometry
        beta = np.diag(model.B @ self.mix)
        pole = -np.diag(model.A)
        self.Kp = np.asarray(t.Kp if t.Kp is not None else t.bandwidth / beta, dtype=float)
        self.Ki = np.asarray(t.Ki if t.Ki is not None else self.Kp * pole, dtype=float)
        self.Kd = np.asarray(t.Kd if t.Kd is not None else np.zeros(3), dtype=float)
        self.F = -np.linalg.solve(dmodel.Bd, dmodel.Kd)
        self.reset()

    def reset(self) -> None:
        """Zero the integrators and the derivative memory."""
        self.integral = np.zeros(3)
        self.e_prev = None

    def step(self, x, xbar) -> ControlResult:
        """Voltages for measured x and reference xbar[0] (x(k+1) target)."""
        t0 = time.perf_counter()
        x = np.asarray(x, dtype=float)
        ref = np.asarray(xbar, dtype=float).reshape(-1, 3)[0]
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(ref))):
            return ControlResult(u=(0.0, 0.0, 0.0), u_c=(0.0, 0.0, 0.0),
                                 status=Status.INVALID_INPUT, fallback=True,
                                 solve_time=time.perf_counter() - t0)
        e = ref - x
        de = np.zeros(3) if self.e_prev is None else (e - self.e_prev) / self.T_s
        self.e_prev = e
        c = self.Kp * e + self.Ki * self.integral + self.Kd * de
        u_f = self.F @ np.sign(x) if self.tuning.friction_feedforward else np.zeros(3)
        u_c = self.mix @ c
        u_raw = u_c + u_f
        u = np.clip(u_raw, -self.u_max, self.u_max)
        saturated = np.abs(u_raw) > self.u_max
        if saturated.any():
            # integrate only axes whose error does not push a saturated wheel further
            push = self.mix[saturated].T @ np.sign(u_raw[saturated])  # axis -> direction
            allow = np.sign(e) * np.sign(push) <= 0
            self.integral += self.T_s * e * allow
        else:
            self.integral += self.T_s * e
        return ControlResult(u=tuple(u), u_c=tuple(u - u_f), u_f=tuple(u_f), status=Status.SOLVED,
                             iterations=0, fallback=False, solve_time=time.perf_counter() - t0)
