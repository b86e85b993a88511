"""Friction at the wheels: per-wheel Coulomb and viscous friction from steady states.

docs/identification.md sec. 5.7, docs/model.md sec. 11.  Wheel i obeys

    J_i domega_i/dt = (l K_t/R_a)(u_i - K_v l omega_i) - Cw_i sgn(omega_i) - Bw_i omega_i - r f_i

with f_i the floor's traction on the wheel.  At a steady state the body's
force balance fixes f: G f = F_cor with the rigid body's Coriolis forces in
body axes, F_cor = (-M w v_n, M w v, 0) (eq. 13 omits them; they matter when a
hold turns the robot while it translates, as a wheel alone does).  So every
steady segment -- of any voltage pattern -- gives each moving wheel a point

    tau_i = (l K_t/R_a)(u_i - K_v l omega_i) - r (G^-1 F_cor)_i = Cw_i sgn(omega_i) + Bw_i omega_i

and the three wheels are fitted apart (:func:`omnimpc.identify.friction.fit_friction`,
the same robust fit as the body axes).  The same steady segments give the
residuals of both friction models in one unit (wheel torque, N m; the
per-axis model's body-force residual e_F becomes r G^-1 e_F), so the report
says which model explains the data better.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import t as student_t

from ..params import RobotParams, wheel_matrix
from .friction import FrictionFit, fit_friction
from .segments import drift_test, long_run_variance, wheel_quantum

__all__ = ["WheelSteady", "WheelFrictionFit", "wheel_steady_states", "fit_wheel_friction",
           "compare_models", "cross_axis_motion"]


@dataclass
class WheelSteady:
    """A steady segment seen from the wheels."""

    t0: float
    u: np.ndarray          # (3,) voltages [V]
    x: np.ndarray          # (3,) mean body twist [m/s, m/s, rad/s]
    omega: np.ndarray      # (3,) mean wheel speeds [rad/s]
    moving: np.ndarray     # (3,) bool: wheel i moves
    torque: np.ndarray     # (3,) tau_i of the module docstring [N m]
    axis: int | None       # the body axis its triple drives alone, if any
    x_moving: np.ndarray = None  # (3,) bool: body axis j moves (sgn(x_j) is not noise)


@dataclass
class WheelFrictionFit:
    """Cw_i, Bw_i of the three wheels with intervals and the data behind them."""

    Cw: np.ndarray
    Bw: np.ndarray
    Cw_ci: np.ndarray      # (3, 2)
    Bw_ci: np.ndarray      # (3, 2)
    fits: list             # FrictionFit per wheel (None if too few points)
    points: list           # WheelSteady used
    level: float = 0.95
    notes: list = field(default_factory=list)

    @property
    def coulomb_V(self) -> np.ndarray:
        """Cw as the stall voltage that balances it [V] (what MPC-COMP-W applies)."""
        return self.Cw * self._v_per_nm

    _v_per_nm: float = 1.0


def wheel_steady_states(runs, params: RobotParams, *, M: float | None = None,
                        min_samples: int = 12, motion_counts: float = 3.0) -> list[WheelSteady]:
    """The steady segments of ``runs`` (``segments.split_runs``) as wheel points.

    A run of constant non-zero voltage with at least ``min_samples`` samples
    is steady when, on its last half, every moving wheel is flat by the
    steady-state rule's drift test (:func:`omnimpc.identify.segments.drift_test`:
    long-run variance, floor of one encoder count or 1 % of the speed); a
    wheel moves above ``motion_counts`` counts and 4 standard errors.  A wheel
    that does not move is not judged (it may creep or jitter at its break-away).
    """
    G = wheel_matrix(params.b, params.delta)
    Ginv = np.linalg.inv(G)
    k_m = params.l * params.K_t / params.R_a
    mass = params.M if M is None else M
    allq = [r.y for r in runs if r.y.size]
    q = wheel_quantum(np.vstack(allq), params) if allq else 0.0
    out = []
    for r in runs:
        if r.zero or r.after_break or r.y.shape[0] < min_samples:
            continue
        n = r.y.shape[0]
        win = r.y[n // 2:]
        win = win[np.isfinite(win).all(axis=1)]
        if win.shape[0] < min_samples // 2:
            continue
        om = win @ G / params.r
        nw = om.shape[0]
        se = np.array([math.sqrt(long_run_variance(om[:, i])[0] / nw) for i in range(3)])
        mean = om.mean(axis=0)
        moving = (np.abs(mean) > max(motion_counts * q, 1e-9)) & (np.abs(mean) > 4.0 * se)
        if not all(drift_test(om[:, i], mean[i], q).flat for i in range(3) if moving[i]):
            continue
        x = win.mean(axis=0)
        F_cor = np.array([-mass * x[2] * x[1], mass * x[2] * x[0], 0.0])
        tau = k_m * (r.u - params.K_v * params.l * mean) - params.r * (Ginv @ F_cor)
        # body axes: the same test in body units (one wheel's count seen on each axis)
        se_x = win.std(axis=0, ddof=1) / math.sqrt(win.shape[0])
        per_axis = np.abs(np.linalg.inv(G.T)).max(axis=1) * params.r
        x_moving = np.abs(x) > np.maximum(motion_counts * q * per_axis, 4.0 * se_x + 1e-12)
        out.append(WheelSteady(t0=r.t0, u=r.u.copy(), x=x, omega=mean, moving=moving,
                               torque=tau, axis=r.axis, x_moving=x_moving))
    return out


def fit_wheel_friction(points: list[WheelSteady], params: RobotParams, *,
                       level: float = 0.95, min_points: int = 4) -> WheelFrictionFit | None:
    """Cw_i, Bw_i >= 0 per wheel on the moving wheels' points (None if a wheel has too few)."""
    Cw, Bw = np.zeros(3), np.zeros(3)
    Cci, Bci = np.full((3, 2), np.nan), np.full((3, 2), np.nan)
    fits, notes = [], []
    for i in range(3):
        sel = [p for p in points if p.moving[i]]
        if len(sel) < min_points or len({np.sign(p.omega[i]) for p in sel}) < 2:
            notes.append(f"wheel {i + 1}: {len(sel)} steady point(s) with motion (both signs "
                         f"needed, >= {min_points})")
            return None
        vel = np.array([p.omega[i] for p in sel])
        tau = np.array([p.torque[i] for p in sel])
        f: FrictionFit = fit_friction(vel, tau, B0=max(params.B_wheel[i], 1e-4),
                                      C0=max(params.C_wheel[i], 1e-3))
        fits.append(f)
        Bw[i], Cw[i] = f.B, f.C
        dof = max(int(np.sum(f.fit.weights > 0)) - 2, 1) if hasattr(f.fit, "weights") else \
            max(len(sel) - 2, 1)
        tq = float(student_t.ppf(0.5 + level / 2.0, dof))
        sd = np.sqrt(np.maximum(np.diag(f.fit.cov), 0.0))
        Bci[i] = (f.B - tq * sd[0], f.B + tq * sd[0])
        Cci[i] = (f.C - tq * sd[1], f.C + tq * sd[1])
    res = WheelFrictionFit(Cw=Cw, Bw=Bw, Cw_ci=Cci, Bw_ci=Bci, fits=fits, points=list(points),
                           level=level, notes=notes)
    res._v_per_nm = params.R_a / (params.l * params.K_t)
    return res


def compare_models(points: list[WheelSteady], params: RobotParams, wheel: WheelFrictionFit,
                   axis_BC: dict | None) -> dict:
    """Residuals of both friction models on the same steady segments, as wheel torque [N m].

    ``axis_BC``: {axis index: (B_j, C_j)} of the per-axis fit (None: not fitted).
    Returns rms and max per model (over the moving wheels of every point),
    and which model is lower.
    """
    G = wheel_matrix(params.b, params.delta)
    Ginv = np.linalg.inv(G)
    ew, ea = [], []
    for p in points:
        mv = p.moving
        if not mv.any():
            continue
        pred_w = wheel.Cw * np.sign(p.omega) + wheel.Bw * p.omega
        ew.extend((p.torque - pred_w)[mv])
        if axis_BC is not None and len(axis_BC) == 3:
            B = np.array([axis_BC[j][0] for j in range(3)])
            C = np.array([axis_BC[j][1] for j in range(3)])
            # the per-axis model: G tau / r = B x + C sgn(x) (the same Coriolis removed)
            e_F = G @ p.torque / params.r - (B * p.x + C * np.sign(p.x) * p.x_moving)
            ea.extend((params.r * Ginv @ e_F)[mv])
    out = {"segments": len(points), "unit": "N m (wheel torque)",
           "wheel": {"rms": _rms(ew), "max": _max(ew), "n": len(ew)}}
    if ea:
        out["axis"] = {"rms": _rms(ea), "max": _max(ea), "n": len(ea)}
        out["better"] = "wheel" if out["wheel"]["rms"] <= out["axis"]["rms"] else "axis"
    else:
        out["axis"] = None
        out["better"] = "wheel"
    return out


def _rms(e) -> float:
    e = np.asarray(e, dtype=float)
    return float(np.sqrt(np.mean(e**2))) if e.size else math.nan


def _max(e) -> float:
    e = np.asarray(e, dtype=float)
    return float(np.max(np.abs(e))) if e.size else math.nan


def cross_axis_motion(points: list[WheelSteady], params: RobotParams, *,
                      rel: float = 0.05, counts: float = 3.0,
                      quantum: float = 0.0) -> list[str]:
    """Single-axis holds that also moved other axes (rim-speed units: v, v_n, b w).

    A hold of an axis pattern moves only that axis under the paper's per-axis
    friction; under friction at the wheels it also turns (or drifts).  Other
    axes count as moved above ``rel`` of the excited one and ``counts`` encoder
    counts (``quantum``: one count of wheel speed [rad/s], from the log).
    """
    q_rim = params.r * quantum
    found = []
    for p in points:
        if p.axis is None:
            continue
        rim = np.abs(np.array([p.x[0], p.x[1], params.b * p.x[2]]))
        main = rim[p.axis]
        others = [j for j in range(3) if j != p.axis]
        worst = max(others, key=lambda j: rim[j])
        seen = p.x_moving is None or bool(p.x_moving[worst])  # above the noise (4 s.e.)
        if seen and rim[worst] > max(rel * main, counts * q_rim):
            name = ("v", "v_n", "w")[worst]
            unit = "rad/s" if worst == 2 else "m/s"
            found.append(f"t = {p.t0:.2f} s: a {('v', 'v_n', 'w')[p.axis]} hold also moved "
                         f"{name} at {abs(p.x[worst]):.3g} {unit}")
    return found
