"""Identification of friction and inertia from experiments (paper's ref. [20]).

Conceicao, Moreira, Costa, IEEE/ASME TMech 14(3):377-381, 2009.  Workflow:

1. :func:`design_plan` -> :func:`write_plan`: constant voltage triples, one
   motion at a time, several levels of both signs, with run-downs;
2. play it on the robot (:class:`PlanPlayer` is a controller for the runner or
   the supervisor) or with :func:`simulate_plan` on the simulated plant;
3. :func:`identify` on the log: B, C per axis from the steady states, M and
   I_n from the transients, with confidence intervals;
4. :func:`report_text`, :func:`plot_fit`, and ``dump_params(result.params)``
   for the other commands.

Modules: plan (excitation), segments (log -> steady states), friction,
inertia, robust (least squares with intervals), estimate (the steps
together), report (text, JSON, plots).

Design notes: docs/identification.md.
"""

from .estimate import Estimate, Identification, IdentificationWarning, apply_estimates, identify
from .plan import (
    AXES,
    Plan,
    PlanPlayer,
    axis_pattern,
    breakaway_voltage,
    design_plan,
    read_plan,
    saturation_voltage,
    simulate_plan,
    write_plan,
)
from .report import plot_fit, report_dict, report_text

__all__ = [
    "AXES", "Plan", "PlanPlayer", "axis_pattern", "breakaway_voltage", "saturation_voltage",
    "design_plan", "write_plan", "read_plan", "simulate_plan", "identify", "Identification",
    "Estimate", "IdentificationWarning", "apply_estimates", "report_text", "report_dict",
    "plot_fit",
]
