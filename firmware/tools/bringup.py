"""Bring-up checks of a robot's firmware, one part at a time (README.md, "Bring-up").

    .venv/bin/python firmware/tools/bringup.py encoders --port /dev/ttyUSB0 [--seconds 10]
    .venv/bin/python firmware/tools/bringup.py motor --port /dev/ttyUSB0 --wheel 1 --volts 2 \
        [--seconds 1]

``encoders``: motors off; prints each wheel's cumulative count and its mean
speed over the period (docs/protocol.md sec. 4: omega = dcounts 2 pi /
counts_per_rev / dt) once a second.  Turn a wheel one revolution forward by
hand: its count must grow by counts_per_rev (PONG) and the others stay.

``motor``: robot on blocks, wheels free.  Drives one wheel at a constant
voltage for a while with a COMMAND every period, then motors off, and
reports that wheel's mean speed next to the free-running speed of Table I's
motor, u / (K_v l) (eq. 11 at di/dt = 0 and no load: the back-emf balances
u), and the other wheels' speeds (which must be ~0).  A negative speed means
the motor or encoder wiring is reversed.

The link-level check is ``omnimpc link-test --port DEVICE``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
VENV_PY = ROOT / ".venv" / "bin" / "python"
try:  # omnimpc with its C core: the project's venv (make all), not the source tree alone
    import omnimpc._core  # noqa: F401
except ImportError:
    if VENV_PY.exists() and Path(sys.prefix).resolve() != VENV_PY.parents[1].resolve():
        os.execv(str(VENV_PY), [str(VENV_PY), __file__, *sys.argv[1:]])
    sys.exit(f"bringup.py: omnimpc is not installed for {sys.executable}: run `make all` "
             f"in {ROOT}, then {VENV_PY} {__file__} ...")

from omnimpc import TABLE_I  # noqa: E402
from omnimpc.link import codec  # noqa: E402
from omnimpc.link.transport import SerialTransport  # noqa: E402


def frames(link, dec, seconds):
    end = time.monotonic() + seconds
    while (now := time.monotonic()) < end:
        yield from dec.feed(link.read(end - now))


def handshake(link, dec):
    for i in range(30):
        link.write(codec.encode_ping(i, 0xB0 + i))
        for m in frames(link, dec, 0.1):
            if isinstance(m, codec.Pong) and m.token == 0xB0 + i:
                return m, i + 1
    raise SystemExit("no PONG: check the link first with omnimpc link-test")


def speeds(prev, cur, cpr):
    dt = ((cur.t_ms - prev.t_ms) & 0xFFFFFFFF) / 1000.0
    d = [((c - p + 2**31) % 2**32) - 2**31 for c, p in zip(cur.counts, prev.counts, strict=True)]
    return [x * 2.0 * math.pi / cpr / dt for x in d]


def encoders(link, seconds):
    dec = codec.Decoder()
    pong, seq = handshake(link, dec)
    print(f"counts per revolution {pong.counts_per_rev}; turn the wheels by hand")
    prev, last_print, first = None, 0.0, None
    for m in frames(link, dec, seconds):
        if not isinstance(m, codec.Status):
            continue
        first = first or m
        if prev is not None and time.monotonic() - last_print >= 1.0:
            w = speeds(prev, m, pong.counts_per_rev)
            rev = [(c - f) / pong.counts_per_rev for c, f in zip(m.counts, first.counts,
                                                                 strict=True)]
            print(f"t {m.t_ms / 1000:8.2f} s  counts {m.counts}  revolutions "
                  + " ".join(f"{r:+.3f}" for r in rev)
                  + "  speed " + " ".join(f"{x:+7.2f}" for x in w) + " rad/s")
            last_print = time.monotonic()
        prev = m
    return 0


def motor(link, wheel, volts, seconds):
    dec = codec.Decoder()
    pong, seq = handshake(link, dec)
    u = [0.0, 0.0, 0.0]
    u[wheel - 1] = volts
    start = end = None
    t_end = time.monotonic() + seconds + 1.0
    for m in frames(link, dec, seconds + 2.0):
        if not isinstance(m, codec.Status):
            continue
        if time.monotonic() < t_end:
            link.write(codec.encode_command(seq, u, m.seq))
            seq += 1
            if start is None and time.monotonic() > t_end - seconds:  # 1 s to spin up
                start = m
            end = m
        else:
            break
    for _ in range(3):  # motors off, as the supervisor stops (docs/protocol.md sec. 6)
        link.write(codec.encode_stop(seq, 0))
        seq += 1
        time.sleep(TABLE_I.T_s)
    if start is None or end is None or end.t_ms == start.t_ms:
        print("no STATUS frames while driving")
        return 1
    w = speeds(start, end, pong.counts_per_rev)
    free = volts / (TABLE_I.K_v * TABLE_I.l)
    print(f"wheel {wheel} at {volts:+.2f} V: mean speed {w[wheel - 1]:+.2f} rad/s "
          f"(free-running motor of Table I: {free:+.2f} rad/s); other wheels "
          + " ".join(f"{x:+.2f}" for i, x in enumerate(w) if i != wheel - 1) + " rad/s")
    if w[wheel - 1] * volts <= 0:
        print("the wheel turned backwards or not at all: check the motor, direction pin and "
              "encoder wiring")
        return 1
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("encoders")
    e.add_argument("--port", required=True)
    e.add_argument("--seconds", type=float, default=10.0)
    mo = sub.add_parser("motor")
    mo.add_argument("--port", required=True)
    mo.add_argument("--wheel", type=int, choices=[1, 2, 3], required=True)
    mo.add_argument("--volts", type=float, default=2.0)
    mo.add_argument("--seconds", type=float, default=1.0)
    args = ap.parse_args()
    link = SerialTransport(args.port)
    try:
        if args.cmd == "encoders":
            return encoders(link, args.seconds)
        return motor(link, args.wheel, args.volts, args.seconds)
    finally:
        link.close()


if __name__ == "__main__":
    sys.exit(main())
