"""Wheel odometry from the STATUS frames' cumulative encoder counts.

Between two statuses n robot periods apart (n = 1 normally, more after lost
frames) the wheel speeds are omega_i = dcount_i (2 pi / cpr) / (n T_s) [rad/s],
the body twist is x = body_twist(params, omega) (eq. 3 inverted) and the pose
follows the exact SE(2) flow of eq. (1) over n T_s with that twist held.
This is the arithmetic of the simulated plant's encoders and of
``run_closed_loop(measure_pose=True)``, operation for operation, so a run
against the emulator reproduces the in-process numbers exactly.  Counting
from cumulative counts (not per-frame speeds) loses no motion when frames
are lost: the next status covers the gap.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..model import body_twist, integrate_pose
from ..params import RobotParams

__all__ = ["EncoderOdometry", "wrap32"]


def wrap32(d: int) -> int:
    """A difference of two uint32/int32 wire values as a signed 32-bit number."""
    return ((int(d) + 0x80000000) & 0xFFFFFFFF) - 0x80000000


class EncoderOdometry:
    """Body velocities [m/s, m/s, rad/s] and pose [m, m, rad] from encoder counts.

    Parameters
    ----------
    params : RobotParams
        Geometry (b, r, delta) and the period T_s [s].
    counts_per_rev : int
        Encoder counts per wheel revolution (the robot reports it in PONG).
    pose : (3,)
        Pose at the first status [m, m, rad].
    """

    def __init__(self, params: RobotParams, counts_per_rev: int, pose=(0.0, 0.0, 0.0)) -> None:
        if not isinstance(counts_per_rev, int) or counts_per_rev < 1:
            raise ParameterError("counts_per_rev", counts_per_rev, "must be a positive integer")
        self.params = params
        self.period_ms = round(params.T_s * 1000.0)
        self.q = 2.0 * math.pi / counts_per_rev  # wheel angle per count [rad]
        self.pose = np.array(pose, dtype=float)
        self.x = np.zeros(3)
        self.periods = 0  # robot periods since the first status
        self._t_ms = None
        self._counts = None

    @property
    def started(self) -> bool:
        return self._t_ms is not None

    def start(self, t_ms: int, counts) -> None:
        """Take the first status (time [ms], counts) as the origin; the robot is at ``pose``."""
        self._t_ms = int(t_ms)
        self._counts = [int(c) for c in counts]
        self.periods = 0

    def update(self, t_ms: int, counts) -> bool:
        """Fold in a newer status; False (and nothing changes) if it is not newer."""
        if self._t_ms is None:
            raise RuntimeError("EncoderOdometry.update() before start()")
        elapsed = wrap32(int(t_ms) - self._t_ms)
        n = round(elapsed / self.period_ms)
        if n <= 0:
            return False
        dt = n * self.params.T_s
        counts = [int(c) for c in counts]
        omega = np.array([wrap32(counts[i] - self._counts[i]) * self.q / dt for i in range(3)])
        self.x = body_twist(self.params, omega)
        self.pose = integrate_pose(self.pose, self.x, dt)
        self._t_ms, self._counts = int(t_ms), counts
        self.periods += n
        return True

    def predict(self, periods: int) -> np.ndarray:
        """Pose ``periods`` robot periods after the last status, the twist held (dead reckoning)."""
        if periods <= 0:
            return self.pose.copy()
        return integrate_pose(self.pose, self.x, periods * self.params.T_s)
