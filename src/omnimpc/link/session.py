"""The PC's end of the link: numbered frames out, decoded and time-stamped frames in.

Used by the supervisor and by ``link-test``.  Every received message comes
with the ``clock()`` time [s] of the read that completed it.
"""

from __future__ import annotations

import os
import time

from . import codec
from .transport import LinkError

__all__ = ["LinkSession", "HandshakeError"]


class HandshakeError(LinkError):
    """The robot did not answer, or answered with an incompatible description."""


class LinkSession:
    """Send COMMAND/PING frames and receive the robot's frames over ``transport``.

    ``key``: the link key (32 bytes): every frame sent is signed, only the robot's
    signed, fresh frames are received, and :meth:`handshake` takes the robot's
    session nonce from its SESSION reply (docs/protocol.md section 8).
    """

    def __init__(self, transport, clock=time.monotonic, key: bytes | None = None) -> None:
        self.transport = transport
        self.clock = clock
        # signing time: the wall clock at start, then the monotonic clock, so a jump of
        # the wall clock during a run changes nothing on the wire (clock_jump() says it)
        self._wall0, self._mono0 = time.time(), time.monotonic()
        self.auth = codec.Auth(key, link_id=0, clock=self.sign_clock) \
            if key is not None else None
        self.decoder = codec.Decoder(self.auth)
        self.seq = codec.SeqCounter()
        self.tx_frames = 0

    def sign_clock(self) -> float:
        """Seconds since 1970 for the signing timestamps: monotonic from the start."""
        return self._wall0 + (time.monotonic() - self._mono0)

    def clock_jump(self) -> float:
        """How far the wall clock has moved from :meth:`sign_clock` [s] (0 if it has not
        been set since the start; a jump is reported, never used)."""
        return time.time() - self.sign_clock()

    # -- sending -------------------------------------------------------
    def send(self, frame: bytes) -> None:
        self.transport.write(frame)
        self.tx_frames += 1

    def send_command(self, u, status_seq: int, status_t_ms: int, enable: bool = True) -> int:
        """COMMAND with voltages ``u`` [V] (checked finite) answering the STATUS of seq
        ``status_seq`` and time stamp ``status_t_ms``; returns its seq."""
        seq = self.seq.next()
        self.send(codec.encode_command(seq, u, status_seq, enable, auth=self.auth,
                                       status_t_ms=status_t_ms))
        return seq

    def send_reference(self, xbar, status_seq: int, status_t_ms: int,
                       enable: bool = True) -> int:
        """REFERENCE with the rows ``xbar`` [m/s, m/s, rad/s] (onboard mode) computed from the
        STATUS of seq ``status_seq`` and time stamp ``status_t_ms``; returns its seq."""
        seq = self.seq.next()
        self.send(codec.encode_reference(seq, xbar, enable, auth=self.auth,
                                         status_seq=status_seq, status_t_ms=status_t_ms))
        return seq

    def send_stop(self, status_seq: int = 0, status_t_ms: int = 0) -> int:
        """COMMAND with the motors off (obeyed whatever STATUS it names); returns its seq."""
        seq = self.seq.next()
        self.send(codec.encode_stop(seq, status_seq, auth=self.auth, status_t_ms=status_t_ms))
        return seq

    def send_ping(self, token: int) -> int:
        seq = self.seq.next()
        self.send(codec.encode_ping(seq, token, auth=self.auth))
        return seq

    # -- receiving -----------------------------------------------------
    def receive(self, timeout: float) -> list[tuple[float, object]]:
        """Messages completed by the bytes that arrive within ``timeout`` [s]."""
        data = self.transport.read(timeout)
        if not data:
            return []
        now = self.clock()
        return [(now, m) for m in self.decoder.feed(data)]

    def receive_until(self, deadline: float, done) -> list[tuple[float, object]]:
        """Receive until ``done(message)`` is true for one of them or ``deadline`` [s] passes."""
        got: list[tuple[float, object]] = []
        while True:
            batch = self.receive(max(0.0, deadline - self.clock()))
            got += batch
            if any(done(m) for _, m in batch) or self.clock() >= deadline:
                return got

    def counters(self) -> dict:
        """The decoder's counters plus ``tx_frames``."""
        out = self.decoder.counters()
        out["tx_frames"] = self.tx_frames
        return out

    def clear_counters(self) -> None:
        self.decoder.clear_counters()

    # -- bring-up ------------------------------------------------------
    def handshake(self, timeout: float = 3.0, interval: float = 0.1):
        """PING until a PONG answers (every ``interval`` [s], for up to ``timeout`` [s]).

        Returns ``(pong, other)``: the PONG and the other messages received
        meanwhile.  With a key, the SESSION with the same token must come too,
        and its nonce starts the session.  Raises :class:`HandshakeError` if
        nothing answers or the robot speaks another protocol version.
        """
        end = self.clock() + timeout
        other: list[tuple[float, object]] = []
        pong = session = None

        def answered(m) -> bool:
            return isinstance(m, codec.Session if self.auth is not None and pong is not None
                              else codec.Pong)

        # One token for the whole handshake, PINGed again every interval: a robot that
        # answers late (a board still booting, QEMU's pty connecting) answers a PING of
        # this handshake, whichever, and its PONG (and SESSION) still match.
        token = int.from_bytes(os.urandom(4), "little")  # the OS's CSPRNG, not the clock
        if self.auth is not None:  # its SESSION reply sets the nonce (codec.Decoder)
            self.decoder.expect_session(token)
        while self.clock() < end:
            if pong is None:
                self.send_ping(token)
            for t, m in self.receive_until(min(end, self.clock() + interval), answered):
                if isinstance(m, codec.Pong) and m.token == token and pong is None:
                    if m.version != codec.PROTOCOL_VERSION:
                        raise HandshakeError(
                            f"robot speaks protocol version {m.version}, "
                            f"this program {codec.PROTOCOL_VERSION}")
                    pong = m
                elif isinstance(m, codec.Session) and m.token == token and self.auth is not None:
                    session = m
                else:
                    other.append((t, m))
            if pong is not None and (self.auth is None or session is not None):
                self.decoder.expect_session(None)
                return pong, other
        raise HandshakeError(self._why_no_pong(timeout, other))

    def _why_no_pong(self, timeout: float, other) -> str:
        """What a failed handshake says: exactly which side has a key, if the frames tell."""
        port = getattr(self.transport, "port", "?")
        c = self.decoder.counters()
        if self.auth is not None and c["unsigned_rejected"] and not c["bad_signature"]:
            return (f"the robot on {port} sends unsigned frames: it has no key (a firmware "
                    "built without one, robot-sim without --key), this PC has one; give the "
                    "robot the same key, or run both with --insecure")
        if self.auth is not None and c["bad_signature"]:
            return (f"the robot on {port} signs its frames with another key: give both ends "
                    "the same key (docs/protocol.md section 9, \"Provisioning keys\")")
        if self.auth is None and any(getattr(m, "sig", None) is not None for _, m in other):
            return (f"the robot on {port} signs its frames (it has a key) and ignores this "
                    "PC's unsigned ones: run with --key FILE")
        hint = ("with a key: does the robot have the same key?" if self.auth is not None
                else "is the robot on and the port right?")
        return f"no PONG from {port} within {timeout:g} s ({hint})"
