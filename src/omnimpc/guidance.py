"""Outer loop: inverse kinematics from the pose to H_p velocity references (eqs. 30-32).

Two kinds of guidance share one interface, ``references(t, pose, H_p)``
returning the (H_p, 3) array xbar(k+1..k+H_p) in body coordinates (the
paper numbers them xbar(k+j|k), j = 0..H_p-1, in eq. 30; they are the
references of the predicted x(k+1..k+H_p) in the cost of eq. 18):

* :class:`GoalGuidance` - the paper's goal sequence (Table II).  For the
  current goal (xbar_r, ybar_r, thetabar, v_nav), eqs. (30)-(32):
  phi = atan2(ybar_r - y_r, xbar_r - x_r),
  e = [v_nav cos phi, v_nav sin phi, thetabar - theta],  xbar = R_o(theta) e.
  Headings are continuous: a goal at 2 pi is one full turn from 0, never 0.
  Arrival rule (the paper gives none): a goal counts as reached when the
  robot is within ``tolerance`` (default 2 cm) of it, or has passed it (its
  position projected on the leg from the previous goal lies beyond the goal),
  so a goal is never circled.  After the last goal the translational
  reference is zero and the heading reference stays.
* :class:`PathGuidance` - a time-parameterised path p_d(t) (a circle, a
  figure eight, CSV waypoints): the world velocity reference is the path's
  velocity plus a proportional correction, xbar = R_o(theta) [dp_d/dt +
  k_p (p_d - p)], the same inverse kinematics as eq. (30) with the path's
  velocity in place of v_nav [cos phi, sin phi].
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError, ParameterError
from .params import TABLE_I

__all__ = [
    "Goal",
    "TABLE_II",
    "GoalGuidance",
    "PathGuidance",
    "CirclePath",
    "FigureEightPath",
    "WaypointPath",
    "body_references",
    "VelocityProfile",
    "SineProfile",
    "StepProfile",
]


@dataclass(frozen=True)
class Goal:
    """One goal of a sequence: position [m], heading [rad] (continuous), v_nav [m/s]."""

    x: float
    y: float
    theta: float
    v_nav: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta", "v_nav"):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(name, getattr(self, name), "must be finite")
        if self.v_nav < 0:
            raise ParameterError("v_nav", self.v_nav, "must be >= 0")


# Table II: the square, from pose (0, 0, 0) at rest.
TABLE_II = (
    Goal(1.0, 0.0, 0.5 * math.pi, 0.2),
    Goal(1.0, 1.0, math.pi, 0.5),
    Goal(0.0, 1.0, 1.5 * math.pi, 0.2),
    Goal(0.0, 0.0, 2.0 * math.pi, 0.5),
)


def body_references(theta: float, world: np.ndarray) -> np.ndarray:
    """Rows [vx, vy, w] in the world frame -> body references by R_o(theta) (eq. 30)."""
    c, s = math.cos(theta), math.sin(theta)
    world = np.asarray(world, dtype=float)
    out = np.empty_like(world)
    out[:, 0] = c * world[:, 0] + s * world[:, 1]
    out[:, 1] = -s * world[:, 0] + c * world[:, 1]
    out[:, 2] = world[:, 2]
    return out


class GoalGuidance:
    """The paper's goal-sequence outer loop (eqs. 30-32) with a documented arrival rule.

    Parameters
    ----------
    goals : sequence of Goal
        Visited in order (Table II by default).
    start : (x, y) [m]
        Where the first leg starts (for the passed-the-goal test and metrics).
    tolerance : float
        Arrival distance [m], default 0.02.
    """

    def __init__(self, goals=TABLE_II, start=(0.0, 0.0), tolerance: float = 0.02) -> None:
        self.goals = tuple(goals)
        if not self.goals:
            raise ParameterError("goals", goals, "need at least one goal")
        if not (math.isfinite(tolerance) and tolerance > 0):
            raise ParameterError("tolerance", tolerance, "must be a distance > 0 [m]")
        self.start = (float(start[0]), float(start[1]))
        self.tolerance = float(tolerance)
        self.reset()

    def reset(self) -> None:
        """Back to the first goal."""
        self.index = 0
        self.arrivals: list[float] = []  # time [s] each goal was reached

    @property
    def done(self) -> bool:
        """True once the last goal has been reached."""
        return self.index >= len(self.goals)

    @property
    def goal(self) -> Goal:
        """The current goal (the last one once done)."""
        return self.goals[min(self.index, len(self.goals) - 1)]

    def leg_start(self, i: int) -> tuple[float, float]:
        """Start point of leg i: the previous goal, or ``start``."""
        return self.start if i == 0 else (self.goals[i - 1].x, self.goals[i - 1].y)

    def _reached(self, pose) -> bool:
        g = self.goal
        dx, dy = g.x - pose[0], g.y - pose[1]
        if math.hypot(dx, dy) <= self.tolerance:
            return True
        sx, sy = self.leg_start(self.index)
        lx, ly = g.x - sx, g.y - sy
        return (lx * lx + ly * ly) > 0 and (pose[0] - sx) * lx + (pose[1] - sy) * ly > (
            lx * lx + ly * ly
        )

    def references(self, t: float, pose, H_p: int) -> np.ndarray:
        """xbar(k+1..k+H_p) [m/s, m/s, rad/s] for the pose [m, m, rad] at time t [s]."""
        while not self.done and self._reached(pose):
            self.arrivals.append(float(t))
            self.index += 1
        g = self.goal
        theta = float(pose[2])
        if self.done:
            e = np.array([0.0, 0.0, g.theta - theta])
        else:
            phi = math.atan2(g.y - pose[1], g.x - pose[0])  # eq. (32)
            # eq. (31)
            e = np.array([g.v_nav * math.cos(phi), g.v_nav * math.sin(phi), g.theta - theta])
        return body_references(theta, np.tile(e, (H_p, 1)))  # (30), one goal for all j


class _Path:
    """A time-parameterised reference pose p_d(t) = [x, y, theta] and its rate."""

    duration: float

    def pose(self, t: float) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def rate(self, t: float) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


class CirclePath(_Path):
    """Circle of ``radius`` [m] about ``centre`` at ``speed`` [m/s], CCW, starting at angle 0.

    ``heading`` "fixed" keeps theta at 0 (an omnidirectional robot need not
    turn); "tangent" faces along the path.
    """

    def __init__(self, radius=0.5, speed=0.3, centre=(0.0, 0.5), laps=1.0, heading="fixed"):
        if not (radius > 0 and speed > 0 and laps > 0):
            raise ParameterError("radius/speed/laps", (radius, speed, laps), "must be > 0")
        if heading not in ("fixed", "tangent"):
            raise ParameterError("heading", heading, "must be 'fixed' or 'tangent'")
        self.radius, self.speed, self.centre, self.heading = radius, speed, centre, heading
        self.omega = speed / radius
        self.duration = laps * 2 * math.pi / self.omega

    def pose(self, t):
        a = self.omega * t - math.pi / 2
        th = a + math.pi / 2 if self.heading == "tangent" else 0.0
        return np.array([self.centre[0] + self.radius * math.cos(a),
                         self.centre[1] + self.radius * math.sin(a), th])

    def rate(self, t):
        a = self.omega * t - math.pi / 2
        w = self.omega if self.heading == "tangent" else 0.0
        return np.array([-self.radius * self.omega * math.sin(a),
                         self.radius * self.omega * math.cos(a), w])


class FigureEightPath(_Path):
    """Lemniscate x = A sin(a t), y = (A/2) sin(2 a t), period ``period`` [s], heading fixed."""

    def __init__(self, size=0.6, period=16.0, laps=1.0):
        if not (size > 0 and period > 0 and laps > 0):
            raise ParameterError("size/period/laps", (size, period, laps), "must be > 0")
        self.size, self.a = size, 2 * math.pi / period
        self.duration = laps * period

    def pose(self, t):
        return np.array([self.size * math.sin(self.a * t),
                         0.5 * self.size * math.sin(2 * self.a * t), 0.0])

    def rate(self, t):
        return np.array([self.size * self.a * math.cos(self.a * t),
                         self.size * self.a * math.cos(2 * self.a * t), 0.0])


class WaypointPath(_Path):
    """Piecewise-linear path through timed waypoints (t [s], x [m], y [m], theta [rad]).

    Read from a CSV file with header ``t,x,y,theta`` by :meth:`from_csv`.
    Times must increase strictly; theta is continuous (not wrapped).
    """

    def __init__(self, t, x, y, theta):
        self.t = np.asarray(t, dtype=float)
        self.p = np.column_stack([x, y, theta]).astype(float)
        if self.t.ndim != 1 or self.t.size < 2:
            raise InputError("waypoints: need at least two rows")
        if not np.all(np.isfinite(self.t)) or not np.all(np.isfinite(self.p)):
            raise InputError("waypoints: values must be finite")
        if np.any(np.diff(self.t) <= 0):
            k = int(np.argmax(np.diff(self.t) <= 0)) + 2
            raise InputError(f"waypoints: time must increase strictly (row {k})")
        self.duration = float(self.t[-1] - self.t[0])

    @classmethod
    def from_csv(cls, path: str | Path) -> WaypointPath:
        """Load ``t,x,y,theta`` rows (header required)."""
        rows = []
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            missing = {"t", "x", "y", "theta"} - set(reader.fieldnames or [])
            if missing:
                raise InputError(f"{path}: missing column(s) {sorted(missing)}")
            for lineno, row in enumerate(reader, start=2):
                try:
                    rows.append([float(row[k]) for k in ("t", "x", "y", "theta")])
                except (TypeError, ValueError) as exc:
                    raise InputError(f"{path}:{lineno}: not a number ({exc})") from exc
        a = np.array(rows)
        if a.shape[0] < 2:
            raise InputError(f"{path}: need at least two waypoints")
        return cls(a[:, 0] - a[0, 0], a[:, 1], a[:, 2], a[:, 3])

    def _segment(self, t):
        return int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2))

    def pose(self, t):
        t = min(max(t, self.t[0]), self.t[-1])
        i = self._segment(t)
        s = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        return self.p[i] + s * (self.p[i + 1] - self.p[i])

    def rate(self, t):
        if t >= self.t[-1]:
            return np.zeros(3)
        i = self._segment(t)
        return (self.p[i + 1] - self.p[i]) / (self.t[i + 1] - self.t[i])


class PathGuidance:
    """Track a time-parameterised path; ``k_p`` [1/s] gains for (x, y) and theta.

    References at t_j = t + j T_s (j = 1..H_p) use the path ahead, the
    correction uses the current pose: xbar_j = R_o(theta) [rate(t_j) +
    k_p (pose_d(t_j) - pose)].
    """

    # T_s: the robot's RobotParams.T_s (the default is Table I's, not a second value)
    def __init__(self, path: _Path, T_s: float = TABLE_I.T_s, k_p: float = 2.0,
                 k_theta: float = 2.0):
        if not (T_s > 0 and k_p >= 0 and k_theta >= 0):
            raise ParameterError("T_s/k_p/k_theta", (T_s, k_p, k_theta), "must be >= 0")
        self.path, self.T_s, self.gains = path, T_s, np.array([k_p, k_p, k_theta])

    @property
    def done(self) -> bool:
        return False

    def reset(self) -> None:
        """Nothing to forget (the path is a function of time)."""

    def references(self, t: float, pose, H_p: int) -> np.ndarray:
        pose = np.asarray(pose, dtype=float)
        world = np.array([
            self.path.rate(t + j * self.T_s)
            + self.gains * (self.path.pose(t + j * self.T_s) - pose)
            for j in range(1, H_p + 1)
        ])
        return body_references(float(pose[2]), world)


class VelocityProfile:
    """Body-velocity references given directly as a function of time (the inner loop alone).

    ``profile(t)`` returns [v, v_n, w] [m/s, m/s, rad/s]; references are
    profile(t + j T_s), j = 1..H_p (the controller sees the future profile).
    """

    def __init__(self, profile, T_s: float = TABLE_I.T_s) -> None:
        self.profile, self.T_s = profile, T_s

    @property
    def done(self) -> bool:
        return False

    def reset(self) -> None:
        """Nothing to forget."""

    def references(self, t: float, pose, H_p: int) -> np.ndarray:
        return np.array([self.profile(t + j * self.T_s) for j in range(1, H_p + 1)], dtype=float)


class SineProfile:
    """[A sin(2 pi t / P), 0, 0] [m/s]: the reference of Fig. 5 (omnimpc.experiments.fig5),
    as a value the fast loop (omnimpc.fastloop) can read."""

    def __init__(self, amplitude: float = 0.3, period: float = 16.0) -> None:
        if not (math.isfinite(amplitude) and math.isfinite(period) and period > 0):
            raise ParameterError("amplitude/period", (amplitude, period),
                                 "must be finite, period > 0")
        self.amplitude, self.period = float(amplitude), float(period)

    def __call__(self, t: float) -> list[float]:
        return [self.amplitude * math.sin(2.0 * math.pi * t / self.period), 0.0, 0.0]


class StepProfile:
    """``first`` for t < ``step_s``, then ``second`` [m/s, m/s, rad/s]: the steps of Fig. 4
    (omnimpc.experiments.fig4.step_profile)."""

    def __init__(self, first, second, step_s: float = 3.0) -> None:
        self.first = [float(v) for v in first]
        self.second = [float(v) for v in second]
        if len(self.first) != 3 or len(self.second) != 3 or not step_s > 0:
            raise ParameterError("steps", (first, second, step_s),
                                 "need two references of 3 values and step_s > 0")
        self.step_s = float(step_s)

    def __call__(self, t: float) -> list[float]:
        return self.first if t < self.step_s else self.second
