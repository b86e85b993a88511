"""The contracts every part of the cascade meets, and the result types they exchange.

One period of the paper's cascade (Sec. III, Fig. 3) is guidance -> controller
-> plant or robot -> measurement; :mod:`omnimpc.cascade` runs it for any
objects that meet these protocols, the way python-control's
``input_output_response`` runs any ``InputOutputSystem``:

* :class:`Guidance` turns the pose into H_p body-velocity references (eqs. 30-32);
* :class:`Controller` turns the measured velocities and the references into
  voltages (MPC-COMP, its variants, the baselines, an identification plan);
* :class:`Plant` holds voltages for one sample and measures (the simulated
  robot, a physics engine; over the link the supervisor stands in for it).

This module imports nothing of the package but the C core's status codes, so
everything else imports it downward.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from . import _core

__all__ = [
    "Status", "StepResult", "ControlResult", "Controller", "Guidance", "Measurement", "Plant",
    "RunResult",
]


#: Outcome of a controller step: the ``omc_status`` codes of ``core/include/omnimpc/mpc.h``,
#: read from the C core so that C and Python cannot disagree.
Status = enum.IntEnum("Status", _core.STATUS, module=__name__, qualname="Status")
Status.__doc__ = ("Outcome of a controller step (``omc_status`` in core/include/omnimpc/mpc.h); "
                  "``fallback`` in the step result says whether u is the shifted previous plan.")


@runtime_checkable
class StepResult(Protocol):
    """What one controller step returns: the voltages and how they were obtained."""

    u: object          # (3,) voltages to apply [V]
    u_c: object        # (3,) the optimised part [V]
    u_f: object        # (3,) friction compensation [V] (zero without)
    status: int        # a Status code
    iterations: int    # solver iterations (0 for controllers without a solver)
    fallback: bool     # u is not this step's solution (shifted previous plan, or zero)
    solve_time: float  # time the controller reports for its solve [s]


@dataclass
class ControlResult:
    """A :class:`StepResult` for controllers written in Python (baselines, plan player)."""

    u: tuple
    u_c: tuple
    u_f: tuple = (0.0, 0.0, 0.0)
    status: int = 0
    iterations: int = 0
    fallback: bool = False
    solve_time: float = 0.0


@runtime_checkable
class Controller(Protocol):
    """Measured body velocities and references in, voltages out, once per T_s."""

    name: str
    H_p: int   # rows of references it wants per step

    def reset(self) -> None:
        """Forget everything carried from step to step (plans, integrators, estimates)."""

    def step(self, x, xbar) -> StepResult:
        """One step: ``x`` (3,) measured [v, v_n, w], ``xbar`` (H_p, 3) references."""


@runtime_checkable
class Guidance(Protocol):
    """The outer loop: references from where the robot is."""

    @property
    def done(self) -> bool:
        """The trajectory is finished."""

    def references(self, t: float, pose, H_p: int) -> np.ndarray:
        """(H_p, 3) body-velocity references for t + j T_s, j = 1..H_p, at ``pose``."""


@dataclass
class Measurement:
    """What the robot reports after one sample.

    Attributes
    ----------
    x : ndarray (3,)
        Measured body velocities [m/s, m/s, rad/s].
    pose : ndarray (3,)
        True pose [x_r, y_r, theta] [m, m, rad] (a simulation's ground truth).
    u_applied : ndarray (3,)
        Voltages applied during the sample, after delay and saturation [V].
    t : float
        Time at the end of the sample [s].
    wheel_speeds : ndarray (3,)
        Measured wheel speeds [rad/s].
    """

    x: np.ndarray
    pose: np.ndarray
    u_applied: np.ndarray
    t: float
    wheel_speeds: np.ndarray = field(default_factory=lambda: np.zeros(3))


@runtime_checkable
class Plant(Protocol):
    """A robot in simulation: holds voltages for one sample, then measures."""

    params: object   # its RobotParams (T_s, u_max, geometry)
    pose: np.ndarray
    t: float

    def reset(self, pose=(0.0, 0.0, 0.0), x=(0.0, 0.0, 0.0)) -> None:
        """Place the robot at ``pose`` with body velocity ``x``, time 0."""

    def step(self, u, T: float | None = None) -> Measurement:
        """Hold ``u`` [V] for one sample (default T_s) and measure."""

    @property
    def state(self) -> np.ndarray:
        """True body velocities [v, v_n, w] (ground truth, for logs; never fed back).

        A plant may also have ``initial_measurement() -> Measurement``: what its
        sensors report before the first sample (the runner's first x; without
        it the runner starts from x = 0).
        """


@dataclass
class RunResult:
    """A finished run of the cascade, in simulation or on a robot (python-control's
    ``TimeResponseData``: one result type whatever ran).

    Attributes
    ----------
    log : dict of str -> ndarray
        The log's columns (omnimpc.log.RUN_SCHEMA, and the supervisor's after them).
    arrivals : list
        The guidance's goal arrivals (time, goal).
    controller : str
        The controller's name.
    completed : bool
        The trajectory was finished.
    reason : str
        Why the run stopped: done | duration | interrupted | link-lost | link-error |
        foreign-commands | not-onboard (the last four only over the link).
    summary : dict
        Counters and timings (the supervisor's; empty in simulation).
    """

    log: dict
    arrivals: list
    controller: str
    completed: bool
    reason: str = "done"
    summary: dict = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.log[key]
