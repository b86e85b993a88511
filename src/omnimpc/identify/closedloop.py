"""Friction at the wheels from an ordinary closed-loop run (docs/identification.md sec. 5.8).

A feedback controller changes the voltages every period, so a closed-loop log
has no holds; but wherever the robot cruises (a leg of the square, the slow
parts of a figure-eight) its wheel speeds are steady while the voltages only
fluctuate about what balances the friction.  There the observer of
MPC-COMP-OF converges to the same balance: its input disturbance d settles
where 0 = A x + B (u + d), i.e. d = -B^-1 A x - u, which does not depend on
the inertia (B^-1 A has M^-1 on both sides).  The run log does not carry d,
so it is recomputed from what it converges to: per wheel, over a stretch of
``window_s`` seconds whose wheel speeds are flat,

    tau_i = (l K_t/R_a)(mean u_i - K_v l mean omega_i) - r (G^-1 F_cor)_i
          = Cw_i sgn(omega_i) + Bw_i mean omega_i

(wheels.py: the same point a hold of the plan gives, Coriolis removed).  The
flatness test is the steady-state rule's (segments.drift_test) on each wheel;
a wheel counts in a stretch when it turns one way throughout, above 3 encoder
counts.  Each wheel is fitted apart (friction.fit_friction) on its stretches;
it needs stretches of both signs (Coulomb friction is the jump between them)
and two speed levels, else the error says the run did not excite it both ways.

Confidence intervals are those of the friction fit, treating each stretch as
independent: consecutive stretches of one leg share its slow errors, so the
intervals are optimistic when a run has few legs.
"""

from __future__ import annotations

import math

import numpy as np

from ..params import RobotParams, wheel_matrix
from .friction import fit_friction
from .result import IdentificationError
from .segments import LogData, drift_test, wheel_quantum
from .wheels import WheelFrictionFit, WheelSteady

__all__ = ["steady_stretches", "fit_closed_loop", "WINDOW_S"]

WINDOW_S = 1.0  # length of a steady stretch [s]
MOTION_COUNTS = 3.0  # a wheel turns above this many encoder counts per sample


def steady_stretches(data: LogData, params: RobotParams, *, window_s: float = WINDOW_S,
                     input_delay: int = 0, M: float | None = None) -> list[WheelSteady]:
    """Stretches of ``window_s`` of a closed-loop log in which some wheel turns steadily.

    Row k's voltage is seen in row k + 1 + ``input_delay``'s velocity (segments.py).
    """
    n_w = max(8, round(window_s / data.T))
    G = wheel_matrix(params.b, params.delta)
    Ginv = np.linalg.inv(G)
    k_m = params.l * params.K_t / params.R_a
    mass = params.M if M is None else M
    d = input_delay
    u = data.u[: data.u.shape[0] - 1 - d]
    x = data.x[1 + d:]
    ok = np.isfinite(u).all(axis=1) & np.isfinite(x).all(axis=1)
    ok &= ~data.gap_after[: u.shape[0]]
    q = wheel_quantum(x[ok], params) if ok.any() else 0.0
    out = []
    for s in range(0, u.shape[0] - n_w + 1, n_w):
        sl = slice(s, s + n_w)
        if not ok[sl].all():
            continue
        om = x[sl] @ G / params.r
        mean = om.mean(axis=0)
        one_way = np.all(np.sign(om) == np.sign(mean), axis=0)
        moving = one_way & (np.abs(mean) > max(MOTION_COUNTS * q, 1e-9))
        moving &= np.array([drift_test(om[:, i], mean[i], q).flat for i in range(3)])
        if not moving.any():
            continue
        xm = x[sl].mean(axis=0)
        F_cor = np.array([-mass * xm[2] * xm[1], mass * xm[2] * xm[0], 0.0])
        tau = k_m * (u[sl].mean(axis=0) - params.K_v * params.l * mean) \
            - params.r * (Ginv @ F_cor)
        out.append(WheelSteady(t0=float(data.t[s]), u=u[sl].mean(axis=0), x=xm, omega=mean,
                               moving=moving, torque=tau, axis=None))
    return out


def fit_closed_loop(data: LogData, params: RobotParams, *, level: float = 0.95,
                    window_s: float = WINDOW_S, input_delay: int = 0, min_points: int = 4,
                    name: str = "log") -> WheelFrictionFit:
    """Cw_i, Bw_i of each wheel from the steady stretches of a closed-loop log.

    Raises
    ------
    IdentificationError
        A wheel without stretches of both signs and two speeds (the message names
        the wheel, what the run did and the fix).
    """
    from scipy.stats import t as student_t

    pts = steady_stretches(data, params, window_s=window_s, input_delay=input_delay)
    if not pts:
        raise IdentificationError(
            f"{name}: a closed-loop run without a steady stretch (no wheel turns one way at "
            f"a flat speed for {window_s:g} s); fix: a run with cruise legs (omnimpc run "
            "--trajectory square), or the plan of omnimpc identify plan")
    Cw, Bw = np.zeros(3), np.zeros(3)
    Cci, Bci = np.full((3, 2), np.nan), np.full((3, 2), np.nan)
    fits = []
    for i in range(3):
        sel = [p for p in pts if p.moving[i]]
        vel = np.array([p.omega[i] for p in sel])
        pos, neg = int(np.sum(vel > 0)), int(np.sum(vel < 0))
        if pos == 0 or neg == 0 or len(sel) < min_points:
            way = "forward" if neg == 0 else "backward"
            what = (f"turned only {way} in its {len(sel)} steady stretch(es)" if sel and
                    (pos == 0 or neg == 0) else f"has {len(sel)} steady stretch(es) "
                    f"({pos} forward, {neg} backward; need >= {min_points}, both signs)")
            raise IdentificationError(
                f"wheel {i + 1}: not excited in both directions: the closed-loop run {what}; "
                "fix: a run that drives it both ways at steady speeds (out and back: omnimpc "
                "run --trajectory waypoints), or the plan of omnimpc identify plan --probe",
                {"wheel": i + 1, "stretches": [
                    {"t0_s": p.t0, "omega": p.omega.tolist(), "moving": p.moving.tolist()}
                    for p in pts]})
        # one speed (within 5 %: a cruise speed's own wobble): B and C are collinear
        if np.ptp(np.abs(vel)) <= 0.05 * float(np.max(np.abs(vel))):
            raise IdentificationError(
                f"wheel {i + 1}: one speed only in its {len(sel)} steady stretches: Coulomb "
                "and viscous friction cannot be separated; fix: a run at two speeds (the "
                "square's legs at 0.2 and 0.5 m/s)")
        tau = np.array([p.torque[i] for p in sel])
        f = fit_friction(vel, tau, B0=max(params.B_wheel[i], 1e-4),
                         C0=max(params.C_wheel[i], 1e-3))
        fits.append(f)
        Bw[i], Cw[i] = f.B, f.C
        dof = max(len(sel) - 2, 1)
        tq = float(student_t.ppf(0.5 + level / 2.0, dof))
        sd = np.sqrt(np.maximum(np.diag(f.fit.cov), 0.0))
        Bci[i] = (max(f.B - tq * sd[0], 0.0), f.B + tq * sd[0])
        Cci[i] = (max(f.C - tq * sd[1], 0.0), f.C + tq * sd[1])
    res = WheelFrictionFit(Cw=Cw, Bw=Bw, Cw_ci=Cci, Bw_ci=Bci, fits=fits, points=pts,
                           level=level, notes=[])
    res._v_per_nm = params.R_a / (params.l * params.K_t)
    if not all(math.isfinite(v) for v in (*Cw, *Bw)):
        raise IdentificationError(f"{name}: the closed-loop fit did not converge")
    return res
