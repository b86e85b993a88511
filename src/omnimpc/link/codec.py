"""Frames of the robot link (docs/protocol.md) over the C implementation, through cffi.

The framing, CRC, signing and decoder exist once, in C (core/src/link.c and
sha256.c, the files the robot's firmware compiles), called through
:mod:`._ffi` (cffi, ABI mode; its docstring says why).  This module is the
only place the values going to the wire are checked (three finite voltages,
integer ranges, reserved flag bits), then it fills the C structs; decoded
messages are the named tuples :class:`Command`, :class:`Ping`,
:class:`Status`, :class:`Pong`, :class:`Pose`, :class:`Session`,
:class:`Reference` (onboard mode: body-velocity references instead of voltages).

Signing (docs/protocol.md, "Signed frames"): an :class:`Auth` holds one end's
key, link id, session nonce and timestamps; pass it as ``auth=`` to the
``encode_*`` functions (48-byte signed frames) and to :class:`Decoder`
(only signed, fresh frames are delivered; the others are counted by reason).
Without ``auth`` everything is as in protocol version 1.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from enum import IntEnum, IntFlag
from typing import NamedTuple

from ..errors import InputError
from ._ffi import ffi, lib

__all__ = [
    "FRAME_SIZE", "SIGNED_FRAME_SIZE", "PAYLOAD_SIZE", "PROTOCOL_VERSION", "KEY_SIZE",
    "NONCE_SIZE", "COUNTER_NAMES", "MsgType", "StatusFlag", "CMD_ENABLE",
    "Command", "Ping", "Status", "Pong", "Pose", "Session", "Signature", "Auth", "Decoder",
    "crc16", "crc_extra", "schema", "type_name", "decode_frame", "volts_to_mV",
    "SeqCounter", "check_voltages", "quantize_voltages",
    "encode_command", "encode_stop", "encode_ping", "encode_status", "encode_pong",
    "encode_pose", "encode_session", "timestamp_now", "Reference", "encode_reference",
    "REF_ROWS", "quantize_reference", "FRESH_STATUSES", "Freshness",
]

PROTOCOL_VERSION = lib.OML_PROTOCOL_VERSION
FRAME_SIZE = lib.OML_FRAME_SIZE
SIGNED_FRAME_SIZE = lib.OML_SIGNED_FRAME_SIZE
PAYLOAD_SIZE = lib.OML_PAYLOAD_SIZE
KEY_SIZE = lib.OML_KEY_SIZE
NONCE_SIZE = lib.OML_NONCE_SIZE
STX0 = lib.OML_STX0
STX1 = lib.OML_STX1
STX1_SIGNED = lib.OML_STX1_SIGNED
REF_ROWS = lib.OML_REF_ROWS


class MsgType(IntEnum):
    """Message type codes (byte 2 of a frame); pairwise >= 4 bits apart."""

    COMMAND = lib.OML_MSG_COMMAND
    PING = lib.OML_MSG_PING
    STATUS = lib.OML_MSG_STATUS
    PONG = lib.OML_MSG_PONG
    POSE = lib.OML_MSG_POSE
    SESSION = lib.OML_MSG_SESSION
    REFERENCE = lib.OML_MSG_REFERENCE


class StatusFlag(IntFlag):
    """Bits of STATUS.flags, about the control period that just ended."""

    ENABLED = lib.OML_ST_ENABLED
    WATCHDOG = lib.OML_ST_WATCHDOG
    STALE = lib.OML_ST_STALE
    SATURATED = lib.OML_ST_SATURATED
    EMULATED = lib.OML_ST_EMULATED


CMD_ENABLE = lib.OML_CMD_ENABLE

# Keys of Decoder.counters() (the fields of oml_counters), in the order logs show them.
COUNTER_NAMES = ("frames", "crc_errors", "framing_errors", "bytes_discarded", "invalid",
                 "seq_lost", "seq_gaps", "seq_backwards", "bad_signature", "stale",
                 "unsigned_rejected")


# ---- messages ------------------------------------------------------------------
class Signature(NamedTuple):
    """How a frame was signed: the sender's link, its timestamp [10 us], checked or not."""

    link_id: int
    timestamp: int
    verified: bool  # False: signed, but the receiver has no key to check it


class Command(NamedTuple):
    """PC -> robot: motor voltages."""

    seq: int
    u: tuple  # [V]
    u_mV: tuple  # as sent [mV]
    status_seq: int
    flags: int
    sig: Signature | None = None
    status_t_ms: int = 0  # t_ms of the STATUS it answers (freshness, docs/protocol.md sec. 6)


class Ping(NamedTuple):
    """PC -> robot: echo request."""

    seq: int
    token: int
    sig: Signature | None = None


class Status(NamedTuple):
    """robot -> PC: time stamp, encoders, applied voltages, flags."""

    seq: int
    t_ms: int
    counts: tuple
    u: tuple  # [V]
    u_mV: tuple
    cmd_seq: int
    flags: int
    sig: Signature | None = None


class Pong(NamedTuple):
    """robot -> PC: echo reply, robot description, robot-side counters."""

    seq: int
    token: int
    t_ms: int
    version: int
    period_ms: int
    watchdog_ms: int
    counts_per_rev: int
    rx_frames: int
    rx_crc_errors: int
    rx_framing_errors: int
    rx_lost: int
    sig: Signature | None = None


class Pose(NamedTuple):
    """robot -> PC: the robot's pose and twist estimate (float32 values)."""

    seq: int
    pose: tuple
    twist: tuple
    tick: int
    sig: Signature | None = None


class Session(NamedTuple):
    """robot -> PC, after each PONG when signing: the session nonce and reject counters."""

    seq: int
    token: int
    nonce: bytes
    rx_bad_signature: int
    rx_stale: int
    rx_unsigned: int
    sig: Signature | None = None
    rx_late: int = 0  # driving frames ignored: answering no recent STATUS


class Reference(NamedTuple):
    """PC -> robot (onboard mode): references x(k+1..k+4) for the robot's own controller."""

    seq: int
    xbar: tuple  # REF_ROWS rows of (v [m/s], v_n [m/s], w [rad/s]), as the robot reads them
    raw: tuple  # the wire values (3 REF_ROWS int16)
    flags: int
    sig: Signature | None = None
    status_seq: int = 0  # the STATUS it was computed from: its seq
    status_t_ms: int = 0  # and its t_ms (freshness)


# ---- checks (the only ones on the Python side) ------------------------------------
def _uint(value, name: str, bits: int) -> int:
    """An integer in [0, 2^bits); ValueError naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int):
        try:
            value = value.__index__()
        except AttributeError:
            raise TypeError(f"{name} = {value!r}: expected an integer") from None
    if not 0 <= value < (1 << bits):
        raise ValueError(f"{name} = {value!r}: must be an integer in 0..{(1 << bits) - 1}")
    return value


def _wrap32(value, name: str) -> int:
    """Any integer, reduced mod 2^32 as on the wire (time stamps, encoder counts)."""
    if isinstance(value, bool) or not isinstance(value, int):
        try:
            value = value.__index__()
        except AttributeError:
            raise TypeError(f"{name} = {value!r}: expected an integer") from None
    return value & 0xFFFFFFFF


def _three(values, name: str) -> tuple:
    try:
        out = tuple(values)
    except TypeError:
        raise TypeError(f"{name}: expected a sequence of 3 values") from None
    if len(out) != 3:
        raise ValueError(f"{name}: expected 3 values, got {len(out)}")
    return out


_F32_MAX = 3.4028234663852886e38


def _floats32(values, name: str) -> tuple:
    out = []
    for i, v in enumerate(_three(values, name)):
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise TypeError(f"{name}[{i}] = {v!r}: expected a number") from None
        if not math.isfinite(f) or abs(f) > _F32_MAX:
            raise ValueError(f"{name}[{i}] = {v!r}: must be finite and within float32")
        out.append(f)
    return tuple(out)


FRESH_STATUSES = lib.OML_FRESH_STATUSES


class Freshness:
    """The robot's freshness state (``oml_freshness``, docs/protocol.md sec. 6): the last
    :data:`FRESH_STATUSES` STATUS frames sent and the last one answered."""

    def __init__(self) -> None:
        self._s = ffi.new("oml_freshness *")
        lib.oml_fresh_init(self._s)

    def sent(self, t_ms: int) -> None:
        """A STATUS stamped ``t_ms`` [ms] was sent."""
        lib.oml_fresh_sent(self._s, int(t_ms) & 0xFFFFFFFF)

    def accept(self, status_t_ms: int) -> bool:
        """Does a driving frame answering ``status_t_ms`` drive (and it is now answered)?"""
        return bool(lib.oml_fresh_accept(self._s, int(status_t_ms) & 0xFFFFFFFF))


def volts_to_mV(u) -> int:
    """The wire value [mV] of a voltage [V] (half away from zero); ValueError if not sendable."""
    v = float(u)
    mv = ffi.new("int16_t *")
    if lib.oml_volts_to_mV(v, mv) != lib.OML_OK:
        why = "outside +-32.767 V (int16 mV on the wire)" if math.isfinite(v) else "not finite"
        raise InputError(f"u = {u!r} V: {why}")
    return mv[0]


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


def _mV3(u, name: str = "u") -> list[int]:
    out, mv = [], ffi.new("int16_t *")
    for i, v in enumerate(check_voltages(u, name)):
        if lib.oml_volts_to_mV(v, mv) != lib.OML_OK:
            raise InputError(f"{name}[{i}] = {v!r} V: outside +-32.767 V (int16 mV on the wire)")
        out.append(mv[0])
    return out


def quantize_voltages(u) -> tuple[float, float, float]:
    """The voltages [V] a robot applies for ``u`` after the 1 mV quantisation of the frame."""
    return tuple(mv / 1000.0 for mv in _mV3(u))  # type: ignore[return-value]


class SeqCounter:
    """Sequence numbers of one sender: 0, 1, ..., 65535, 0, ..."""

    def __init__(self, start: int = 0) -> None:
        self.value = int(start) & 0xFFFF

    def next(self) -> int:
        """The number for the next frame sent."""
        seq = self.value
        self.value = (seq + 1) & 0xFFFF
        return seq


# ---- signing ---------------------------------------------------------------------
# MAVLink's epoch for signing timestamps: 2015-01-01 00:00:00 UTC
_EPOCH_2015 = 1420070400.0


def timestamp_now(clock=time.time) -> int:
    """``clock()`` [s since 1970] as a signing timestamp: 10 us units since 2015-01-01 UTC."""
    return max(0, int((clock() - _EPOCH_2015) * 100_000.0)) & 0xFFFFFFFFFFFF


_ERRORS = {}


def _why(err: int) -> str:
    if err not in _ERRORS:
        _ERRORS[err] = ffi.string(lib.oml_error_string(err)).decode("ascii")
    return _ERRORS[err]


class Auth:
    """One end of a signed link (``oml_auth``): key, link id, session nonce, timestamps.

    ``key``: the 32-byte shared secret (see :mod:`.keys`).  ``link_id``: this
    end's link (docs/protocol.md: 0 for the PC, 1 for the robot).  ``nonce``:
    the session nonce, 8 bytes: the robot draws one with :meth:`new_session`
    at start-up, the PC takes the one of the robot's SESSION reply
    (:meth:`Decoder.expect_session` does it as the frame arrives, or
    :meth:`set_nonce`).  ``clock``: seconds since 1970 for the timestamps
    (``time.time``); the C code keeps them strictly increasing whatever it says.
    """

    def __init__(self, key: bytes, link_id: int = 0, nonce: bytes | None = None,
                 clock=time.time) -> None:
        key = bytes(key)
        if len(key) != KEY_SIZE:
            raise InputError(f"key: {len(key)} bytes, a link key has {KEY_SIZE}")
        self._a = ffi.new("oml_auth *")
        err = lib.oml_auth_init(self._a, key, len(key), _uint(link_id, "link_id", 8))
        if err != lib.OML_OK:
            raise ValueError(f"key rejected: {_why(err)}")
        self.clock = clock
        if nonce is not None:
            self.set_nonce(nonce)

    def __del__(self) -> None:  # wipe the key's HMAC states (not at interpreter exit)
        a = getattr(self, "_a", None)
        if a is not None and lib is not None:
            with contextlib.suppress(Exception):
                lib.oml_auth_clear(a)

    def __repr__(self) -> str:  # never the key
        return f"Auth(link_id={self.link_id}, nonce={self.nonce.hex() if self.nonce else None})"

    @property
    def link_id(self) -> int:
        return self._a.link_id

    @property
    def nonce(self) -> bytes | None:
        """The session nonce (None before the handshake)."""
        return bytes(ffi.buffer(self._a.nonce, NONCE_SIZE)) if self._a.have_nonce else None

    def set_nonce(self, nonce: bytes) -> None:
        """Start a session with ``nonce`` (8 bytes); forgets the peers' timestamps."""
        nonce = bytes(nonce)
        if len(nonce) != NONCE_SIZE:
            raise ValueError(f"nonce: {len(nonce)} bytes, expected {NONCE_SIZE}")
        lib.oml_auth_set_nonce(self._a, nonce)

    def forget_peers(self) -> None:
        """Forget the peers' timestamps (``oml_auth_forget``): the robot at each PING."""
        lib.oml_auth_forget(self._a)

    def new_session(self) -> bytes:
        """The robot's side: draw a fresh random nonce (os.urandom), start it, return it."""
        nonce = os.urandom(NONCE_SIZE)
        self.set_nonce(nonce)
        return nonce

    @property
    def tx_timestamp(self) -> int:
        """The last timestamp this end signed with [10 us] (0 before the first)."""
        return self._a.tx_timestamp

    def _sign(self, f) -> bytes:
        out = ffi.new("uint8_t[]", SIGNED_FRAME_SIZE)
        err = lib.oml_frame_sign(self._a, f, timestamp_now(self.clock), out)
        if err != lib.OML_OK:
            raise ValueError(f"cannot sign {MsgType(f.type).name}: {_why(err)}")
        return bytes(ffi.buffer(out, SIGNED_FRAME_SIZE))

    def sign(self, frame: bytes) -> bytes:
        """The signed (48-byte) form of a valid unsigned 32-byte frame."""
        f = ffi.new("oml_frame *")
        data = bytes(frame)
        err = (lib.oml_frame_decode(data, f) if len(data) == FRAME_SIZE
               else lib.OML_ERR_FRAMING)
        if err == lib.OML_OK:
            err = lib.oml_frame_validate(f)
        if err != lib.OML_OK:
            raise ValueError(f"cannot sign: not a valid {FRAME_SIZE}-byte frame ({_why(err)})")
        return self._sign(f)


# ---- encoders ----------------------------------------------------------------------
def _finish(f, pack_err: int, seq: int, auth: Auth | None) -> bytes:
    if pack_err != lib.OML_OK:
        raise ValueError(f"cannot encode {MsgType(f.type).name}: {_why(pack_err)}")
    f.seq = seq & 0xFFFF
    if auth is not None:
        return auth._sign(f)
    out = ffi.new("uint8_t[]", FRAME_SIZE)
    lib.oml_frame_encode(f, out)
    return bytes(ffi.buffer(out, FRAME_SIZE))


def encode_command(seq: int, u, status_seq: int = 0, enable: bool = True,
                   auth: Auth | None = None, status_t_ms: int = 0) -> bytes:
    """COMMAND frame: voltages ``u`` [V] (checked finite), answering the STATUS of seq
    ``status_seq`` and time stamp ``status_t_ms`` [ms] (a robot drives only with one that
    answers one of its last STATUS frames: docs/protocol.md sec. 6, "Freshness")."""
    m = ffi.new("oml_command *")
    m.u_mV = _mV3(u)
    m.status_seq = int(status_seq) & 0xFFFF
    m.status_t_ms = _wrap32(status_t_ms, "status_t_ms")
    m.flags = CMD_ENABLE if enable else 0
    f = ffi.new("oml_frame *")
    return _finish(f, lib.oml_pack_command(m, f), seq, auth)


def encode_stop(seq: int, status_seq: int = 0, auth: Auth | None = None,
                status_t_ms: int = 0) -> bytes:
    """COMMAND frame that switches the motors off (ENABLE clear, zero volts; always obeyed)."""
    return encode_command(seq, (0.0, 0.0, 0.0), status_seq, enable=False, auth=auth,
                          status_t_ms=status_t_ms)


def _reference(xbar, enable: bool = True, status_seq: int = 0, status_t_ms: int = 0):
    """The oml_reference of rows ``xbar`` (at most REF_ROWS of 3; fewer: the last held)."""
    try:
        rows = [tuple(float(v) for v in row) for row in xbar]
    except (TypeError, ValueError) as exc:
        raise InputError(f"xbar = {xbar!r}: need rows of [v, v_n, w]") from exc
    if not rows or any(len(r) != 3 for r in rows):
        raise InputError(f"xbar = {xbar!r}: need 1..{REF_ROWS} rows of [v, v_n, w]")
    rows = (rows + [rows[-1]] * REF_ROWS)[:REF_ROWS]
    m = ffi.new("oml_reference *")
    for i, r in enumerate(rows):
        if lib.oml_reference_row_set(m, i, r) != lib.OML_OK:
            raise InputError(f"xbar[{i}] = {r!r}: not finite or outside +-3.2767 m/s, "
                             "+-32.767 rad/s (int16 on the wire)")
    m.flags = lib.OML_REF_ENABLE if enable else 0
    m.status_seq = int(status_seq) & 0xFFFF
    m.status_t_ms = _wrap32(status_t_ms, "status_t_ms")
    return m


def _rows(m) -> tuple:
    out, x = [], ffi.new("double[3]")
    for i in range(REF_ROWS):
        lib.oml_reference_row_get(m, i, x)
        out.append((x[0], x[1], x[2]))
    return tuple(out)


def quantize_reference(xbar) -> tuple:
    """The REF_ROWS rows the robot reads for ``xbar`` after the frame's quantisation."""
    return _rows(_reference(xbar))


def encode_reference(seq: int, xbar, enable: bool = True, auth: Auth | None = None,
                     status_seq: int = 0, status_t_ms: int = 0) -> bytes:
    """REFERENCE frame: body-velocity references x(k+1..) [m/s, m/s, rad/s] (up to REF_ROWS
    rows, the last held), checked finite and in range, computed from the STATUS of seq
    ``status_seq`` and time stamp ``status_t_ms`` [ms] (freshness, as for COMMAND)."""
    m = _reference(xbar, enable, status_seq, status_t_ms)
    f = ffi.new("oml_frame *")
    return _finish(f, lib.oml_pack_reference(m, f), seq, auth)


def encode_ping(seq: int, token: int, auth: Auth | None = None) -> bytes:
    """PING frame; ``token`` (taken mod 2^32) comes back in the PONG (and SESSION)."""
    m = ffi.new("oml_ping *")
    m.token = int(token) & 0xFFFFFFFF
    f = ffi.new("oml_frame *")
    return _finish(f, lib.oml_pack_ping(m, f), seq, auth)


def encode_status(seq: int, t_ms: int, counts, u, cmd_seq: int, flags: int,
                  auth: Auth | None = None) -> bytes:
    """STATUS frame: robot time [ms], cumulative wheel encoder counts, applied voltages [V]."""
    m = ffi.new("oml_status *")
    m.t_ms = _wrap32(t_ms, "t_ms")
    wrapped = [_wrap32(c, f"counts[{i}]") for i, c in enumerate(_three(counts, "counts"))]
    m.counts = [c - (1 << 32) if c & 0x80000000 else c for c in wrapped]
    m.u_mV = _mV3(u)
    m.cmd_seq = int(cmd_seq) & 0xFFFF
    flags = _uint(flags, "flags", 8)
    if flags & lib.OML_ST_RESERVED:
        raise ValueError(f"flags = {flags}: reserved bits set (defined: 0x1F)")
    m.flags = flags
    f = ffi.new("oml_frame *")
    return _finish(f, lib.oml_pack_status(m, f), seq, auth)


def encode_pong(seq: int, token: int, t_ms: int, period_ms: int, watchdog_ms: int,
                counts_per_rev: int, rx: dict | None = None, version: int = PROTOCOL_VERSION,
                auth: Auth | None = None) -> bytes:
    """PONG frame; ``rx`` is the robot decoder's counters (sent mod 2^16)."""
    rx = rx or {}
    m = ffi.new("oml_pong *")
    m.token = _uint(token, "token", 32)
    m.t_ms = _wrap32(t_ms, "t_ms")
    m.version = _uint(version, "version", 8)
    m.period_ms = _uint(period_ms, "period_ms", 16)
    m.watchdog_ms = _uint(watchdog_ms, "watchdog_ms", 16)
    m.counts_per_rev = _uint(counts_per_rev, "counts_per_rev", 32)
    m.rx_frames = _uint(rx.get("frames", 0), "rx_frames", 32) & 0xFFFF
    m.rx_crc_errors = _uint(rx.get("crc_errors", 0), "rx_crc_errors", 32) & 0xFFFF
    m.rx_framing_errors = _uint(rx.get("framing_errors", 0), "rx_framing_errors", 32) & 0xFFFF
    m.rx_lost = _uint(rx.get("seq_lost", 0), "rx_lost", 32) & 0xFFFF
    f = ffi.new("oml_frame *")
    return _finish(f, lib.oml_pack_pong(m, f), seq, auth)


def encode_pose(seq: int, pose, twist, tick: int, auth: Auth | None = None) -> bytes:
    """POSE frame: pose [m, m, rad] and body twist [m/s, m/s, rad/s] as float32."""
    m = ffi.new("oml_pose *")
    m.pose = _floats32(pose, "pose")
    m.twist = _floats32(twist, "twist")
    m.tick = int(tick) & 0xFF
    f = ffi.new("oml_frame *")
    return _finish(f, lib.oml_pack_pose(m, f), seq, auth)


def encode_session(seq: int, token: int, nonce: bytes, rx: dict | None = None,
                   auth: Auth | None = None) -> bytes:
    """SESSION frame (robot -> PC after a PONG): the PING's token, the session nonce, and
    the robot decoder's reject counters ``rx`` (bad_signature, stale, unsigned_rejected, and
    ``late``: driving frames answering no recent STATUS)."""
    rx = rx or {}
    nonce = bytes(nonce)
    if len(nonce) != NONCE_SIZE:
        raise ValueError(f"nonce: {len(nonce)} bytes, expected {NONCE_SIZE}")
    m = ffi.new("oml_session *")
    m.token = int(token) & 0xFFFFFFFF
    ffi.memmove(m.nonce, nonce, NONCE_SIZE)
    m.rx_bad_signature = _uint(rx.get("bad_signature", 0), "rx_bad_signature", 32) & 0xFFFF
    m.rx_stale = _uint(rx.get("stale", 0), "rx_stale", 32) & 0xFFFF
    m.rx_unsigned = _uint(rx.get("unsigned_rejected", 0), "rx_unsigned", 32) & 0xFFFF
    m.rx_late = _uint(rx.get("late", 0), "rx_late", 32) & 0xFFFF
    f = ffi.new("oml_frame *")
    return _finish(f, lib.oml_pack_session(m, f), seq, auth)


# ---- decoding ----------------------------------------------------------------------
def _sig(f) -> Signature | None:
    if f.auth == lib.OML_AUTH_NONE:
        return None
    return Signature(f.link_id, f.timestamp, f.auth == lib.OML_AUTH_VERIFIED)


def _message(f):
    """The named tuple of a decoded, validated frame (scratch structs per call: thread-safe)."""
    t = f.type
    if t == lib.OML_MSG_COMMAND:
        m = ffi.new("oml_command *")
        lib.oml_unpack_command(f, m)
        mv = tuple(m.u_mV)
        return Command(f.seq, tuple(v / 1000.0 for v in mv), mv, m.status_seq, m.flags, _sig(f),
                       m.status_t_ms)
    if t == lib.OML_MSG_STATUS:
        m = ffi.new("oml_status *")
        lib.oml_unpack_status(f, m)
        mv = tuple(m.u_mV)
        return Status(f.seq, m.t_ms, tuple(m.counts), tuple(v / 1000.0 for v in mv), mv,
                      m.cmd_seq, m.flags, _sig(f))
    if t == lib.OML_MSG_POSE:
        m = ffi.new("oml_pose *")
        lib.oml_unpack_pose(f, m)
        return Pose(f.seq, tuple(m.pose), tuple(m.twist), m.tick, _sig(f))
    if t == lib.OML_MSG_REFERENCE:
        m = ffi.new("oml_reference *")
        lib.oml_unpack_reference(f, m)
        raw = tuple(v for row in m.xbar for v in row)
        return Reference(f.seq, _rows(m), raw, m.flags, _sig(f), m.status_seq, m.status_t_ms)
    if t == lib.OML_MSG_PING:
        m = ffi.new("oml_ping *")
        lib.oml_unpack_ping(f, m)
        return Ping(f.seq, m.token, _sig(f))
    if t == lib.OML_MSG_PONG:
        m = ffi.new("oml_pong *")
        lib.oml_unpack_pong(f, m)
        return Pong(f.seq, m.token, m.t_ms, m.version, m.period_ms, m.watchdog_ms,
                    m.counts_per_rev, m.rx_frames, m.rx_crc_errors, m.rx_framing_errors,
                    m.rx_lost, _sig(f))
    m = ffi.new("oml_session *")
    lib.oml_unpack_session(f, m)
    return Session(f.seq, m.token, bytes(ffi.buffer(m.nonce, NONCE_SIZE)), m.rx_bad_signature,
                   m.rx_stale, m.rx_unsigned, _sig(f), m.rx_late)


def decode_frame(data, auth: Auth | None = None):
    """The message of exactly one frame (32 bytes, or 48 signed); ValueError saying why not.

    With ``auth``, the frame must be signed and fresh (and its link's timestamp is updated).
    """
    buf = bytes(data)
    f = ffi.new("oml_frame *")
    if len(buf) not in (FRAME_SIZE, SIGNED_FRAME_SIZE):
        raise ValueError(f"frame: {len(buf)} bytes, expected {FRAME_SIZE} or {SIGNED_FRAME_SIZE}")
    err = lib.oml_frame_decode_n(buf, len(buf), f)
    if err == lib.OML_OK:
        err = lib.oml_frame_validate(f)
    if err == lib.OML_OK and auth is not None:
        err = lib.oml_auth_verify(auth._a, f)
    if err != lib.OML_OK:
        raise ValueError(f"frame rejected: {_why(err)}")
    return _message(f)


def _counters(c) -> dict:
    return {name: getattr(c, name) for name in COUNTER_NAMES}


class Decoder:
    """Byte-stream decoder of the robot link (``oml_decoder``): resynchronises after garbage,
    delivers only valid frames, counts what it rejects.

    ``auth``: with a key, only signed frames that verify and are fresh are delivered;
    the others are counted as ``bad_signature``, ``stale`` or ``unsigned_rejected``.
    """

    def __init__(self, auth: Auth | None = None) -> None:
        self._d = ffi.new("oml_decoder *")
        self._f = ffi.new("oml_frame *")
        self._got = ffi.new("int *")
        self._at = ffi.new("oml_counters *")  # the counters when the last frame came
        self.auth = auth
        self._session_token: int | None = None
        self.reset()

    def expect_session(self, token: int | None) -> None:
        """The PC's side of the handshake: the next verified SESSION frame carrying ``token``
        (the PING's) starts the session with its nonce, at once, so the robot's frames that
        follow it in the same read already verify.  None: no longer."""
        self._session_token = None if token is None else int(token) & 0xFFFFFFFF

    def reset(self) -> None:
        """Forget everything (a new link); keep the key."""
        lib.oml_decoder_init(self._d)
        if self.auth is not None:
            lib.oml_decoder_set_auth(self._d, self.auth._a)
        ffi.memmove(self._at, ffi.new("oml_counters *"), ffi.sizeof("oml_counters"))

    def feed(self, data) -> list:
        """The messages completed by these bytes (any bytes-like object)."""
        buf = ffi.from_buffer("uint8_t[]", data)
        n, pos, out = len(buf), 0, []
        d, f, got = self._d, self._f, self._got
        while pos < n:
            pos += lib.oml_decoder_feed(d, buf + pos, n - pos, f, got)
            if got[0]:
                self._at[0] = d.count
                msg = _message(f)
                if (self._session_token is not None and f.type == lib.OML_MSG_SESSION
                        and f.auth == lib.OML_AUTH_VERIFIED and msg.token == self._session_token):
                    self.auth.set_nonce(msg.nonce)
                    self._session_token = None
                out.append(msg)
        return out

    def counters(self, at_last_frame: bool = False) -> dict:
        """``{name: count}`` for :data:`COUNTER_NAMES` (see ``oml_counters``).

        ``at_last_frame``: as they were when the last valid frame was delivered, so errors
        after it (a frame still being rejected) are left out.
        """
        return _counters(self._at if at_last_frame else self._d.count)

    def clear_counters(self) -> None:
        """Restart the counters at the last valid frame (errors counted after it are kept, so
        the counters cover exactly the frames after it); keep the bytes held and the
        expected sequence number."""
        c, a = self._d.count, self._at
        for name in COUNTER_NAMES:
            setattr(c, name, (getattr(c, name) - getattr(a, name)) & 0xFFFFFFFF)
        ffi.memmove(self._at, ffi.new("oml_counters *"), ffi.sizeof("oml_counters"))

    @property
    def pending(self) -> int:
        """Bytes held of an incomplete frame."""
        return self._d.n

    @property
    def next_seq(self) -> int | None:
        """Sequence number expected next (None before the first frame)."""
        return self._d.next_seq if self._d.have_seq else None


# ---- CRC and type table -------------------------------------------------------------
def crc16(data, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX of ``data``, continuing from ``crc``."""
    crc = _uint(crc, "crc", 16)
    for b in bytes(data):
        crc = lib.oml_crc16_accumulate(crc, b)
    return crc


def _known(type_: int) -> int:
    t = int(type_)
    if not 0 <= t <= 255 or not lib.oml_type_known(t):
        raise ValueError(f"type = {type_!r}: unknown message type")
    return t


def crc_extra(type_: int) -> int:
    """CRC_EXTRA byte of a message type."""
    return lib.oml_crc_extra(_known(type_))


def schema(type_: int) -> str:
    """Schema string a type's CRC_EXTRA is derived from."""
    return ffi.string(lib.oml_schema(_known(type_))).decode("ascii")


def type_name(type_: int) -> str:
    """Name of a message type ('UNKNOWN' if unknown)."""
    t = int(type_)
    return ffi.string(lib.oml_type_string(t if 0 <= t <= 255 else -1)).decode("ascii")
