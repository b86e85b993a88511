"""One period of the cascade (the paper's Fig. 3) and its log row, in one place.

guidance -> references (eqs. 30-32) -> controller step -> a command that is
finite and within +-u_max -> the row of :data:`omnimpc.log.RUN_SCHEMA`.  The
simulator (:func:`omnimpc.loop.run_closed_loop`), the link's supervisor and
the identification plan player all run their periods through
:class:`Cascade`, so they compute, check and log the same way; each adds
only what its side of the loop needs (a plant, the radio).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .contracts import Controller, Guidance, StepResult

__all__ = ["Cascade", "Period", "NAN3"]

NAN3 = (math.nan, math.nan, math.nan)


@dataclass
class Period:
    """What one period produced.

    Attributes
    ----------
    xbar : ndarray (H_p, 3)
        The references the controller got.
    result : StepResult
        The controller's answer.
    u : tuple of 3 float
        The command to send or apply [V]: finite, clipped to +-u_max, shaped.
    nonfinite : bool
        The controller answered NaN or inf; ``u`` is zero instead.
    step_time : float
        Wall time of the controller call [s].
    row : tuple
        The period's row of :data:`omnimpc.log.RUN_SCHEMA`.
    """

    xbar: np.ndarray
    result: StepResult
    u: tuple
    nonfinite: bool
    step_time: float
    row: tuple


class Cascade:
    """Guidance and controller, run one period at a time.

    Parameters
    ----------
    controller : Controller
    guidance : Guidance
    u_max : float
        Voltage limit [V]: commands are clipped to it (the robot clips too;
        this keeps what is logged what is applied, and keeps a radio frame in range).
    shape : callable or None
        Applied to the clipped command before it is logged and returned
        (the link's 1 mV quantisation); default: none.
    stop_when_done : bool
        :meth:`finished` ends the run ``settle_time`` [s] after the guidance is done.
    settle_time : float
    """

    def __init__(self, controller: Controller, guidance: Guidance, *, u_max: float,
                 shape=None, stop_when_done: bool = True, settle_time: float = 1.0) -> None:
        self.controller, self.guidance = controller, guidance
        self.u_max, self.shape = float(u_max), shape
        self.stop_when_done, self.settle_time = stop_when_done, float(settle_time)
        self.nonfinite = 0   # periods whose answer was not finite
        self._done_at = None

    @property
    def name(self) -> str:
        return getattr(self.controller, "name", type(self.controller).__name__)

    def step(self, t: float, pose, x, x_true=NAN3, *, logged_pose=None) -> Period:
        """Period at time ``t`` [s]: ``pose`` for the guidance, ``x`` the measured velocities,
        ``x_true`` the true ones when known (simulation); the row logs ``logged_pose``
        (default ``pose``: a simulation logs its true pose even when the guidance runs on
        odometry)."""
        xbar = self.guidance.references(t, pose, self.controller.H_p)
        t0 = time.perf_counter()
        r = self.controller.step(x, xbar)
        step_time = time.perf_counter() - t0
        u = tuple(float(v) for v in r.u)
        bad = not all(math.isfinite(v) for v in u)
        if bad:  # never let NaN/inf reach the motors: motors off instead
            self.nonfinite += 1
            u = (0.0, 0.0, 0.0)
        lim = self.u_max
        u = tuple(min(max(v, -lim), lim) for v in u)
        if self.shape is not None:
            u = tuple(float(v) for v in self.shape(u))
        row = (
            float(t), *map(float, pose if logged_pose is None else logged_pose),
            *map(float, x), *map(float, x_true),
            *map(float, xbar[0]),
            *map(float, r.u_c), *map(float, r.u_f), *u,
            int(r.status), int(r.iterations), int(bool(r.fallback)),
            step_time, float(r.solve_time),
        )
        return Period(xbar=xbar, result=r, u=u, nonfinite=bad, step_time=step_time, row=row)

    def finished(self, t: float) -> bool:
        """True once the guidance has been done for ``settle_time`` (if ``stop_when_done``)."""
        if not (self.stop_when_done and self.guidance.done):
            return False
        if self._done_at is None:
            self._done_at = t
        return t - self._done_at >= self.settle_time
