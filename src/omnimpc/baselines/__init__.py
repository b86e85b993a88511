"""Baseline controllers the paper's MPC-COMP is compared with: MPC-LMI and PID."""

from .lmi import MPCLMI, LMITuning
from .pid import PID, PIDTuning

__all__ = ["MPCLMI", "LMITuning", "PID", "PIDTuning"]
