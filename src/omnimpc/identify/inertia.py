"""Inertia from transients: steps from rest and run-downs (docs/identification.md §5.5).

With u held, one excited axis j follows eqs. (4)-(6), (13):

    m_j dvel/dt = k_u (G u)_j - (B_j + k_d (G G')_jj) vel - C_j s,   s = sgn(vel)

a first-order response x(t) = x_inf + (x0 - x_inf) exp(-t/tau), with
tau = m_j/(B_j + k_d (GG')_jj) = -1/A_jj and x_inf = (k_u (G u)_j - C_j s)/
(B_j + k_d (GG')_jj); a run-down (u = 0) ends at rest when it reaches zero,
since Coulomb friction never drives the velocity through it.  m_j is M for
v and v_n, I_n for w.

The robot measures encoder counts over each sample, i.e. the *average*
velocity over it (about half a sample of delay).  The model is compared
with the measurements the same way: :func:`sampling.response` integrates
the exponential exactly over each sample.  Fitting the instantaneous
velocity instead would bias tau by about T_s/2 -- some 20 % here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .robust import FitResult, robust_fit
from .sampling import response

__all__ = ["Transient", "InertiaFit", "fit_inertia"]


@dataclass(frozen=True)
class Transient:
    """One transient of axis ``axis`` for the fit.

    Attributes
    ----------
    axis : int
        0 v, 1 v_n, 2 w.
    x0 : float
        Velocity at the voltage change [m/s or rad/s] (0: from rest).
    drive : float
        k_u (G u)_j [N or N m] of the voltage held.
    y : ndarray (n,)
        Measured sample averages (NaN: missing).
    t0 : float
        Time of the voltage change [s], for the report.
    x_ss : float or None
        Measured steady velocity the response settles to, if observed (else
        the model's x_inf is used).
    """

    axis: int
    x0: float
    drive: float
    y: np.ndarray
    t0: float
    x_ss: float | None = None


@dataclass(frozen=True)
class InertiaFit:
    """m (M or I_n) from a set of transients.

    Attributes
    ----------
    value : float
        Estimate [kg or kg m^2].
    fit : FitResult
        Residuals in velocity units; covariance of ``value`` cluster-robust
        over the transients (robust.robust_fit), B and C taken as exact.
    transients : list of Transient
    models : list of ndarray
        Model sample averages at the estimate, one per transient.
    """

    value: float
    fit: FitResult
    transients: list
    models: list


def _model(tr: Transient, m: float, B: float, C: float, damp: float, T: float,
           sampling: str) -> np.ndarray:
    """Sample averages of transient ``tr`` for inertia m, friction B, C (damp = k_d GG'_jj)."""
    k = B + damp
    s = math.copysign(1.0, tr.x0) if tr.x0 != 0.0 else math.copysign(1.0, tr.drive)
    x_inf = tr.x_ss if tr.x_ss is not None else (tr.drive - C * s) / k
    return response(tr.x0, x_inf, m / k, tr.y.size, T, sampling)


def fit_inertia(transients: list, friction: dict, damping: np.ndarray, T: float,
                m0: float, sampling: str = "average") -> InertiaFit:
    """Fit one inertia m shared by ``transients`` (their axes share m: v and v_n -> M).

    Parameters
    ----------
    transients : list of Transient
    friction : dict axis -> (B_j, C_j)
        Identified friction of each axis used.
    damping : ndarray (3,)
        k_d (G G')_jj [N s/m, N s/m, N m s/rad]: back-emf damping of each axis.
    T : float
        Sample time [s].
    m0 : float
        Starting value [kg or kg m^2].
    sampling : {"average", "instant"}
        How the robot samples velocity (sampling.py).
    """
    masks = [np.isfinite(tr.y) for tr in transients]
    data = np.concatenate([tr.y[mk] for tr, mk in zip(transients, masks, strict=True)])

    def predict(m):
        return [_model(tr, m, *friction[tr.axis], damping[tr.axis], T, sampling)
                for tr in transients]

    def residual(p):
        pred = predict(float(p[0]))
        return data - np.concatenate([pr[mk] for pr, mk in zip(pred, masks, strict=True)])

    clusters = np.concatenate([np.full(int(mk.sum()), k) for k, mk in enumerate(masks)])
    res = robust_fit(residual, [m0], [1e-9 * m0], [1e3 * m0], clusters=clusters)
    return InertiaFit(value=float(res.x[0]), fit=res, transients=list(transients),
                      models=predict(float(res.x[0])))
