"""Zero-order-hold discretisation of eq. (13) into eq. (15).

    x(k+1) = A_d x(k) + B_d u(k) + K_d sgn(x(k))                  (15)

sgn(x) is held over the sample, as the paper assumes.  A_d, B_d, K_d come
from one matrix exponential of the augmented matrix [[A, B, K], [0, 0, 0]]
(Van Loan), which equals A_d = e^{A T_s}, B_d = A^-1 (A_d - I) B,
K_d = A^-1 (A_d - I) K when A is invertible, and stays valid when it is not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .errors import ParameterError
from .model import ContinuousModel
from .params import RANGES

__all__ = ["DiscreteModel", "discretize"]


@dataclass(frozen=True)
class DiscreteModel:
    """A_d, B_d, K_d of eq. (15) for sample time ``T_s`` [s]."""

    Ad: np.ndarray
    Bd: np.ndarray
    Kd: np.ndarray
    T_s: float


def discretize(model: ContinuousModel, T_s: float | None = None) -> DiscreteModel:
    """ZOH discretisation of ``model`` at ``T_s`` [s] (default: the robot's T_s)."""
    if T_s is None:
        T_s = model.params.T_s
    lo, hi = RANGES["T_s"]
    if not (isinstance(T_s, (int, float)) and np.isfinite(T_s) and lo <= T_s <= hi):
        raise ParameterError("T_s", T_s, f"must be in [{lo:g}, {hi:g}] s (a sample time a "
                             "50 ms-class controller can mean)")
    n, m = model.A.shape[0], model.B.shape[1]
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n] = model.A
    aug[:n, n : n + m] = model.B
    aug[:n, n + m :] = model.K
    E = expm(aug * float(T_s))
    if not np.all(np.isfinite(E)):  # cannot happen within RobotParams.RANGES; say so if it does
        raise ParameterError("T_s", T_s, "the zero-order hold of this model is not finite")
    return DiscreteModel(
        Ad=E[:n, :n], Bd=E[:n, n : n + m], Kd=E[:n, n + m :], T_s=float(T_s)
    )
