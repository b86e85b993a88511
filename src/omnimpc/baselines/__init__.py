"""Baseline controllers the paper's MPC-COMP is compared with: MPC-LMI and PID.

MPC-LMI needs cvxpy, which takes about a second to import: the names are
loaded on first use, so ``import omnimpc.baselines.pid`` stays fast.
"""

from __future__ import annotations

import importlib

__all__ = ["MPCLMI", "LMITuning", "PID", "PIDTuning"]

_WHERE = {"MPCLMI": "lmi", "LMITuning": "lmi", "PID": "pid", "PIDTuning": "pid"}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
