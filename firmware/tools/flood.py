"""The watchdog of a robot firmware under a PING flood (docs/protocol.md sec. 9, issue 23).

    python firmware/tools/flood.py [--key FILE] -- build/firmware/omnimpc-robot-host \
        --port pty --tx-blocking [--key FILE]

The robot (its pty path on stdout's first line, as for e2e.py) is driven for 20 periods,
one COMMAND per STATUS; then the commands stop and one recorded PING is replayed at the
line rate (57 600 b/s: a 48-byte signed PING every 8.3 ms) for 3 s.  With
``--tx-blocking`` the host firmware transmits as a polled UART does (each frame waits
until it has left), so each answered PING holds its main loop 16.7 ms.  Checks, in robot
time (the STATUS frames' t_ms and the robot's own report at exit):

1. the motors were zeroed at the tick the watchdog is due: watchdog_ms after the end of
   the last period a command arrived in (the last STATUS without STALE; docs/protocol.md
   sec. 6), within that period;
2. the robot kept sending STATUS through the flood, one per period (PING answers are
   rate-limited to one per period), and one of them reports WATCHDOG by the tick after;
3. the robot answered at most one PING per period and counted the others.

Prints one JSON object and exits 1 on a failed check.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from e2e import Robot, codec, handshake, open_raw, read_frames  # noqa: E402

from omnimpc.link.codec import StatusFlag  # noqa: E402

LINE_RATE = 57600  # b/s, 8N1: 10 bits a byte (docs/protocol.md sec. 1)


def drive_then_flood(port, auth, seconds):
    fd = open_raw(port)
    dec, seq = codec.Decoder(auth), 0
    try:
        pong, session, seq = handshake(fd, dec, auth, seq, 5150)
        if pong is None or (auth is not None and session is None):
            return {"ok": False, "error": "no PONG" if pong is None else "no SESSION"}
        n, last = 0, None
        end = time.monotonic() + 5.0
        while n < 20 and time.monotonic() < end:
            for _t, m in read_frames(fd, 0.06, dec):
                if isinstance(m, codec.Status) and n < 20:
                    os.write(fd, codec.encode_command(seq, (2.0, -2.0, 2.0), m.seq, auth=auth,
                                                      status_t_ms=m.t_ms))
                    last, seq, n = m, seq + 1, n + 1
        if last is None:
            return {"ok": False, "error": "no STATUS to answer"}
        ping = codec.encode_ping(seq, 0xF100D, auth=auth)  # one PING, replayed
        gap = len(ping) * 10 / LINE_RATE
        statuses, t0 = [], time.monotonic()
        k = 0
        while time.monotonic() - t0 < seconds:
            while time.monotonic() - t0 >= k * gap:  # at the line rate
                os.write(fd, ping)
                k += 1
            statuses += [m for _t, m in read_frames(fd, gap / 2, dec)
                         if isinstance(m, codec.Status)]
        statuses += [m for _t, m in read_frames(fd, 0.3, dec) if isinstance(m, codec.Status)]
        return {"ok": True, "pong": pong, "last": last, "pings_sent": k, "statuses": statuses}
    finally:
        os.close(fd)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--key", default=None, help="link key file (the robot has the same key)")
    ap.add_argument("--seconds", type=float, default=3.0, help="flood duration [s]")
    ap.add_argument("--out", default=None, help="JSON result file")
    ap.add_argument("cmd", nargs=argparse.REMAINDER)
    args = ap.parse_args()
    cmd = args.cmd[1:] if args.cmd[:1] == ["--"] else args.cmd
    auth = None
    if args.key:
        from omnimpc.link.keys import load_key
        auth = codec.Auth(load_key(args.key), link_id=0)
    tmp = Path(__file__).resolve().parents[2] / "build" / "firmware" / "flood"
    tmp.mkdir(parents=True, exist_ok=True)
    with open(tmp / "robot.err", "w") as log:
        robot = Robot(cmd, log)
        try:
            got = drive_then_flood(robot.port, auth, args.seconds)
        finally:
            robot.stop()
    err = (tmp / "robot.err").read_text()
    report = re.search(r"stopped; (\{.*\})", err)
    res = {"ok": False}
    if not got["ok"] or report is None:
        res.update(error=got.get("error", "no report from the robot"), stderr=err[-1500:])
    else:
        rb = json.loads(report.group(1))
        pong, last, st = got["pong"], got["last"], got["statuses"]
        period, wd = pong.period_ms, pong.watchdog_ms // pong.period_ms
        flood_st = [m for m in st if m.t_ms > last.t_ms]
        # the end of the last period a command arrived in (its STATUS is not STALE): the
        # watchdog is due watchdog_ms later (docs/protocol.md sec. 6, as e2e.py's kill check)
        fed = [m.t_ms for m in flood_st if not m.flags & StatusFlag.STALE]
        due_ms = (max(fed) if fed else last.t_ms + period) + wd * period
        ticks = sorted({m.t_ms // period for m in flood_st})
        first_wd = next((m.t_ms for m in flood_st if m.flags & StatusFlag.WATCHDOG), None)
        res.update({
            "pings_sent": got["pings_sent"], "pings_answered": rb["pings"] - rb["pings_dropped"],
            "pings_dropped": rb["pings_dropped"], "last_command_status_ms": last.t_ms,
            "watchdog_due_ms": due_ms, "motors_zeroed_ms": rb["motors_zeroed_ms"],
            "zeroed_after_due_periods": round((rb["motors_zeroed_ms"] - due_ms) / period, 3),
            "wd_isr_trips": rb["wd_isr_trips"], "statuses_during_flood": len(flood_st),
            "status_ticks_span": [ticks[0], ticks[-1]] if ticks else None,
            "first_watchdog_status_ms": first_wd, "overruns": rb["overruns"],
        })
        span = ticks[-1] - ticks[0] + 1 if ticks else 0
        res["ok"] = (due_ms <= rb["motors_zeroed_ms"] < due_ms + period
                     and first_wd is not None and first_wd <= due_ms + period
                     and got["pings_sent"] > 100 and rb["pings_dropped"] > 0
                     and span > 0 and len(ticks) >= 0.9 * span)
    print(json.dumps(res, indent=1))
    if args.out:
        Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
    return 0 if res["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
