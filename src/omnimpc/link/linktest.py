"""Bring-up test of a link: PING/PONG round trips, lost replies, both sides' error counters."""

from __future__ import annotations

import time

import numpy as np

from . import codec
from .session import LinkSession

__all__ = ["link_test"]


def link_test(session: LinkSession, count: int = 50, interval: float = 0.1,
              timeout: float = 0.5, connect_timeout: float = 3.0, sleep=time.sleep) -> dict:
    """Send ``count`` PINGs ``interval`` [s] apart; each waits up to ``timeout`` [s] for its PONG.

    A robot answers at most one PING per period (docs/protocol.md sec. 6), so an
    ``interval`` shorter than its period loses replies; the first PING goes one period
    after the handshake's.

    Returns a dict: the robot's description (first PONG), round-trip times
    [s] (min, median, p95, max), replies lost, the PC decoder's counters over
    the test and the robot decoder's counters (differences between the first
    and the last PONG, mod 2^16); with a key also ``robot_rejects``, the reject
    counters of the robot's last SESSION (since its start: bad signature, stale,
    unsigned), else None.
    """
    clock = session.clock
    session.transport.discard_input()
    first, _ = session.handshake(connect_timeout)
    sleep(first.period_ms / 1000.0)  # the handshake's PING was this period's
    session.clear_counters()
    rtts, lost, last = [], 0, first
    keyed, rejects = session.auth is not None, None
    # with a key every PONG is followed by a SESSION: wait for that one (its counters)
    answer = codec.Session if keyed else codec.Pong
    base = (int(clock() * 1e6) & 0xFFFF) << 16
    for i in range(count):
        token = (base + i) & 0xFFFFFFFF
        start = clock()
        session.send_ping(token)
        msgs = session.receive_until(
            start + timeout, lambda m, tok=token: isinstance(m, answer) and m.token == tok)
        reply = [(t, m) for t, m in msgs if isinstance(m, codec.Pong) and m.token == token]
        rejects = next((m for _, m in reversed(msgs) if isinstance(m, codec.Session)), rejects)
        if reply:
            rtts.append(reply[0][0] - start)
            last = reply[0][1]
        else:
            lost += 1
        rest = start + interval - clock()
        if rest > 0 and i + 1 < count:
            sleep(rest)
    r = np.asarray(rtts, dtype=float)

    def diff(name):
        return (getattr(last, name) - getattr(first, name)) & 0xFFFF

    return {
        "robot": {"version": first.version, "period_ms": first.period_ms,
                  "watchdog_ms": first.watchdog_ms, "counts_per_rev": first.counts_per_rev},
        "port": getattr(session.transport, "port", None),
        "pings": count, "answered": len(rtts), "lost": lost,
        "rtt_s": ({"min": float(r.min()), "median": float(np.median(r)),
                   "p95": float(np.percentile(r, 95)), "max": float(r.max())}
                  if r.size else None),
        "pc_decoder": session.decoder.counters(),
        "robot_decoder": {"frames": diff("rx_frames"), "crc_errors": diff("rx_crc_errors"),
                          "framing_errors": diff("rx_framing_errors"),
                          "seq_lost": diff("rx_lost")},
        "robot_rejects": None if rejects is None else {
            "bad_signature": rejects.rx_bad_signature, "stale": rejects.rx_stale,
            "unsigned": rejects.rx_unsigned},
    }
