"""Wheel encoders: counts from shaft angles, speeds as the mean over a sample.

A quadrature encoder of ``cpr`` counts per wheel revolution reads
floor(angle / q + edge) with q = 2 pi / cpr; the speed a robot reports for
a sample of length T is the count difference times q / T (the mean speed
over the sample, quantised to q / T: one count in a 50 ms sample of a
38 912-count encoder is 3.2 mrad/s).  The simulated plant, the robot
emulator's STATUS frames and the MuJoCo robot all count through this class,
so their measurements are the same arithmetic.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ParameterError

__all__ = ["Encoders"]


class Encoders:
    """Three encoders with optional seeded Gaussian speed noise.

    Parameters
    ----------
    cpr : int or None
        Counts per wheel revolution; None: no quantisation (speeds are given exactly).
    noise_std : float
        Std of the noise added to each measured wheel speed [rad/s].
    seed : int
        Seed of the noise generator.
    edge : float
        Where the count edges sit, in counts from angle 0 (0: an edge at 0; 0.5: a wheel at
        rest at angle 0 sits mid-count, so it shows no stray count).
    """

    def __init__(self, cpr: int | None, noise_std: float = 0.0, seed: int = 0,
                 edge: float = 0.0) -> None:
        if cpr is not None and (isinstance(cpr, bool) or not isinstance(cpr, int) or cpr < 1):
            raise ParameterError("encoder_cpr", cpr, "must be a positive integer")
        self.cpr, self.noise_std, self.edge = cpr, float(noise_std), float(edge)
        self.q = 2.0 * math.pi / cpr if cpr is not None else None
        self.seed = seed
        self.reset([0.0, 0.0, 0.0])

    def reset(self, angles) -> None:
        """Start counting at shaft ``angles`` [rad]; restart the noise generator."""
        self._then = list(angles)
        self._rng = np.random.default_rng(self.seed)

    def counts(self, angles) -> list[int]:
        """Cumulative counts at shaft ``angles`` [rad] (quantised encoders only)."""
        q, e = self.q, self.edge
        if e == 0.0:
            return [math.floor(a / q) for a in angles]
        return [math.floor(a / q + e) for a in angles]

    def mean_speeds(self, angles, T: float) -> np.ndarray:
        """The exact mean wheel speeds [rad/s] over the sample of ``T`` [s] ending at
        ``angles`` (what an ideal encoder would report)."""
        return np.array([(angles[i] - self._then[i]) / T for i in range(3)])

    def sample(self, angles, T: float, exact=None) -> np.ndarray:
        """Wheel speeds [rad/s] measured over the sample of ``T`` [s] that ends at ``angles``.

        Quantised: the count difference since the last sample times q / T.  Without
        quantisation the caller's ``exact`` speeds are returned.  Noise is added in both
        cases."""
        if self.cpr is None:
            omega = np.asarray(exact, dtype=float)
        else:
            now, then = self.counts(angles), self.counts(self._then)
            q = self.q
            omega = np.array([(now[i] - then[i]) * q / T for i in range(3)])
        self._then = list(angles)
        if self.noise_std > 0.0:
            omega = omega + self._rng.normal(0.0, self.noise_std, 3)
        return omega
