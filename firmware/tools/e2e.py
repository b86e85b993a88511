"""End-to-end check of a robot firmware behind a pty: the square, then the watchdog.

    python firmware/tools/e2e.py --name host -- build/firmware/omnimpc-robot-host --port pty
    python firmware/tools/e2e.py --name mps2-an386 -- make -s firmware-qemu-run BOARD=mps2-an386

The supervisor runs with ``--link-loss 20 --not-applied 20``: an emulated board's clock
can burst ticks on a loaded machine (QEMU), so a few commands arrive more than three
STATUS frames late and are rightly not applied; the checks below judge the square.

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

With ``--key FILE`` (the robot started with the same key, docs/protocol.md
sec. 8) the supervisor and this script sign, and, after those checks:

4. an unsigned ``omnimpc run`` gets no PONG (exit status not 0);
5. unsigned ENABLE commands, one per STATUS, and then a replay of the signed
   commands of check 3, move nothing: every STATUS meanwhile has WATCHDOG,
   u = 0, ENABLED clear, and the robot's SESSION counters (read by a signed
   handshake before and after) grew by at least the frames sent: rx_unsigned
   by the unsigned ones, rx_stale + rx_late by the replayed ones (a verified PING
   starts a PC session, so a replay after one is rejected by its age: rx_late);
6. every frame the robot sent was signed and verified under this key (the
   Python decoder, omnimpc.link.codec, with the key).

Prints one JSON object (arrivals, per-goal times, watchdog numbers) on stdout
and exits 1 on a failed check.

Every check is judged in robot time (the STATUS frames' t_ms, sequence
numbers, periods counted), never on a wall-clock window: a wait on the wall
clock (``HANG``) is a hang guard that returns as soon as what it waits for has
come, so a loaded machine (``make test-stress``) only makes it slower.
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
HANG = 30.0  # s: the longest wait for anything the robot should send (a hang guard)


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


def read_frames(fd, seconds, dec, until=None):
    """(wall time, message) for every frame received within ``seconds``, or up to the first
    batch in which ``until(message)`` holds for one (then ``seconds`` is a hang guard)."""
    out, end = [], time.monotonic() + seconds
    while (now := time.monotonic()) < end:
        r, _, _ = select.select([fd], [], [], end - now)
        if r:
            try:
                data = os.read(fd, 4096)
            except BlockingIOError:
                continue
            t = time.monotonic()
            got = [(t, m) for m in dec.feed(data)]
            out += got
            if until is not None and any(until(m) for _, m in got):
                break
    return out


def nth_status(n):
    """A predicate for read_frames: true at the ``n``-th STATUS it is shown."""
    seen = []

    def enough(m):
        if isinstance(m, codec.Status):
            seen.append(m)
        return len(seen) >= n
    return enough


def statuses_until_watchdog(fd, dec, period_ms, after=3):
    """Frames up to ``after`` periods past the first STATUS with WATCHDOG (robot time: the
    periods the robot counts; HANG is only a hang guard)."""
    seen = []

    def enough(m):
        if isinstance(m, codec.Status) and m.flags & StatusFlag.WATCHDOG and not seen:
            seen.append(m.t_ms)
        return bool(seen) and isinstance(m, codec.Status) and \
            m.t_ms >= seen[0] + after * period_ms
    return read_frames(fd, HANG, dec, until=enough)


ONBOARD = []  # ["--onboard"] with --onboard


def key_args(key):
    return ["--key", str(key)] if key else ["--insecure"]


def run_square(port, tmp, key=None):
    summary = tmp / "run.json"
    summary.unlink(missing_ok=True)
    p = subprocess.run([OMNIMPC, "run", *ONBOARD, "--port", port, "--trajectory", "square",
                        "--quiet", "--connect-timeout", str(HANG),
                        "--link-loss", "20", "--not-applied", "20", "--summary", str(summary),
                        "--log", str(tmp / "run.csv"), *key_args(key)],
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=120)
    s = json.loads(summary.read_text()) if summary.exists() else {}
    return p.returncode, s, p.stderr


def kill_supervisor_check(port, tmp, period_ms, watchdog_ms, key=None):
    """Kill ``omnimpc run`` mid-square; read what the robot does after (robot time)."""
    log = tmp / "kill.csv"
    log.unlink(missing_ok=True)  # a previous run's log would end the wait at once
    err_path = tmp / "kill.err"
    with open(err_path, "w") as err:
        sup = subprocess.Popen([OMNIMPC, "run", *ONBOARD, "--port", port, "--trajectory", "square",
                                "--quiet", "--link-loss", "20", "--not-applied", "20",
                                "--connect-timeout", str(HANG),
                                "--log", str(log),
                                *key_args(key)], stdout=subprocess.DEVNULL, stderr=err)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # 40 periods driven (the log is flushed per row)
            if log.exists() and log.read_text().count("\n") > 40:
                break
            if sup.poll() is not None:  # it ended by itself: no kill to check
                break
            time.sleep(0.05)
        exited = sup.poll()
        sup.send_signal(signal.SIGKILL)
        sup.wait(10)
    if exited is not None:
        return {"ok": False, "error": f"the supervisor exited ({exited}) before it was killed",
                "stderr": err_path.read_text()[-1000:]}
    fd = open_raw(port)
    try:
        msgs = [m for _, m in statuses_until_watchdog(fd, codec.Decoder(), period_ms)]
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
        # QEMU's pty drops what the robot sends while no one holds the port (between the
        # kill and the reopen, longer on a loaded machine): judge on the statuses that came,
        # by their robot time - the first zeroed period is wd[0]'s if the period before it
        # was seen (held or driven), and every held one seen kept the voltages
        seen = {m.t_ms for m in st}
        # ... and the last fresh one is the last only if the status after it came too
        res["first_zero_is_seen"] = (wd[0].t_ms - period_ms in seen
                                     and t_last + period_ms in seen)
        res["ok"] = (t_zero - t_last == watchdog_ms and wd[0].u == (0.0, 0.0, 0.0)
                     and not wd[0].flags & StatusFlag.ENABLED and res["first_zero_is_seen"]
                     and all(m.flags & StatusFlag.STALE and m.flags & StatusFlag.ENABLED
                             for m in held)
                     and len(held) <= watchdog_ms // period_ms)
    return res


def handshake(fd, dec, auth, seq, token):
    """PING (signed with ``auth``) until the PONG, and with a key its SESSION, of ``token``
    come (docs/protocol.md sec. 6 and 8): (pong, session or None, next seq)."""
    end = time.monotonic() + HANG  # a hang guard: the PONG ends the wait
    pong = session = None
    while time.monotonic() < end and (pong is None or (auth is not None and session is None)):
        if auth is not None:
            dec.expect_session(token)
        os.write(fd, codec.encode_ping(seq, token, auth=auth))
        seq += 1
        for _t, m in read_frames(fd, 0.1, dec):
            if isinstance(m, codec.Pong) and m.token == token:
                pong = m
            elif isinstance(m, codec.Session) and m.token == token:
                session = m
    return pong, session, seq


def measured_watchdog(port, auth=None, record=None):
    """Drive the robot from here, stop answering, time the cut on the wall clock.
    ``record``: a list that gets the COMMAND frames sent (for the replay check)."""
    fd = open_raw(port)
    dec, seq = codec.Decoder(auth), 0
    try:
        pong, _session, seq = handshake(fd, dec, auth, seq, 4242)
        if pong is None or (auth is not None and _session is None):
            return {"ok": False, "error": "no PONG" if pong is None else "no SESSION"}
        last_cmd, n = None, 0
        end = time.monotonic() + HANG
        while n < 20 and time.monotonic() < end:  # 20 periods driven, one COMMAND per STATUS
            for _t, m in read_frames(fd, 0.06, dec):
                if isinstance(m, codec.Status):
                    frame = (codec.encode_reference(seq, [(0.0, 0.1, -0.5)], auth=auth,
                                                    status_seq=m.seq, status_t_ms=m.t_ms)
                             if ONBOARD else
                             codec.encode_command(seq, (0.0, 1.0, -1.0), m.seq, auth=auth,
                                                  status_t_ms=m.t_ms))
                    os.write(fd, frame)
                    if record is not None:
                        record.append(frame)
                    last_cmd, seq, n = time.monotonic(), seq + 1, n + 1
        if n < 20:
            return {"ok": False, "error": f"only {n} STATUS frames to answer in {HANG:g} s"}
        for t, m in statuses_until_watchdog(fd, dec, pong.period_ms, after=0):
            if isinstance(m, codec.Status) and m.flags & StatusFlag.WATCHDOG:
                # the STATUS ends the first zeroed period: zero from one period earlier
                zero = t - pong.period_ms * 1e-3
                os.write(fd, codec.encode_stop(seq, m.seq, auth=auth))
                return {"ok": True, "stop_after_last_command_ms": round((zero - last_cmd) * 1e3, 1),
                        "status_after_last_command_ms": round((t - last_cmd) * 1e3, 1)}
        return {"ok": False, "error": "no WATCHDOG status"}
    finally:
        os.close(fd)


def attack_checks(port, key, recorded):
    """Checks 4 to 6 (module docstring): no unsigned supervisor, no unsigned or replayed
    COMMAND moves the keyed robot, and the robot counts them in SESSION."""
    from omnimpc.link.keys import load_key

    res = {"ok": False}
    p = subprocess.run([OMNIMPC, "run", "--port", port, "--trajectory", "square", "--quiet",
                        "--link-loss", "20", "--insecure"], stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True, timeout=120)
    res["unsigned_run_exit"] = p.returncode
    res["unsigned_run_error"] = p.stderr.strip().splitlines()[-1:] if p.stderr else []
    auth = codec.Auth(load_key(key), link_id=0)
    fd = open_raw(port)
    try:
        dec, seq = codec.Decoder(auth), 1000
        _p, before, seq = handshake(fd, dec, auth, seq, 7001)
        if before is None:
            res["error"] = "no SESSION before the attacks"
            return res
        # the attacker's view: no key, signed frames delivered unverified
        spy, statuses, sent_unsigned, sent_replayed = codec.Decoder(), [], 0, 0
        end = time.monotonic() + HANG  # one frame per STATUS: robot time; HANG a guard
        while (sent_unsigned < 20 or sent_replayed < len(recorded)) and time.monotonic() < end:
            for _t, m in read_frames(fd, 0.06, spy):
                if not isinstance(m, codec.Status):
                    continue
                statuses.append(m)
                if sent_unsigned < 20:
                    os.write(fd, codec.encode_command(seq, (3.0, -3.0, 3.0), m.seq,
                                                      status_t_ms=m.t_ms))
                    seq, sent_unsigned = seq + 1, sent_unsigned + 1
                elif sent_replayed < len(recorded):
                    os.write(fd, recorded[sent_replayed])
                    sent_replayed += 1
        # and the robot's next 4 periods, in which the last frames sent were handled
        last_ms = statuses[-1].t_ms if statuses else 0
        statuses += [m for _t, m in read_frames(
            fd, HANG, spy, until=lambda m: isinstance(m, codec.Status)
            and m.t_ms >= last_ms + 4 * 50) if isinstance(m, codec.Status)]
        dec = codec.Decoder(auth)  # the spy read the bytes: start a clean decoder
        _p, after, seq = handshake(fd, dec, auth, seq, 7002)
        if after is None:
            res["error"] = "no SESSION after the attacks"
            return res
        # check 6: what the robot sends verifies under the key (the supervisor's decoder)
        # the next 3 STATUS frames, and what came with them
        verified = [m for _t, m in read_frames(fd, HANG, dec, until=nth_status(3))]
    finally:
        os.close(fd)
    moved = [m for m in statuses if not m.flags & StatusFlag.WATCHDOG
             or m.flags & StatusFlag.ENABLED or m.u != (0.0, 0.0, 0.0)]
    d_unsigned = (after.rx_unsigned - before.rx_unsigned) & 0xFFFF
    d_late = (after.rx_late - before.rx_late) & 0xFFFF
    d_stale = (after.rx_stale - before.rx_stale) & 0xFFFF
    res.update({"unsigned_sent": sent_unsigned, "replayed_sent": sent_replayed,
                "statuses_during": len(statuses), "statuses_moving": len(moved),
                "rx_unsigned_delta": d_unsigned, "rx_stale_delta": d_stale,
                "rx_late_delta": d_late,
                "rx_bad_signature": after.rx_bad_signature,
                "nonce_unchanged": before.nonce == after.nonce,
                "verified_frames_after": len(verified),
                "all_verified": all(m.sig is not None and m.sig.verified for m in verified)})
    res["ok"] = (p.returncode != 0 and "signs its frames (it has a key)" in p.stderr
                 and sent_unsigned == 20 and sent_replayed == len(recorded) > 0
                 and len(statuses) >= 20 and not moved and d_unsigned >= sent_unsigned
                 and d_stale + d_late >= sent_replayed and before.nonce == after.nonce
                 and len(verified) > 0 and res["all_verified"])
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--name", default="robot")
    ap.add_argument("--out", default=None, help="JSON result file")
    ap.add_argument("--no-kill", action="store_true", help="square only")
    ap.add_argument("--onboard", action="store_true",
                    help="the robot runs the controller: omnimpc run --onboard")
    ap.add_argument("--key", default=None, help="link key file (the robot has the same key)")
    ap.add_argument("cmd", nargs=argparse.REMAINDER)
    args = ap.parse_args()
    cmd = args.cmd[1:] if args.cmd[:1] == ["--"] else args.cmd
    if args.onboard:
        # the onboard images export MPC-COMP (firmware/firmware.mk): the summary names it
        ONBOARD.extend(["--onboard", "--controller", "MPC-COMP"])
    tmp = ROOT / "build" / "firmware" / f"e2e-{args.name}"
    tmp.mkdir(parents=True, exist_ok=True)
    with open(tmp / "robot.err", "w") as log:
        robot = Robot(cmd, log)
        try:
            code, s, err = run_square(robot.port, tmp, args.key)
            arrivals = s.get("arrivals", [])
            starts = [0.0, *arrivals[:-1]][:len(arrivals)]
            res = {"name": args.name, "port": robot.port, "exit": code, "arrivals": arrivals,
                   "goal_times": [round(b - a, 2) for a, b in zip(starts, arrivals, strict=True)],
                   "timeouts": s.get("timeouts"), "deadline_misses": s.get("deadline_misses"),
                   "robot_stale": s.get("robot_stale"), "link": s.get("link")}
            ok = code == 0 and len(arrivals) == 4
            if not ok:
                res["stderr"] = err[-2000:]
            if not args.no_kill:
                robot_desc = s.get("robot", {})
                for attempt in range(1, 4):  # again only when QEMU lost a deciding status
                    res["watchdog_kill"] = kill_supervisor_check(
                        robot.port, tmp, robot_desc.get("period_ms", 50),
                        robot_desc.get("watchdog_ms", 150), args.key)
                    res["watchdog_kill"]["attempts"] = attempt
                    if res["watchdog_kill"].get("first_zero_is_seen", True):
                        break
                recorded = []
                auth = None
                if args.key:
                    from omnimpc.link.keys import load_key
                    auth = codec.Auth(load_key(args.key), link_id=0)
                res["watchdog_measured"] = measured_watchdog(robot.port, auth, recorded)
                ok = ok and res["watchdog_kill"]["ok"] and res["watchdog_measured"]["ok"]
                if args.key:
                    res["attacks"] = attack_checks(robot.port, args.key, recorded)
                    ok = ok and res["attacks"]["ok"]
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
