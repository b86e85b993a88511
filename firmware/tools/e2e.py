"""End-to-end check of a robot firmware behind a pty: the square, then the watchdog.

    python firmware/tools/e2e.py --name host -- build/firmware/omnimpc-robot-host --port pty
    python firmware/tools/e2e.py --name mps2-an386 -- make -s firmware-qemu-run BOARD=mps2-an386

The robot command must print its pty path on the first line of stdout (as
``omnimpc robot-sim --port pty`` does).  Checks, each against docs/protocol.md:

1. ``omnimpc run --trajectory square`` reaches all four goals of Table II
   (exit status 0);
2. watchdog, supervisor killed (SIGKILL, no motors-off frames): the motors
   are zeroed (WATCHDOG flag, u = 0) exactly ``watchdog_ms`` after the end of
   the last period in which a COMMAND arrived, and until then the last
   voltages are held (STALE) - robot time, read from the STATUS frames;
3. watchdog, measured: this script drives the robot itself, stops sending and
   measures the wall-clock time from its last COMMAND to the period in which
   the motors were zeroed (reported, not asserted: wall-clock timing).

With ``--onboard`` (a firmware built with an exported controller, README
"Onboard mode") the supervisor runs ``omnimpc run --onboard`` (REFERENCE
frames instead of COMMANDs) and check 3 drives the robot with REFERENCEs.

Prints one JSON object (arrivals, per-goal times, watchdog numbers) on stdout
and exits 1 on a failed check.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import signal
import subprocess
import sys
import termios
import time
import tty
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))

from omnimpc.link import codec  # noqa: E402
from omnimpc.link.codec import StatusFlag  # noqa: E402

OMNIMPC = str(ROOT / ".venv" / "bin" / "omnimpc")


class Robot:
    def __init__(self, cmd, log):
        self.log = log
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True,
                                     cwd=ROOT, start_new_session=True)
        ready, _, _ = select.select([self.proc.stdout], [], [], 120)
        if not ready:
            raise SystemExit("robot printed no pty path within 120 s")
        self.port = self.proc.stdout.readline().strip()
        if not self.port.startswith("/dev/"):
            raise SystemExit(f"robot's first line is not a device: {self.port!r}")

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)  # its own session: the robot and QEMU
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        self.proc.stdout.close()


def open_raw(port):
    fd = os.open(port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(fd, termios.TCSANOW)  # not TCSAFLUSH: keep what the robot sent already
    return fd


def read_frames(fd, seconds, dec):
    """(wall time, message) for every frame received within ``seconds``."""
    out, end = [], time.monotonic() + seconds
    while (now := time.monotonic()) < end:
        r, _, _ = select.select([fd], [], [], end - now)
        if r:
            try:
                data = os.read(fd, 4096)
            except BlockingIOError:
                continue
            t = time.monotonic()
            out += [(t, m) for m in dec.feed(data)]
    return out


ONBOARD = []  # ["--onboard"] with --onboard


def run_square(port, tmp):
    summary = tmp / "run.json"
    summary.unlink(missing_ok=True)
    p = subprocess.run([OMNIMPC, "run", *ONBOARD, "--port", port, "--trajectory", "square",
                        "--quiet",
                        "--link-loss", "20", "--summary", str(summary),
                        "--log", str(tmp / "run.csv")],
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=120)
    s = json.loads(summary.read_text()) if summary.exists() else {}
    return p.returncode, s, p.stderr


def kill_supervisor_check(port, tmp, period_ms, watchdog_ms):
    """Kill ``omnimpc run`` mid-square; read what the robot does after (robot time)."""
    log = tmp / "kill.csv"
    log.unlink(missing_ok=True)  # a previous run's log would end the wait at once
    sup = subprocess.Popen([OMNIMPC, "run", *ONBOARD, "--port", port, "--trajectory", "square",
                            "--quiet", "--link-loss", "20", "--log", str(log)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # 40 periods driven (the log is flushed per row)
        if log.exists() and log.read_text().count("\n") > 40:
            break
        time.sleep(0.05)
    sup.send_signal(signal.SIGKILL)
    sup.wait(10)
    fd = open_raw(port)
    try:
        msgs = [m for _, m in read_frames(fd, 1.5, codec.Decoder())]
    finally:
        os.close(fd)
    st = [m for m in msgs if isinstance(m, codec.Status)]
    fresh = [m for m in st if not m.flags & StatusFlag.STALE]
    wd = [m for m in st if m.flags & StatusFlag.WATCHDOG]
    ok = bool(fresh) and bool(wd)
    res = {"ok": False, "statuses": len(st), "fresh": len(fresh), "watchdog": len(wd)}
    if not fresh and wd:
        # The statuses sent between the kill and the reopen were lost (QEMU's pty drops
        # output while no one holds the port; a loaded machine reopens late).  The
        # supervisor's log names the STATUS its last logged command answered: that command
        # drove the period after it, and at most one more command can have followed.
        rows = [r for r in log.read_text().splitlines()[1:] if r.strip()]
        header = log.read_text().splitlines()[0].split(",")
        last_ms = round(float(rows[-1].split(",")[header.index("robot_t_s")]) * 1000.0)
        t_zero = wd[0].t_ms - period_ms
        res.update({"t_last_logged_status_ms": last_ms, "t_zero_ms": t_zero,
                    "source": "supervisor log (statuses before the reopen lost)"})
        res["ok"] = (t_zero - (last_ms + period_ms) in (watchdog_ms, watchdog_ms + period_ms)
                     and wd[0].u == (0.0, 0.0, 0.0) and not wd[0].flags & StatusFlag.ENABLED)
        return res
    if ok:
        t_last = fresh[-1].t_ms          # end of the last period with a COMMAND
        t_zero = wd[0].t_ms - period_ms  # start of the first zeroed period
        held = [m for m in st if t_last < m.t_ms < wd[0].t_ms]
        res = {"t_last_command_period_end_ms": t_last, "t_zero_ms": t_zero,
               "zero_after_last_period_ms": t_zero - t_last,
               "stop_after_last_command_ms": [t_zero - t_last, t_zero - t_last + period_ms],
               "held_periods": len(held)}
        res["ok"] = (t_zero - t_last == watchdog_ms and wd[0].u == (0.0, 0.0, 0.0)
                     and not wd[0].flags & StatusFlag.ENABLED
                     and all(m.flags & StatusFlag.STALE and m.flags & StatusFlag.ENABLED
                             for m in held)
                     and len(held) == watchdog_ms // period_ms)
    return res


def measured_watchdog(port):
    """Drive the robot from here, stop answering, time the cut on the wall clock."""
    fd = open_raw(port)
    dec, seq = codec.Decoder(), 0
    try:
        end = time.monotonic() + 3.0
        pong = None
        while pong is None and time.monotonic() < end:  # the handshake of docs/protocol.md
            os.write(fd, codec.encode_ping(seq, 4242))
            seq += 1
            pong = next((m for _, m in read_frames(fd, 0.1, dec)
                         if isinstance(m, codec.Pong) and m.token == 4242), None)
        if pong is None:
            return {"ok": False, "error": "no PONG"}
        last_cmd, n = None, 0
        end = time.monotonic() + 2.0
        while n < 20 and time.monotonic() < end:  # 20 periods driven, one COMMAND per STATUS
            for _t, m in read_frames(fd, 0.06, dec):
                if isinstance(m, codec.Status):
                    os.write(fd, codec.encode_reference(seq, [(0.0, 0.1, -0.5)]) if ONBOARD
                             else codec.encode_command(seq, (0.0, 1.0, -1.0), m.seq))
                    last_cmd, seq, n = time.monotonic(), seq + 1, n + 1
        for t, m in read_frames(fd, 1.0, dec):
            if isinstance(m, codec.Status) and m.flags & StatusFlag.WATCHDOG:
                # the STATUS ends the first zeroed period: zero from one period earlier
                zero = t - pong.period_ms * 1e-3
                os.write(fd, codec.encode_stop(seq, m.seq))
                return {"ok": True, "stop_after_last_command_ms": round((zero - last_cmd) * 1e3, 1),
                        "status_after_last_command_ms": round((t - last_cmd) * 1e3, 1)}
        return {"ok": False, "error": "no WATCHDOG status"}
    finally:
        os.close(fd)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--name", default="robot")
    ap.add_argument("--out", default=None, help="JSON result file")
    ap.add_argument("--no-kill", action="store_true", help="square only")
    ap.add_argument("--onboard", action="store_true",
                    help="the robot runs the controller: omnimpc run --onboard")
    ap.add_argument("cmd", nargs=argparse.REMAINDER)
    args = ap.parse_args()
    cmd = args.cmd[1:] if args.cmd[:1] == ["--"] else args.cmd
    if args.onboard:
        ONBOARD.append("--onboard")
    tmp = ROOT / "build" / "firmware" / f"e2e-{args.name}"
    tmp.mkdir(parents=True, exist_ok=True)
    with open(tmp / "robot.err", "w") as log:
        robot = Robot(cmd, log)
        try:
            code, s, err = run_square(robot.port, tmp)
            arrivals = s.get("arrivals", [])
            starts = [0.0, *arrivals[:-1]]
            res = {"name": args.name, "port": robot.port, "exit": code, "arrivals": arrivals,
                   "goal_times": [round(b - a, 2) for a, b in zip(starts, arrivals, strict=True)],
                   "timeouts": s.get("timeouts"), "deadline_misses": s.get("deadline_misses"),
                   "robot_stale": s.get("robot_stale"), "link": s.get("link")}
            ok = code == 0 and len(arrivals) == 4
            if not ok:
                res["stderr"] = err[-2000:]
            if not args.no_kill:
                robot_desc = s.get("robot", {})
                res["watchdog_kill"] = kill_supervisor_check(
                    robot.port, tmp, robot_desc.get("period_ms", 50),
                    robot_desc.get("watchdog_ms", 150))
                res["watchdog_measured"] = measured_watchdog(robot.port)
                ok = ok and res["watchdog_kill"]["ok"] and res["watchdog_measured"]["ok"]
        finally:
            robot.stop()
    res["ok"] = ok
    text = json.dumps(res, indent=1)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
