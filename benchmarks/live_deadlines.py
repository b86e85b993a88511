"""The 50 ms loop with and without a Foxglove viewer: ``omnimpc run`` against
``omnimpc robot-sim`` on a pty, the same run (the square, ``--duration`` s, CSV + MCAP log)
three ways -- no ``--live``; ``--live`` with nobody connected; ``--live`` with a client
subscribed to every channel (the live tests' client, tests/foxglove_client.py) -- and the
supervisor's own deadline statistics (its ``--summary``: wake-up jitter, compute time
status -> command, period, deadline misses) side by side.  Then the file sizes of the
run's log: CSV, MCAP (zstd and uncompressed) and Parquet.

    .venv/bin/python benchmarks/live_deadlines.py [--duration 20] [--json FILE]

Times are this machine's, under whatever else it runs: compare the columns with each
other, not with another machine.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import select
import subprocess
import sys
import threading
import time
from pathlib import Path
from tempfile import TemporaryDirectory

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from foxglove_client import collect  # noqa: E402

PY = [sys.executable, "-m", "omnimpc.cli"]
TOPICS = ("/run", "/tf", "/pose", "/pose_true", "/scene")


def _one(d: Path, mode: str, duration: float) -> dict:
    d.mkdir()
    emu_err = open(d / "emu.err", "w")  # noqa: SIM115
    run_err = open(d / "run.err", "w")  # noqa: SIM115
    emu = subprocess.Popen([*PY, "robot-sim", "--port", "pty", "--duration", "600"],
                           stdout=subprocess.PIPE, stderr=emu_err, text=True)
    received = {}
    try:
        select.select([emu.stdout], [], [], 60)
        port = emu.stdout.readline().strip()
        live = ["--live", "127.0.0.1:0"] if mode != "no --live" else []
        run = subprocess.Popen([*PY, "run", "--port", port, "--controller", "MPC-COMP",
                                "--duration", str(duration), "--log", str(d / "run.csv"),
                                "--mcap", str(d / "run.mcap"), "--summary",
                                str(d / "run.json"), "--quiet", "--link-loss", "20", *live],
                               stdout=subprocess.DEVNULL, stderr=run_err)
        if mode == "--live, client subscribed":
            while run.poll() is None:
                m = re.search(r"live on (ws://\S+)", (d / "run.err").read_text())
                if m:
                    break
                time.sleep(0.02)
            t = threading.Thread(target=lambda: received.update(
                collect(m.group(1), TOPICS, timeout=duration + 60)))
            t.start()
        run.wait(duration + 120)
        if mode == "--live, client subscribed":
            t.join()
    finally:
        for p in (emu,):
            p.terminate()
            p.wait(20)
        emu.stdout.close()
        emu_err.close()
        run_err.close()
    s = json.loads((d / "run.json").read_text())
    return {"mode": mode, "reason": s["reason"], "load": os.getloadavg()[0],
            "periods": s["periods"], "deadline_misses": s["deadline_misses"],
            "timeouts": s["timeouts"], "jitter_s": s["jitter_s"], "compute_s": s["compute_s"],
            "period_s": s["period_s"],
            "received": {k: len(v) for k, v in received.items()} or None}


def _sizes(d: Path) -> dict:
    from omnimpc.cli import main

    main(["log", "convert", str(d / "run.mcap"), "--to", "mcap", "--out",
          str(d / "raw.mcap"), "--no-compress"])
    main(["log", "convert", str(d / "run.mcap"), "--to", "parquet", "--out",
          str(d / "run.parquet")])
    main(["log", "convert", str(d / "run.csv"), "--to", "parquet", "--out",
          str(d / "csv.parquet")])
    return {"csv": (d / "run.csv").stat().st_size, "mcap_zstd": (d / "run.mcap").stat().st_size,
            "mcap_uncompressed": (d / "raw.mcap").stat().st_size,
            "parquet_zstd_from_mcap": (d / "run.parquet").stat().st_size,
            "parquet_zstd_from_csv": (d / "csv.parquet").stat().st_size,
            "rows": sum(1 for _ in open(d / "run.csv")) - 1}


def _row_cost(tmp: Path, n: int = 2000) -> dict:
    """Median and 99th percentile [s] of one supervisor row written by the log writer, to
    each destination (a live server with nobody connected)."""
    from omnimpc.log import SUPERVISOR_COLUMNS, CsvLog, LogTarget
    from omnimpc.viz.live import LiveServer

    out = {}
    with LiveServer("127.0.0.1", 0) as srv:
        for name, target in (("csv", LogTarget(csv=tmp / "c.csv")),
                             ("csv + mcap", LogTarget(csv=tmp / "m.csv", mcap=tmp / "m.mcap")),
                             ("csv + live", LogTarget(csv=tmp / "l.csv", live=srv)),
                             ("csv + mcap + live", LogTarget(csv=tmp / "a.csv",
                                                             mcap=tmp / "a.mcap", live=srv))):
            with CsvLog(target, extra=SUPERVISOR_COLUMNS, keep=False) as log:
                row = [0.123456789012345] * len(log.columns)
                ts = []
                for k in range(n):
                    row[0] = k * 0.05
                    t = time.perf_counter()
                    log.write(row)
                    ts.append(time.perf_counter() - t)
            ts.sort()
            out[name] = {"median": ts[n // 2], "p99": ts[n * 99 // 100]}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=2, help="runs of each mode, interleaved")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    rows = []
    with TemporaryDirectory() as tmp:
        modes = ("no --live", "--live, no client", "--live, client subscribed")
        for rep in range(args.repeat):
            for i, mode in enumerate(modes):
                rows.append(_one(Path(tmp) / f"{rep}-{i}", mode, args.duration))
        sizes = _sizes(Path(tmp) / "0-0")
        cost = _row_cost(Path(tmp))
    ms = 1e3
    print(f"| {args.duration:g} s of the square | end | load | periods | misses | jitter median "
          "/ p99 / max [ms] | compute median / p99 / max [ms] | period p99 / max [ms] |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        j, c, p = r["jitter_s"], r["compute_s"], r["period_s"]
        print(f"| {r['mode']} | {r['reason']} | {r['load']:.1f} | {r['periods']} | "
              f"{r['deadline_misses']} | "
              f"{j['median'] * ms:.3f} / {j['p99'] * ms:.2f} / {j['max'] * ms:.2f} | "
              f"{c['median'] * ms:.3f} / {c['p99'] * ms:.2f} / {c['max'] * ms:.2f} | "
              f"{p['p99'] * ms:.2f} / {p['max'] * ms:.2f} |")
    for r in rows:
        if r["received"]:
            print(f"client received: {r['received']}")
    print(f"\nlog of the {args.duration:g} s run ({sizes['rows']} rows):")
    for k, v in sizes.items():
        if k != "rows":
            print(f"  {k:24s} {v:9d} bytes")
    print("\none log row (the supervisor's columns), in-process:")
    for k, v in cost.items():
        print(f"  {k:20s} median {v['median'] * 1e6:7.1f} us   p99 {v['p99'] * 1e6:8.1f} us")
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": rows, "sizes": sizes, "row_cost": cost},
                                              indent=2) + "\n")


if __name__ == "__main__":
    main()
