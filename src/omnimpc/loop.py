"""Closed-loop runner: guidance -> controller -> plant at T_s, one log row per period.

Any controller works that has ``H_p`` and ``step(x, xbar)`` returning an
object with ``u``, ``u_c``, ``u_f``, ``status``, ``iterations``,
``fallback`` and ``solve_time`` (MPC-COMP's StepResult, or
:class:`ControlResult` for the baselines).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np

from .log import CsvLog
from .model import integrate_pose
from .plant import Plant

__all__ = ["ControlResult", "RunResult", "run_closed_loop"]


@dataclass
class ControlResult:
    """What a controller step returns (the fields the runner logs)."""

    u: tuple
    u_c: tuple
    u_f: tuple = (0.0, 0.0, 0.0)
    status: int = 0
    iterations: int = 0
    fallback: bool = False
    solve_time: float = 0.0


@dataclass
class RunResult:
    """A finished run: the log columns as arrays and the guidance's goal arrivals."""

    log: dict
    arrivals: list
    controller: str
    completed: bool

    def __getitem__(self, key: str) -> np.ndarray:
        return self.log[key]


def run_closed_loop(controller, guidance, plant: Plant, duration: float, *, log_path=None,
                    progress: bool | None = None, stop_when_done: bool = True,
                    settle_time: float = 1.0, measure_pose: bool = False) -> RunResult:
    """Run the cascade for ``duration`` [s] (or until the guidance is done + ``settle_time``).

    Parameters
    ----------
    controller : object with ``H_p`` and ``step(x, xbar)``
    guidance : GoalGuidance or PathGuidance (``references(t, pose, H_p)``)
    plant : Plant
        Simulated robot, already reset to its start pose.
    duration : float
        Longest run [s].
    log_path : path or None
        CSV log written (and flushed) row by row.
    progress : bool or None
        Show progress on stderr; default: when the run is longer than 5 s and
        stderr is a terminal.
    measure_pose : bool
        Feed the guidance the pose integrated from measured velocities
        (odometry) instead of the true pose.
    """
    T_s = plant.params.T_s
    n = int(round(duration / T_s))
    if progress is None:
        progress = duration > 5.0 and sys.stderr.isatty()
    meas_x = true_x = plant.state
    pose = plant.pose.copy()
    odom = pose.copy()
    done_at = None
    name = getattr(controller, "name", type(controller).__name__)
    with CsvLog(log_path) as log:
        for k in range(n):
            t = k * T_s
            guide_pose = odom if measure_pose else pose
            xbar = guidance.references(t, guide_pose, controller.H_p)
            t0 = time.perf_counter()
            r = controller.step(meas_x, xbar)
            step_time = time.perf_counter() - t0
            log.write((
                t, *map(float, pose), *map(float, meas_x), *map(float, true_x),
                *map(float, xbar[0]),
                *map(float, r.u_c), *map(float, r.u_f), *map(float, r.u),
                int(r.status), int(r.iterations), int(bool(r.fallback)),
                step_time, float(r.solve_time),
            ))
            m = plant.step(r.u)
            meas_x, pose, true_x = m.x, m.pose, plant.state
            if measure_pose:
                odom = integrate_pose(odom, meas_x, T_s)
            if progress and k % 20 == 0:
                print(f"\r{name}: t = {t:6.2f} / {duration:.1f} s", end="", file=sys.stderr)
            if stop_when_done and guidance.done:
                done_at = t if done_at is None else done_at
                if t - done_at >= settle_time:
                    break
        if progress:
            print(file=sys.stderr)
        result = log.array()
    return RunResult(log=result, arrivals=list(getattr(guidance, "arrivals", [])),
                     controller=name, completed=bool(guidance.done))
