"""Closed-loop speed: the square (Table II) in the Python loop and in the C batch, per controller.

    .venv/bin/python benchmarks/closed_loop.py [--rounds R] [--batch N] [--json FILE]

The same run - ``omnimpc reproduce fig6``'s square: Table I, the demo's robot
(stick-slip, armature, 38 912-count encoders), 1 ms plant step, done 1 s after
G4 - timed in interleaved rounds in one process (so machine load hits every
row alike): with MPC-COMP and MPC-COMP-OF once in
:func:`omnimpc.loop.run_closed_loop` with omnimpc.plant, and with MPC-COMP,
MPC-COMP-W, MPC-COMP-OF and PID ``--batch`` times in one
:func:`omnimpc.fastloop.run_batch` call each (one C call for the batch; also
timed without the binding's set-up).  Real-time factor = simulated time / wall
time, in one process (one core), and simulated time / the process's CPU time
(what a core gives it when the machine is shared).  The median over rounds is
reported.

Everything runs inside :func:`omnimpc.threads.one_core` (as ``omnimpc sweep``'s
workers do), and the CPU time of every thread of the process is read from
/proc/self/task: the table's last line says how much of it went to threads
other than the one running the loop (BLAS pools spinning after a call, for
instance).  Wall time only: nothing is asserted here (the tests check results;
the runs are checked to reach the same goals at the same times in both loops).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import threading
import time

from omnimpc import fastloop
from omnimpc.controllers import make_controller
from omnimpc.experiments.setup import ROBOT, robot
from omnimpc.guidance import TABLE_II, GoalGuidance
from omnimpc.loop import run_closed_loop
from omnimpc.params import TABLE_I
from omnimpc.threads import one_core

PYTHON = ("MPC-COMP", "MPC-COMP-OF")
C = ("MPC-COMP", "MPC-COMP-W", "MPC-COMP-OF", "PID")


def thread_ticks() -> dict:
    """CPU clock ticks (user + system) of each thread of this process, by thread id."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat", encoding="ascii") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        out[int(tid)] = int(fields[11]) + int(fields[12])
    return out


def python_round(name: str):
    plant = robot(TABLE_I)
    ctrl = make_controller(name, TABLE_I)
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_closed_loop(ctrl, GoalGuidance(TABLE_II), plant, 40.0)
    return time.perf_counter() - t0, time.process_time() - c0, len(res["t_s"]), res.arrivals


def c_round(name: str, batch: int):
    ctrl = make_controller(name, TABLE_I)  # one object: run_batch resets it per run
    runs = [fastloop.FastRun(ctrl, GoalGuidance(TABLE_II), TABLE_I, ROBOT, 40.0)
            for _ in range(batch)]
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
    rtf: dict = {}   # row -> {"wall": [...], "cpu": [...], "call": [...]}
    arrivals: dict = {}
    main_tid = threading.get_native_id()
    with one_core():
        ticks0 = thread_ticks()
        for _ in range(args.rounds):
            for name in PYTHON:
                wall, cpu, steps, arr = python_round(name)
                r = rtf.setdefault(("python", name), {"wall": [], "cpu": []})
                r["wall"].append(steps * T_s / wall)
                r["cpu"].append(steps * T_s / cpu)
                arrivals[("python", name)] = arr
            for name in C:
                wall, cpu, c_only, steps, arr = c_round(name, args.batch)
                r = rtf.setdefault(("c", name), {"wall": [], "cpu": [], "call": []})
                r["wall"].append(steps * T_s / wall)
                r["cpu"].append(steps * T_s / cpu)
                r["call"].append(steps * T_s / c_only)
                arrivals[("c", name)] = arr
        ticks1 = thread_ticks()
    spent = {t: ticks1[t] - ticks0.get(t, 0) for t in ticks1}
    total = sum(spent.values())
    others = total - spent.get(main_tid, 0)
    med = statistics.median
    print(f"Closed loop, square (Table II), {args.rounds} interleaved rounds, one process "
          f"({os.cpu_count()} cores on this machine; load average {os.getloadavg()[0]:.2f} "
          "at the end):")
    print("| loop | controller | real-time factor, wall (median) | real-time factor, CPU time "
          "of the process | the C call alone, wall | control steps/s (wall) | vs Python "
          "MPC-COMP (wall) |")
    print("|---|---|---|---|---|---|---|")
    base = med(rtf[("python", "MPC-COMP")]["wall"])
    for (loop, name), r in rtf.items():
        label = ("Python (omnimpc.loop + omnimpc.plant)" if loop == "python" else
                 f"C batch, {args.batch} runs per call (omnimpc.fastloop)")
        call = f"{med(r['call']):,.0f}" if "call" in r else "-"
        print(f"| {label} | {name} | {med(r['wall']):,.0f} | {med(r['cpu']):,.0f} | {call} | "
              f"{med(r['wall']) / T_s:,.0f} | {med(r['wall']) / base:,.0f}x |")
    print(f"threads of the process: {len(spent)}; CPU time of threads other than the loop's: "
          f"{others} of {total} ticks ({100.0 * others / max(total, 1):.1f} %)")
    same = {name: [round(a, 9) for a in arrivals[("python", name)]]
            == [round(a, 9) for a in arrivals[("c", name)]] for name in PYTHON}
    for name in PYTHON:
        print(f"{name} goal arrivals [s]: Python {arrivals[('python', name)]}, "
              f"C {arrivals[('c', name)]} ({'same' if same[name] else 'DIFFERENT'})")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"rounds": args.rounds, "batch": args.batch,
                       "rtf": {f"{loop}:{name}": r for (loop, name), r in rtf.items()},
                       "other_thread_ticks": others, "total_ticks": total,
                       "same_arrivals": same}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
