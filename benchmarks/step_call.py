"""Cost of one controller call from Python: ``step()`` against ``step_into()``.

    .venv/bin/python benchmarks/step_call.py [--calls N] [--rounds R]

Both solve the same QP (paper tuning, Table I, one fixed instance with the
6 V bound inactive); ``step`` also builds a :class:`omnimpc.mpc.StepResult`,
``step_into`` writes u into a preallocated array.  The two are timed in
interleaved rounds in one process (so machine load hits both alike) and the
minimum over rounds of the mean per call is reported, for the public methods
of ``MPCComp`` and for the bare C methods of ``omnimpc._core.Controller``.
Wall time only: nothing here is asserted (the tests check results, not speed).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from omnimpc import TABLE_I
from omnimpc.discretize import discretize
from omnimpc.model import continuous_model
from omnimpc.mpc import MPCComp


def _time_step(f, x, xbar, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        f(x, xbar)
    return (time.perf_counter() - t0) / n


def _time_step_into(f, out, x, xbar, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        f(out, x, xbar)
    return (time.perf_counter() - t0) / n


def measure(calls: int, rounds: int) -> dict:
    ctrl = MPCComp(discretize(continuous_model(TABLE_I)))
    x = np.array([0.1, 0.0, 0.0])
    xbar = np.tile([0.3, 0.3, 0.0], (ctrl.H_p, 1))
    out = np.empty(3)
    # what callers write: the methods looked up on the object at each call
    cases = {
        "step": lambda n: _time_step(ctrl.step, x, xbar, n),
        "step_into": lambda n: _time_step_into(ctrl.step_into, out, x, xbar, n),
        "c_step": lambda n: _time_step(ctrl._ctrl.step, x, xbar, n),
        "c_step_into": lambda n: _time_step_into(ctrl._ctrl.step_into, out, x, xbar, n),
    }
    for f in cases.values():  # warm up caches and the interpreter's specialisation
        f(max(1, calls // 10))
    best = dict.fromkeys(cases, float("inf"))
    for _ in range(rounds):
        for name, f in cases.items():
            best[name] = min(best[name], f(calls))
    return {
        "calls_per_round": calls,
        "rounds": rounds,
        "step_us": best["step"] * 1e6,
        "step_into_us": best["step_into"] * 1e6,
        "ratio": best["step"] / best["step_into"],
        "c_step_us": best["c_step"] * 1e6,
        "c_step_into_us": best["c_step_into"] * 1e6,
        "c_ratio": best["c_step"] / best["c_step_into"],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000, help="calls per round (default 20000)")
    ap.add_argument("--rounds", type=int, default=15, help="interleaved rounds (default 15)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    r = measure(args.calls, args.rounds)
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"MPCComp.step       {r['step_us']:.3f} us")
    print(f"MPCComp.step_into  {r['step_into_us']:.3f} us")
    print(f"ratio              {r['ratio']:.2f}")
    print(f"(C methods alone: step {r['c_step_us']:.3f} us, step_into "
          f"{r['c_step_into_us']:.3f} us, ratio {r['c_ratio']:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
