"""Seeded fault injection for the robot emulator: frame loss, bit corruption, delay.

Applied to every frame the emulator sends (STATUS, POSE, PONG) in order:

* drop with probability ``drop``: the frame never leaves;
* else corrupt with probability ``corrupt``: one bit, uniform over the 256
  bits of the frame, is flipped (a radio bit error);
* every frame that leaves is held back ``delay`` plus a uniform
  ``[0, delay_jitter]`` [s]; order is kept (a serial line cannot reorder).

and, on the receive side, each valid COMMAND is ignored with probability
``drop_rx`` (an uplink loss).  Every fault is counted and, if a log path is
given, written as one CSV row (wall time, seq, type, fault, detail), so a
test can compare a receiver's counters with what was injected.  Transmit and
receive draw from separate generators: the transmit faults depend only on
the seed and the frame order.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from pathlib import Path

from ..errors import ParameterError
from ..log import FAULT_SCHEMA, CsvLog
from .codec import MsgType

__all__ = ["FaultConfig", "FaultInjector"]


@dataclass(frozen=True)
class FaultConfig:
    """Fault probabilities (per frame, in [0, 1]) and delays [s]; all zero: a clean link."""

    drop: float = 0.0
    corrupt: float = 0.0
    delay: float = 0.0
    delay_jitter: float = 0.0
    drop_rx: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop", "corrupt", "drop_rx"):
            p = getattr(self, name)
            if not (math.isfinite(p) and 0.0 <= p <= 1.0):
                raise ParameterError(name, p, "must be a probability in [0, 1]")
        for name in ("delay", "delay_jitter"):
            d = getattr(self, name)
            if not (math.isfinite(d) and 0.0 <= d <= 10.0):
                raise ParameterError(name, d, "must be in [0, 10] s")

    @property
    def active(self) -> bool:
        return any((self.drop, self.corrupt, self.delay, self.delay_jitter, self.drop_rx))


class FaultInjector:
    """Applies a :class:`FaultConfig`; ``counts`` says what it did."""

    def __init__(self, config: FaultConfig | None = None, log_path: str | Path | None = None):
        self.config = config or FaultConfig()
        self._tx = random.Random(self.config.seed)
        self._rx = random.Random(self.config.seed + 0x5EED)
        self._release = -math.inf
        self.counts = {"tx_frames": 0, "dropped": 0, "corrupted": 0, "delayed": 0,
                       "rx_dropped": 0}
        self._csv = CsvLog(log_path, columns=FAULT_SCHEMA, keep=False) \
            if log_path is not None else None

    def _log(self, now: float, seq: int, frame_type: int, fault: str, detail) -> None:
        if self._csv is not None:
            self._csv.write((float(now), seq, MsgType(frame_type).name, fault, detail))

    def outgoing(self, frame: bytes, now: float) -> tuple[bytes | None, float]:
        """(frame to send or None if dropped, earliest time [s] to send it)."""
        c = self.config
        seq = frame[3] | (frame[4] << 8)
        frame_type = frame[2]
        # always draw the same numbers per frame, whatever the probabilities
        r_drop, r_corrupt = self._tx.random(), self._tx.random()
        bit = self._tx.randrange(8 * len(frame))  # 32 bytes, or 48 signed
        jitter = self._tx.random() * c.delay_jitter
        self.counts["tx_frames"] += 1
        if r_drop < c.drop:
            self.counts["dropped"] += 1
            self._log(now, seq, frame_type, "drop", "")
            return None, now
        if r_corrupt < c.corrupt:
            b = bytearray(frame)
            b[bit // 8] ^= 1 << (bit % 8)
            frame = bytes(b)
            self.counts["corrupted"] += 1
            self._log(now, seq, frame_type, "corrupt", bit)
        wait = c.delay + jitter
        if wait > 0.0:
            self.counts["delayed"] += 1
            self._log(now, seq, frame_type, "delay", f"{wait:.6f}")
        self._release = max(self._release, now + wait)  # keep the order
        return frame, self._release

    def drop_incoming(self, now: float, seq: int, frame_type: int) -> bool:
        """Should this received frame be ignored (an injected uplink loss)?"""
        if self.config.drop_rx <= 0.0 or self._rx.random() >= self.config.drop_rx:
            return False
        self.counts["rx_dropped"] += 1
        self._log(now, seq, frame_type, "drop_rx", "")
        return True

    def close(self) -> None:
        if self._csv is not None:
            self._csv.close()
            self._csv = None
