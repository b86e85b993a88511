"""Signed link frames (docs/protocol.md sections 8 and 9) against independent references.

SHA-256 and HMAC-SHA256 of the C core against Python's hashlib and hmac on
random inputs; signed frames against a layout written here from the
document with ``struct``, ``hmac`` and a bitwise CRC; the keyed decoder's
rejections by reason; and the key files of :mod:`omnimpc.link.keys`.
"""

import hashlib
import hmac
import os
import stat
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from linkkit import crc_bitwise
from omnimpc.link import codec, keys
from omnimpc.link._ffi import ffi, lib
from omnimpc.link.codec import Auth, Decoder, MsgType

KEY = bytes(range(32))
NONCE = bytes.fromhex("a1a2a3a4a5a6a7a8")


def ref_signed(plain: bytes, key: bytes, nonce: bytes | None, link_id: int, ts: int) -> bytes:
    """docs/protocol.md section 8: 0xFD 0xB0, bytes 2..29, version, link, ts48, tag, crc."""
    head = b"\xfd\xb0" + plain[2:30] + bytes([3, link_id]) + ts.to_bytes(6, "little")
    session = plain[2] in (MsgType.COMMAND, MsgType.STATUS, MsgType.POSE)
    n = nonce if session else bytes(8)
    tag = hmac.new(key, n + head, hashlib.sha256).digest()[:8]
    body = head + tag
    crc = crc_bitwise(bytes([codec.crc_extra(plain[2])]), crc_bitwise(body[2:]))
    return body + struct.pack("<H", crc)


def fixed_clock(seconds: float):
    return lambda: seconds


# ---- SHA-256 and HMAC against hashlib / hmac ---------------------------------------------
@settings(max_examples=300)
@given(st.binary(max_size=300))
def test_sha256_matches_hashlib(data):
    out = ffi.new("uint8_t[32]")
    lib.oml_sha256(data, len(data), out)
    assert bytes(out) == hashlib.sha256(data).digest()


@settings(max_examples=300)
@given(st.binary(max_size=200), st.binary(max_size=300))
def test_hmac_sha256_matches_hmac(key, data):
    out = ffi.new("uint8_t[32]")
    lib.oml_hmac_sha256(key, len(key), data, len(data), out)
    assert bytes(out) == hmac.new(key, data, hashlib.sha256).digest()


def test_sha256_streaming_in_random_pieces():
    rnd = os.urandom(5000)
    ctx = ffi.new("oml_sha256_ctx *")
    lib.oml_sha256_init(ctx)
    pos, i = 0, 0
    while pos < len(rnd):
        n = (i * 37) % 131
        lib.oml_sha256_update(ctx, rnd[pos:pos + n], len(rnd[pos:pos + n]))
        pos, i = pos + n, i + 1
    out = ffi.new("uint8_t[32]")
    lib.oml_sha256_final(ctx, out)
    assert bytes(out) == hashlib.sha256(rnd).digest()


# ---- layout --------------------------------------------------------------------------------
def test_signed_frames_follow_the_document_byte_by_byte():
    t = 1_700_000_000.0
    ts = int((t - 1420070400.0) * 100_000)
    a = Auth(KEY, link_id=5, nonce=NONCE, clock=fixed_clock(t))
    plains = [codec.encode_command(7, [1.0, -2.0, 0.5], 6),
              codec.encode_status(8, 400, [1, -2, 3], [0.0, 6.0, -6.0], 7, 0x01),
              codec.encode_pose(9, [0.0, 1.0, 2.0], [0.1, 0.2, 0.3], 8),
              codec.encode_ping(10, 0xABCDEF),
              codec.encode_pong(11, 1, 2, 50, 150, 1000),
              codec.encode_session(12, 3, NONCE)]
    for i, plain in enumerate(plains):
        signed = a.sign(plain)  # the clock stalls: each frame gets last + 1
        assert len(signed) == codec.SIGNED_FRAME_SIZE == 48
        assert signed == ref_signed(plain, KEY, NONCE, 5, ts + i), MsgType(plain[2]).name
    # the encode_* functions sign the same way
    b = Auth(KEY, link_id=5, nonce=NONCE, clock=fixed_clock(t))
    assert codec.encode_command(7, [1.0, -2.0, 0.5], 6, auth=b) == ref_signed(
        plains[0], KEY, NONCE, 5, ts)


def test_timestamps_strictly_increase_whatever_the_clock():
    now = [1_800_000_000.0]
    a = Auth(KEY, 0, NONCE, clock=lambda: now[0])
    stamps = []
    for step in (0.0, 0.0, -100.0, 5.0, 0.0):
        now[0] += step
        frame = codec.encode_ping(0, 0, auth=a)
        stamps.append(int.from_bytes(frame[32:38], "little"))
    assert all(b > a_ for a_, b in zip(stamps, stamps[1:], strict=False))
    assert a.tx_timestamp == stamps[-1]


# ---- the keyed decoder ---------------------------------------------------------------------
def pair(key_tx=KEY, nonce_tx=NONCE):
    tx = Auth(key_tx, link_id=0, nonce=nonce_tx)
    rx = Auth(KEY, link_id=1, nonce=NONCE)
    return tx, Decoder(rx)


def test_signed_round_trip_and_signature_fields():
    tx, d = pair()
    frames = [codec.encode_command(1, [1.0, 2.0, 3.0], 0, auth=tx),
              codec.encode_status(2, 50, [1, 2, 3], [1.0, 2.0, 3.0], 1, 0, auth=tx)]
    msgs = d.feed(b"".join(frames))
    assert [type(m) for m in msgs] == [codec.Command, codec.Status]
    assert all(m.sig.verified and m.sig.link_id == 0 for m in msgs)
    assert msgs[0].u == (1.0, 2.0, 3.0) and msgs[1].t_ms == 50
    assert msgs[0].sig.timestamp < msgs[1].sig.timestamp
    # without a key: accepted as they come, marked unverified
    plain = Decoder()
    assert [m.sig.verified for m in plain.feed(b"".join(frames))] == [False, False]


def test_rejections_are_counted_by_reason():
    tx, d = pair()
    good = codec.encode_command(1, [0.5, 0.5, 0.5], 0, auth=tx)
    assert len(d.feed(good)) == 1
    assert d.feed(good) == []  # replay
    wrong = bytearray(KEY)
    wrong[0] ^= 1
    evil, _ = pair(key_tx=bytes(wrong))
    assert d.feed(codec.encode_command(2, [6.0, 6.0, 6.0], 0, auth=evil)) == []
    old, _ = pair(nonce_tx=bytes(8))  # right key, another session
    assert d.feed(codec.encode_command(3, [6.0, 6.0, 6.0], 0, auth=old)) == []
    assert d.feed(codec.encode_command(4, [6.0, 6.0, 6.0], 0)) == []  # unsigned
    c = d.counters()
    assert (c["stale"], c["bad_signature"], c["unsigned_rejected"]) == (1, 2, 1)
    assert c["crc_errors"] == c["framing_errors"] == c["invalid"] == 0 and c["frames"] == 1
    (m,) = d.feed(codec.encode_command(5, [0.1, 0.1, 0.1], 0, auth=tx))  # the link goes on
    assert m.seq == 5 and m.sig.verified


def test_every_bit_flip_of_a_signed_frame_is_a_crc_or_framing_error():
    tx, d = pair()
    d.feed(codec.encode_ping(0, 0, auth=tx))
    for bit in range(8 * 48):
        frame = bytearray(codec.encode_status(1, 50, [1, 2, 3], [0.0, 0.0, 0.0], 0, 0, auth=tx))
        frame[bit // 8] ^= 1 << (bit % 8)
        d.clear_counters()
        assert d.feed(bytes(frame)) == []
        (m,) = d.feed(codec.encode_ping(2, 2, auth=tx))
        c = d.counters()
        assert c["crc_errors"] + c["framing_errors"] == 1, bit
        assert c["bad_signature"] == c["stale"] == 0


def test_decode_frame_with_and_without_key():
    tx = Auth(KEY, 0, NONCE)
    frame = codec.encode_command(1, [1.0, 0.0, 0.0], 0, auth=tx)
    assert codec.decode_frame(frame).sig.verified is False
    rx = Auth(KEY, 1, NONCE)
    assert codec.decode_frame(frame, auth=rx).sig.verified is True
    with pytest.raises(ValueError, match="stale"):
        codec.decode_frame(frame, auth=rx)
    with pytest.raises(ValueError, match="unsigned"):
        codec.decode_frame(codec.encode_ping(0, 0), auth=rx)
    with pytest.raises(ValueError, match="48"):
        codec.decode_frame(frame[:40])


def test_handshake_gives_the_pc_the_robot_nonce():
    robot = Auth(KEY, link_id=1)
    nonce = robot.new_session()
    pc = Auth(KEY, link_id=0)
    with pytest.raises(ValueError, match="session"):
        codec.encode_command(0, [0.0, 0.0, 0.0], auth=pc)  # no nonce yet
    robot_rx, pc_rx = Decoder(Auth(KEY, 1, nonce)), Decoder(Auth(KEY, 0))
    (ping,) = robot_rx.feed(codec.encode_ping(0, 1234, auth=pc))
    reply = (codec.encode_pong(0, ping.token, 0, 50, 150, 1000, auth=robot)
             + codec.encode_session(1, ping.token, robot.nonce, robot_rx.counters(), auth=robot))
    pong, session = pc_rx.feed(reply)
    assert session.token == 1234 and session.nonce == nonce and session.sig.verified
    pc.set_nonce(session.nonce)
    pc_rx.auth.set_nonce(session.nonce)
    (cmd,) = robot_rx.feed(codec.encode_command(1, [1.0, 1.0, 1.0], auth=pc))
    assert cmd.sig.verified
    (status,) = pc_rx.feed(codec.encode_status(2, 50, [0, 0, 0], [1.0, 1.0, 1.0], 1, 0,
                                               auth=robot))
    assert status.sig.verified
    # a restarted robot: new nonce; the old session's command is refused
    robot_rx.auth.set_nonce(os.urandom(8))
    assert robot_rx.feed(codec.encode_command(2, [1.0, 1.0, 1.0], auth=pc)) == []
    assert robot_rx.counters()["bad_signature"] == 1


def test_session_reply_starts_the_session_within_the_same_read():
    robot = Auth(KEY, link_id=1)
    nonce = robot.new_session()
    pc = Auth(KEY, link_id=0)
    d = Decoder(pc)
    d.expect_session(77)
    chunk = (codec.encode_status(0, 0, [0, 0, 0], [0.0, 0.0, 0.0], 0, 0, auth=robot)  # too early
             + codec.encode_session(1, 76, bytes(8), auth=robot)  # another PING's: ignored
             + codec.encode_pong(2, 77, 0, 50, 150, 1000, auth=robot)
             + codec.encode_session(3, 77, nonce, auth=robot)
             + codec.encode_status(4, 50, [0, 0, 0], [0.0, 0.0, 0.0], 0, 0, auth=robot))
    msgs = d.feed(chunk)
    assert [type(m).__name__ for m in msgs] == ["Session", "Pong", "Session", "Status"]
    assert pc.nonce == nonce and msgs[-1].sig.verified
    assert d.counters()["bad_signature"] == 1  # the STATUS before the session
    d.feed(codec.encode_session(5, 77, bytes(8), auth=robot))  # a replayed/forged reply later
    assert pc.nonce == nonce  # no longer expected: the session stays


def test_auth_checks_its_arguments():
    with pytest.raises(ValueError, match="32"):
        Auth(b"short")
    with pytest.raises(ValueError, match="nonce"):
        Auth(KEY).set_nonce(b"123")
    assert "00010203" not in repr(Auth(KEY, nonce=NONCE))


# ---- key files ---------------------------------------------------------------------------
def test_generated_key_file_is_private_and_loads(tmp_path):
    path = keys.generate_key_file(tmp_path / "robot.key")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    key = keys.load_key(path)
    assert len(key) == 32 and key != bytes(32)
    assert keys.load_key(keys.generate_key_file(tmp_path / "other.key")) != key
    with pytest.raises(keys.KeyFileError, match="exists"):
        keys.generate_key_file(path)
    assert keys.load_key(path) == key  # untouched
    keys.generate_key_file(path, overwrite=True)
    assert keys.load_key(path) != key
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp left


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o660, 0o620, 0o644])
def test_key_readable_or_writable_by_others_is_refused(tmp_path, mode):
    path = keys.generate_key_file(tmp_path / "k")
    os.chmod(path, mode)
    with pytest.raises(keys.KeyFileError, match=r"group/others.*chmod 600") as exc:
        keys.load_key(path)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("size", [0, 16, 31, 33, 64])
def test_key_of_the_wrong_size_is_refused(tmp_path, size):
    path = tmp_path / "k"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, os.urandom(size))
    os.close(fd)
    with pytest.raises(keys.KeyFileError, match="exactly 32") as exc:
        keys.load_key(path)
    assert "\n" not in str(exc.value)


def test_missing_key_file_is_a_one_line_error(tmp_path):
    with pytest.raises(keys.KeyFileError, match="cannot open") as exc:
        keys.load_key(tmp_path / "nope")
    assert "\n" not in str(exc.value)


def _fifo(tmp_path):
    path = tmp_path / "k.fifo"
    os.mkfifo(path, 0o600)
    return path


def _symlink(tmp_path):
    target = keys.generate_key_file(tmp_path / "real.key")
    link = tmp_path / "link.key"
    link.symlink_to(target)
    return link


def _open_dir(tmp_path):
    d = tmp_path / "shared"
    d.mkdir()
    path = keys.generate_key_file(d / "k.key")
    d.chmod(0o777)
    return path


# what load_key and the host firmware refuse, beyond mode and size (issue 23, item 8)
BAD_KEY_FILES = [(_fifo, "not a regular file"), (_symlink, "symbolic link"),
                 (_open_dir, "writable by group or others")]


@pytest.mark.parametrize(("make", "why"), BAD_KEY_FILES)
def test_fifo_symlink_and_open_directory_are_refused_at_once(tmp_path, make, why):
    path = make(tmp_path)
    with pytest.raises(keys.KeyFileError, match=why) as exc:  # a FIFO must not hang it
        keys.load_key(path)
    assert "\n" not in str(exc.value)


def test_keygen_never_replaces_a_file_or_follows_a_link(tmp_path):
    other = tmp_path / "victim"
    other.write_bytes(b"not a key")
    link = tmp_path / "new.key"
    link.symlink_to(other)
    with pytest.raises(keys.KeyFileError, match="exists"):
        keys.generate_key_file(link)  # O_EXCL | O_NOFOLLOW: the link's target untouched
    assert other.read_bytes() == b"not a key"
