"""Closed-loop speed: the square (Table II) with MPC-COMP in the Python loop and the C batch.

    .venv/bin/python benchmarks/closed_loop.py [--rounds R] [--batch N] [--json FILE]

The same run - ``omnimpc reproduce fig6``'s MPC-COMP square: Table I, the
demo's robot (stick-slip, armature, 38 912-count encoders), 1 ms plant step,
done 1 s after G4 - timed in interleaved rounds in one process (so machine load
hits both alike): once in :func:`omnimpc.loop.run_closed_loop` with
omnimpc.plant, and ``--batch`` times in one :func:`omnimpc.fastloop.run_batch`
call (one C call for the batch; also timed without the binding's set-up).
Real-time factor = simulated time / wall time, in one process (one core), and
simulated time / the process's CPU time (what a core gives it when the machine is
shared).  The median over
rounds is reported.  Wall time only: nothing is asserted here (the tests check
results; the fast loop's runs are checked to reach the same goals at the same
times as the Python run).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

from omnimpc import fastloop
from omnimpc.controllers import make_controller
from omnimpc.experiments.setup import ROBOT, robot
from omnimpc.guidance import TABLE_II, GoalGuidance
from omnimpc.loop import run_closed_loop
from omnimpc.params import TABLE_I


def python_round():
    plant = robot(TABLE_I)
    ctrl = make_controller("MPC-COMP", TABLE_I)
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_closed_loop(ctrl, GoalGuidance(TABLE_II), plant, 40.0)
    return time.perf_counter() - t0, time.process_time() - c0, len(res["t_s"]), res.arrivals


def c_round(batch: int):
    runs = [fastloop.FastRun(make_controller("MPC-COMP", TABLE_I), GoalGuidance(TABLE_II),
                             TABLE_I, ROBOT, 40.0) for _ in range(batch)]
    t0, c0 = time.perf_counter(), time.process_time()
    res = fastloop.run_batch(runs)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return (wall, cpu, fastloop.last_batch_seconds, sum(r.metrics["rows"] for r in res),
            res[0].arrivals)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    T_s = TABLE_I.T_s
    py, cb, cc, py_cpu, cb_cpu = [], [], [], [], []
    arrivals = {}
    for _ in range(args.rounds):
        wall, cpu, steps, arr = python_round()
        py.append(steps * T_s / wall)
        py_cpu.append(steps * T_s / cpu)
        arrivals["python"] = arr
        wall, cpu, c_only, steps, arr = c_round(args.batch)
        cb.append(steps * T_s / wall)
        cb_cpu.append(steps * T_s / cpu)
        cc.append(steps * T_s / c_only)
        arrivals["c"] = arr
    med = statistics.median
    rows = [("Python loop (omnimpc.loop + omnimpc.plant)", med(py), med(py_cpu)),
            (f"C batch, {args.batch} runs per call (omnimpc.fastloop.run_batch)", med(cb),
             med(cb_cpu)),
            ("C batch, the C call alone (oms_run_batch)", med(cc), None)]
    print(f"Closed loop, square (Table II) with MPC-COMP, {args.rounds} interleaved rounds, "
          f"one process ({os.cpu_count()} cores on this machine; load average "
          f"{os.getloadavg()[0]:.2f} at the end):")
    print("| loop | real-time factor, wall (median) | real-time factor, CPU time of the "
          "process | control steps/s (wall) | vs Python (wall) |")
    print("|---|---|---|---|---|")
    for name, rtf, rtf_cpu in rows:
        cpu_txt = "-" if rtf_cpu is None else f"{rtf_cpu:,.0f}"
        print(f"| {name} | {rtf:,.0f} | {cpu_txt} | {rtf / T_s:,.0f} | "
              f"{rtf / rows[0][1]:,.0f}x |")
    same = [round(a, 9) for a in arrivals["python"]] == [round(a, 9) for a in arrivals["c"]]
    print(f"goal arrivals [s]: Python {arrivals['python']}, C {arrivals['c']}"
          f" ({'same' if same else 'DIFFERENT'})")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"rounds": args.rounds, "batch": args.batch,
                       "rtf_python": py, "rtf_c_batch": cb, "rtf_c_call": cc,
                       "rtf_python_cpu": py_cpu, "rtf_c_batch_cpu": cb_cpu,
                       "same_arrivals": same}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
