"""Frames of the robot link (docs/protocol.md) over the C implementation in omnimpc._link.

The framing, CRC and decoder exist once, in C (core/src/link.c, the file the
robot's firmware compiles); this module adds names, the checks a caller
wants before anything reaches the wire (three finite voltages), and a
sequence counter.  Decoded messages are the binding's struct sequences:
:class:`Command`, :class:`Ping`, :class:`Status`, :class:`Pong`, :class:`Pose`.
"""

from __future__ import annotations

import math
from enum import IntEnum, IntFlag

from .. import _link
from .._link import (
    FRAME_SIZE,
    PAYLOAD_SIZE,
    PROTOCOL_VERSION,
    Command,
    Decoder,
    Ping,
    Pong,
    Pose,
    Status,
    crc16,
    crc_extra,
    decode_frame,
    schema,
    volts_to_mV,
)
from ..errors import InputError

__all__ = [
    "FRAME_SIZE", "PAYLOAD_SIZE", "PROTOCOL_VERSION", "COUNTER_NAMES",
    "MsgType", "StatusFlag", "CMD_ENABLE",
    "Command", "Ping", "Status", "Pong", "Pose", "Decoder",
    "crc16", "crc_extra", "schema", "decode_frame", "volts_to_mV",
    "SeqCounter", "check_voltages", "quantize_voltages",
    "encode_command", "encode_stop", "encode_ping", "encode_status", "encode_pong",
    "encode_pose",
]


class MsgType(IntEnum):
    """Message type codes (byte 2 of a frame); pairwise >= 4 bits apart."""

    COMMAND = _link.MSG_COMMAND
    PING = _link.MSG_PING
    STATUS = _link.MSG_STATUS
    PONG = _link.MSG_PONG
    POSE = _link.MSG_POSE


class StatusFlag(IntFlag):
    """Bits of STATUS.flags, about the control period that just ended."""

    ENABLED = _link.ST_ENABLED
    WATCHDOG = _link.ST_WATCHDOG
    STALE = _link.ST_STALE
    SATURATED = _link.ST_SATURATED
    EMULATED = _link.ST_EMULATED


CMD_ENABLE = _link.CMD_ENABLE

# Keys of Decoder.counters(), in the order logs and reports show them.
COUNTER_NAMES = ("frames", "crc_errors", "framing_errors", "bytes_discarded", "invalid",
                 "seq_lost", "seq_gaps", "seq_backwards")


class SeqCounter:
    """Sequence numbers of one sender: 0, 1, ..., 65535, 0, ..."""

    def __init__(self, start: int = 0) -> None:
        self.value = int(start) & 0xFFFF

    def next(self) -> int:
        """The number for the next frame sent."""
        seq = self.value
        self.value = (seq + 1) & 0xFFFF
        return seq


def check_voltages(u, name: str = "u") -> tuple[float, float, float]:
    """``u`` as three finite floats [V]; :class:`InputError` naming the bad entry otherwise."""
    try:
        values = tuple(float(v) for v in u)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} = {u!r}: need 3 motor voltages [V]") from exc
    if len(values) != 3:
        raise InputError(f"{name} = {u!r}: need 3 motor voltages [V], got {len(values)}")
    for i, v in enumerate(values):
        if not math.isfinite(v):
            raise InputError(f"{name}[{i}] = {v!r} V: not finite; NaN/inf is never sent")
    return values  # type: ignore[return-value]


def quantize_voltages(u) -> tuple[float, float, float]:
    """The voltages [V] a robot applies for ``u`` after the 1 mV quantisation of the frame."""
    return tuple(volts_to_mV(v) / 1000.0 for v in check_voltages(u))  # type: ignore[return-value]


def encode_command(seq: int, u, status_seq: int = 0, enable: bool = True) -> bytes:
    """COMMAND frame: voltages ``u`` [V] (checked finite), for the STATUS ``status_seq``."""
    values = check_voltages(u)
    return _link.encode_command(seq & 0xFFFF, values, status_seq & 0xFFFF,
                                CMD_ENABLE if enable else 0)


def encode_stop(seq: int, status_seq: int = 0) -> bytes:
    """COMMAND frame that switches the motors off (ENABLE clear, zero volts)."""
    return _link.encode_command(seq & 0xFFFF, (0.0, 0.0, 0.0), status_seq & 0xFFFF, 0)


def encode_ping(seq: int, token: int) -> bytes:
    """PING frame; ``token`` (0..2^32-1) comes back in the PONG."""
    return _link.encode_ping(seq & 0xFFFF, int(token) & 0xFFFFFFFF)


def encode_status(seq: int, t_ms: int, counts, u, cmd_seq: int, flags: int) -> bytes:
    """STATUS frame: robot time [ms], cumulative wheel encoder counts, applied voltages [V]."""
    return _link.encode_status(seq & 0xFFFF, t_ms, counts, check_voltages(u), cmd_seq & 0xFFFF,
                               int(flags))


def encode_pong(seq: int, token: int, t_ms: int, period_ms: int, watchdog_ms: int,
                counts_per_rev: int, rx: dict | None = None) -> bytes:
    """PONG frame; ``rx`` is the robot decoder's counters (sent mod 2^16)."""
    rx = rx or {}
    return _link.encode_pong(seq & 0xFFFF, token, t_ms, period_ms, watchdog_ms, counts_per_rev,
                             rx.get("frames", 0), rx.get("crc_errors", 0),
                             rx.get("framing_errors", 0), rx.get("seq_lost", 0))


def encode_pose(seq: int, pose, twist, tick: int) -> bytes:
    """POSE frame: pose [m, m, rad] and body twist [m/s, m/s, rad/s] as float32."""
    return _link.encode_pose(seq & 0xFFFF, tuple(map(float, pose)), tuple(map(float, twist)),
                             int(tick) & 0xFF)
