"""Friction fit of one axis from steady states (docs/identification.md §5.4, ref. [20]).

At a steady state the drive force balances friction, eqs. (4)-(6):

    F_j = B_j vel_j + C_j sgn(vel_j),     F = G (k_u u - k_d G' x)

so over several levels U of both signs the points (vel, F) lie on two
parallel lines of slope B_j, at +C_j for vel > 0 and -C_j for vel < 0.
B_j, C_j >= 0 are fitted by robust.robust_fit (Cauchy loss, bounds), the
residual being the force F - B vel - C sgn(vel) [N or N m]; the interval is
robust.py's, never narrower than the least-squares one of the segments kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robust import FitResult, robust_fit

__all__ = ["FrictionFit", "fit_friction"]


@dataclass(frozen=True)
class FrictionFit:
    """B, C of one axis and the data behind them.

    Attributes
    ----------
    B, C : float
        Viscous [N s/m or N m s/rad] and Coulomb [N or N m] friction.
    vel, force : ndarray (n,)
        Steady-state points: window mean velocity, drive force.
    fit : FitResult
        Covariance of (B, C), residuals [N or N m], weights.
    """

    B: float
    C: float
    vel: np.ndarray
    force: np.ndarray
    fit: FitResult


def fit_friction(vel: np.ndarray, force: np.ndarray, B0: float = 1.0,
                 C0: float = 0.0) -> FrictionFit:
    """Fit F = B vel + C sgn(vel), B, C >= 0, on steady-state points (n >= 3, vel != 0)."""
    vel = np.asarray(vel, dtype=float)
    force = np.asarray(force, dtype=float)
    sgn = np.sign(vel)
    A = np.column_stack([vel, sgn])

    def residual(p):
        return force - A @ p

    def jac(p):
        return -A

    res = robust_fit(residual, [B0, C0], [0.0, 0.0], [np.inf, np.inf], jac=jac)
    return FrictionFit(B=float(res.x[0]), C=float(res.x[1]), vel=vel, force=force, fit=res)
