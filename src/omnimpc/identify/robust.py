"""Robust bounded least squares with linearised confidence intervals.

Two stages with scipy.optimize.least_squares: an ordinary fit gives the
residuals' robust scale sigma = 1.4826 MAD; the robust fit starts from it
with the Cauchy loss rho(z) = ln(1 + z), z = (r/f)^2, f = 3 sigma.  Residuals
of a few sigma are treated almost as in ordinary least squares (weight 0.9
at 1 sigma); the loss is redescending, so a bad segment (a wheel slipping, a
bump, a dropped packet) far out has almost no influence -- soft_l1 or Huber
would still let it pull by about f per point.  Confidence
intervals are linearised (Jacobian) ones, half width
t_{(1+level)/2, dof} sqrt(diag cov), with a cluster-robust sandwich when
residuals come in groups (below, inertia), otherwise

    cov = max(s2_M, s2_LS) (J_k'J_k)^-1,   dof = n_k - p,

over the n_k residuals kept: all but gross outliers, a residual more than
6 times the least-squares rms of the others (a bad segment carries neither
information nor scatter; Gaussian residuals of a dozen segments reach that
about once in 400 fits -- the robust weight is no test, it is relative to a
MAD scale that with a dozen residuals can be half the true one):
s2_M = [sum psi_i^2/(n - p)] / mean(psi_i')^2 is Huber's scale of an
M-estimator (psi the loss' influence function), s2_LS = sum r_i^2/(n_k - p)
the ordinary least-squares residual variance of the kept residuals.

What the interval means: a (level) interval for the parameter of the
linearised model, valid if the kept residuals are independent with a common
variance (one per steady-state segment: the window mean's noise, plus any
small segment-to-segment model error, e.g. of the transient model or the
encoder quantisation, which is part of their scatter) -- the ordinary
least-squares interval on the good segments, or Huber's when that is wider
(heavy tails).  Why the floor: Huber's formula is asymptotic; with the
6-12 segments of a plan its scale comes from a MAD of a dozen residuals,
Gaussian residuals of 2-3 sigma get weights 0.5-0.7 and shrink it, and
the intervals under-covered (over 40 noise seeds of the default plan, 99 %
intervals of B, C missed 2.5 % of the time, |z| up to 10 for B_vn once).  Under Gaussian
noise no estimator of (B, C) is more precise than least squares on the same
segments (Cramer-Rao), so the least-squares covariance is a lower bound
for the robust estimate's too.  A sandwich (HC3) or a jackknife over
segments were tried and rejected: with 10-12 residuals they are so noisy
that their intervals covered less than the plain ones (90-93 % at 95 %);
the residuals of equally long steady windows are homoscedastic, which is
what the classical formula assumes.  The point estimate is the robust
one; only its interval changes.

With n <= 2p residuals the robust stage is skipped (ordinary least squares):
p of them can always be fitted exactly, half or more of the residuals are
then ~0, the MAD scale collapses and the others are "outliers" -- 4 steady
states of a 2-level plan once gave B_v with an interval of +-0.002 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import t as student_t

__all__ = ["FitResult", "robust_fit"]

_GROSS = 6.0  # a residual beyond _GROSS x the rms of the others is a gross outlier


def _kept(r: np.ndarray, p: int) -> np.ndarray:
    """Residuals that count in the scatter: all but the gross outliers (module docstring).

    The largest |r_i| is dropped while it exceeds _GROSS x the least-squares
    rms of the others (n_k - 1 - p degrees of freedom), keeping >= p + 2.
    """
    keep = np.ones(r.size, dtype=bool)
    while keep.sum() > p + 2:
        i = int(np.argmax(np.where(keep, np.abs(r), -1.0)))
        others = keep.copy()
        others[i] = False
        rms = math.sqrt(float(r[others] @ r[others]) / (others.sum() - p))
        if abs(r[i]) <= _GROSS * rms:
            break
        keep = others
    return keep


@dataclass(frozen=True)
class FitResult:
    """A robust fit.

    Attributes
    ----------
    x : ndarray (p,)
        Estimate.
    cov : ndarray (p, p)
        Linearised covariance.
    residuals : ndarray (n,)
        Residuals at the estimate (data - model).
    weights : ndarray (n,)
        Robust weights psi(r)/r in [0, 1] (1: treated as in ordinary least squares).
    sigma : float
        Residual scale [units of the residuals] the covariance uses.
    dof : int
        Degrees of freedom of the interval: residuals kept - p (cluster-robust: groups - 1).
    """

    x: np.ndarray
    cov: np.ndarray
    residuals: np.ndarray
    weights: np.ndarray
    sigma: float
    dof: int

    def half_width(self, level: float = 0.95) -> np.ndarray:
        """Half width of the two-sided ``level`` confidence interval of each parameter."""
        q = float(student_t.ppf(0.5 + level / 2.0, max(self.dof, 1)))
        return q * np.sqrt(np.maximum(np.diag(self.cov), 0.0))


def _jacobian(fun, x: np.ndarray) -> np.ndarray:
    cols = []
    for i in range(x.size):
        h = 1e-6 * max(abs(x[i]), 1e-8)
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] = max(x[i] - h, 0.0) if x[i] >= 0 else x[i] - h
        cols.append((fun(xp) - fun(xm)) / (xp[i] - xm[i]))
    return np.column_stack(cols)


def robust_fit(residual, x0, lower, upper, jac=None, loss: str = "cauchy",
               clusters: np.ndarray | None = None) -> FitResult:
    """Minimise sum rho(residual(x)^2) with lower <= x <= upper (see module docstring).

    Parameters
    ----------
    residual : callable x -> ndarray (n,)
        Data minus model.
    x0, lower, upper : array_like (p,)
        Start and bounds.
    jac : callable x -> ndarray (n, p) or None
        Jacobian of ``residual``; central differences if None.
    loss : {"cauchy", "soft_l1", "huber", "linear"}
    clusters : ndarray (n,) of int or None
        Group of each residual (e.g. the transient a sample belongs to).
        Given, the covariance is the cluster-robust sandwich
        H^-1 (sum_c g_c g_c') H^-1 c/(c - 1), H = sum_i psi_i' J_i' J_i,
        g_c = sum over the group of J_i psi_i, with c - 1 degrees of freedom: samples of one
        transient share its errors (the start velocity, the segment's
        friction), which the plain formula would count as independent.
    """
    x0 = np.asarray(x0, dtype=float)
    bounds = (np.asarray(lower, dtype=float), np.asarray(upper, dtype=float))
    x0 = np.clip(x0, bounds[0], bounds[1])
    kw = {"jac": jac} if jac is not None else {}
    first = least_squares(residual, x0, bounds=bounds, loss="linear", x_scale="jac", **kw)
    r1 = residual(first.x)
    sigma0 = 1.4826 * float(np.median(np.abs(r1 - np.median(r1))))
    sigma0 = max(sigma0, 1e-3 * float(np.sqrt(np.mean(r1**2))), 1e-300)
    f_scale = 3.0 * sigma0
    if loss == "linear" or r1.size < 2 * x0.size + 1:  # too few to tell outliers (docstring)
        loss = "linear"
        sol = first
    else:
        sol = least_squares(residual, first.x, bounds=bounds, loss=loss, f_scale=f_scale,
                            x_scale="jac", **kw)
    x = sol.x
    r = residual(x)
    z = (r / f_scale) ** 2
    # psi = rho'(r) (the loss' influence) and its slope, per residual
    if loss == "cauchy":
        w, dpsi = 1.0 / (1.0 + z), (1.0 - z) / (1.0 + z) ** 2
    elif loss == "soft_l1":
        w, dpsi = 1.0 / np.sqrt(1.0 + z), (1.0 + z) ** -1.5
    elif loss == "huber":
        w = np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1e-300)))
        dpsi = np.where(z <= 1.0, 1.0, 0.0)
    else:
        w, dpsi = np.ones_like(r), np.ones_like(r)
    psi = w * r
    J = jac(x) if jac is not None else _jacobian(residual, x)
    n, p = J.shape
    dof = n - p
    if clusters is None:
        # Huber's scale of an M-estimator, (sum psi^2/(n-p)) / mean(psi')^2, floored at the
        # least-squares residual variance of the residuals kept (module docstring)
        s2 = float(psi @ psi) / max(dof, 1) / max(float(dpsi.mean()), 1e-12) ** 2
        keep = _kept(r, p)
        dof = int(keep.sum()) - p
        s2 = max(s2, float(r[keep] @ r[keep]) / max(dof, 1))
        cov = s2 * np.linalg.pinv(J[keep].T @ J[keep])
    else:
        groups = np.unique(clusters)
        c = groups.size
        H = J.T @ (dpsi[:, None] * J)
        g = np.array([J[clusters == k].T @ psi[clusters == k] for k in groups])
        Hinv = np.linalg.pinv(H)
        cov = Hinv @ (g.T @ g) @ Hinv * (c / max(c - 1, 1))
        s2 = float(psi @ psi) / max(dof, 1)
        dof = c - 1
    return FitResult(x=x, cov=cov, residuals=r, weights=w, sigma=float(np.sqrt(s2)), dof=dof)
