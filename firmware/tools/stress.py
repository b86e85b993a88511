"""Run a check several times while busy processes load every core; all rounds must pass.

    python firmware/tools/stress.py --runs 5 --busy 2 --out build/firmware/stress \
        -- make --no-print-directory fw-e2e

``make test-stress`` runs the firmware and QEMU end-to-end checks this way: the
checks are judged in robot time (firmware/tools/e2e.py), so a loaded machine
must make them slower, never make them fail.  The busy processes are plain
CPU loops at the same priority as the checks, started before the first round
and stopped (by their process ids) after the last.  Each round's output goes to
``OUT/round-N.log``; with ``--collect GLOB`` the JSON results the checks write
(``{"name": ..., "ok": ...}``, firmware/tools/e2e.py --out) are removed before
each round and read after it, so a round reports which checks passed and which
did not run.  A summary (per round: exit status, wall time, the load average,
the checks) is printed and written to ``OUT/stress.json``.  Exits 1 if a round
failed.  Standard library only.
"""

import argparse
import glob
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

BUSY = "while True: pass"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--busy", type=int, default=2, help="busy processes (default 2)")
    ap.add_argument("--out", default="build/firmware/stress")
    ap.add_argument("--collect", default=None, metavar="GLOB",
                    help="JSON results of the checks, e.g. 'build/firmware/e2e-*.json'")
    ap.add_argument("cmd", nargs=argparse.REMAINDER)
    args = ap.parse_args()
    cmd = args.cmd[1:] if args.cmd[:1] == ["--"] else args.cmd
    if not cmd or args.runs < 1 or args.busy < 0:
        ap.error("need --runs >= 1, --busy >= 0 and a command after --")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(args.busy)]
    rounds, start = [], time.monotonic()
    try:
        for i in range(1, args.runs + 1):
            for f in glob.glob(args.collect or ""):
                os.remove(f)
            t0 = time.monotonic()
            with open(out / f"round-{i}.log", "w") as log:
                rc = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT)
            wall = time.monotonic() - t0
            load = os.getloadavg()[0]
            checks = {}
            for f in sorted(glob.glob(args.collect or "")):
                try:
                    r = json.loads(Path(f).read_text())
                    checks[r.get("name", f)] = {"ok": bool(r.get("ok")),
                                                "goal_times": r.get("goal_times")}
                except (OSError, ValueError) as exc:
                    checks[f] = {"ok": False, "error": str(exc)}
            rounds.append({"round": i, "exit": rc, "wall_s": round(wall, 1),
                           "load_1min": round(load, 2), "checks": checks})
            failed = [n for n, c in checks.items() if not c["ok"]]
            print(f"stress: round {i}/{args.runs}: {'ok' if rc == 0 else f'FAILED ({rc})'} "
                  f"in {wall:.0f} s, load average {load:.1f}; {len(checks)} checks"
                  + (f", failed: {', '.join(failed)}" if failed else ""),
                  file=sys.stderr, flush=True)
    finally:
        for p in busy:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGTERM)
            p.wait()
    passed = sum(r["exit"] == 0 for r in rounds)
    summary = {"command": cmd, "busy": args.busy, "runs": args.runs, "passed": passed,
               "wall_s": round(time.monotonic() - start, 1), "rounds": rounds}
    (out / "stress.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"stress: {passed}/{args.runs} rounds passed with {args.busy} busy processes, "
          f"{summary['wall_s']:.0f} s (logs in {out})", file=sys.stderr)
    return 0 if passed == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
