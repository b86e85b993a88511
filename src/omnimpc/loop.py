"""Closed-loop runner: the cascade against a simulated plant, one log row per period.

Any :class:`~omnimpc.contracts.Controller`, :class:`~omnimpc.contracts.Guidance`
and :class:`~omnimpc.contracts.Plant` work together here; one period is
:class:`omnimpc.cascade.Cascade` (shared with the link's supervisor).
"""

from __future__ import annotations

import sys

from .cascade import Cascade
from .contracts import Controller, Guidance, Plant, RunResult
from .log import CsvLog
from .model import integrate_pose
from .params import check_sample_time

__all__ = ["RunResult", "run_closed_loop"]


def run_closed_loop(controller: Controller, guidance: Guidance, plant: Plant,
                    duration: float, *, log_path=None, progress: bool | None = None,
                    stop_when_done: bool = True, settle_time: float = 1.0,
                    measure_pose: bool = False) -> RunResult:
    """Run the cascade for ``duration`` [s] (or until the guidance is done + ``settle_time``).

    Parameters
    ----------
    controller : Controller
    guidance : Guidance
    plant : Plant
        Simulated robot (omnimpc.plant.Plant or another), already reset to its start pose.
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
    for what, part in (("controller T_s", controller), ("guidance T_s", guidance)):
        if getattr(part, "T_s", None) is not None:  # the plant's params own T_s
            check_sample_time(what, part.T_s, plant.params)
    n = int(round(duration / T_s))
    if progress is None:
        progress = duration > 5.0 and sys.stderr.isatty()
    cascade = Cascade(controller, guidance, u_max=plant.params.u_max,
                      stop_when_done=stop_when_done, settle_time=settle_time)
    meas_x = true_x = plant.state
    pose = plant.pose.copy()
    odom = pose.copy()
    name = cascade.name
    with CsvLog(log_path) as log:
        for k in range(n):
            t = k * T_s
            p = cascade.step(t, odom if measure_pose else pose, meas_x, true_x, logged_pose=pose)
            log.write(p.row)
            m = plant.step(p.u)
            meas_x, pose, true_x = m.x, m.pose, plant.state
            if measure_pose:
                odom = integrate_pose(odom, meas_x, T_s)
            if progress and k % 20 == 0:
                print(f"\r{name}: t = {t:6.2f} / {duration:.1f} s", end="", file=sys.stderr)
            if cascade.finished(t):
                break
        if progress:
            print(file=sys.stderr)
        result = log.array()
    done = bool(guidance.done)
    return RunResult(log=result, arrivals=list(getattr(guidance, "arrivals", [])),
                     controller=name, completed=done,
                     reason="done" if done and stop_when_done else "duration")
