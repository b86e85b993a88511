"""How the robot's velocity samples relate to the continuous velocity.

``average`` (default, the robot of the paper and the simulated plant with
encoders): encoder counts over the sample divided by T_s, i.e. the mean of
the velocity over [t - T_s, t] -- in effect half a sample late.
``instant``: the velocity at t (a motor driver reporting its speed, or the
simulated plant without encoders).

Sample i = 0, 1, ... of a segment starting at t = 0 covers [iT, (i+1)T].
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

__all__ = ["SAMPLINGS", "check_sampling", "sample_decay", "response"]

SAMPLINGS = ("average", "instant")


def check_sampling(sampling: str) -> str:
    """``sampling`` if known, else InputError."""
    if sampling not in SAMPLINGS:
        raise InputError(f"sampling = {sampling!r}: must be one of {', '.join(SAMPLINGS)}")
    return sampling


def sample_decay(i: np.ndarray, tau: float, T: float, sampling: str = "average") -> np.ndarray:
    """What samples ``i`` [-] read of exp(-t/tau) (tau [s], T [s])."""
    i = np.asarray(i, dtype=float)
    if sampling == "instant":
        return np.exp(-(i + 1.0) * T / tau)
    return (tau / T) * (np.exp(-i * T / tau) - np.exp(-(i + 1.0) * T / tau))


def response(x0: float, x_inf: float, tau: float, n: int, T: float,
             sampling: str = "average") -> np.ndarray:
    """Samples 0..n-1 of a first-order response that sticks at zero.

    x(t) = x_inf + (x0 - x_inf) exp(-t/tau) [m/s or rad/s]; if x0 != 0 and
    x_inf has the other sign, the velocity stays at zero from
    t* = tau ln((x0 - x_inf)/(-x_inf)) on (Coulomb friction never drives it
    through zero; eqs. 4-6 with stick-slip).
    """
    a = np.arange(n) * T
    b = a + T
    t_stop = math.inf
    if x0 != 0.0 and x0 * x_inf < 0.0:
        t_stop = tau * math.log((x0 - x_inf) / (-x_inf))
    if sampling == "instant":
        return np.where(b < t_stop, x_inf + (x0 - x_inf) * np.exp(-b / tau), 0.0)
    a, b = np.minimum(a, t_stop), np.minimum(b, t_stop)
    integral = x_inf * (b - a) + (x0 - x_inf) * tau * (np.exp(-a / tau) - np.exp(-b / tau))
    return integral / T
