"""Link framing, CRC and decoder (C core via omnimpc._link) against independent references.

References written here from docs/protocol.md, not from link.c: a bitwise
CRC-16/MCRF4XX from its polynomial (checked against the catalogue value
0x6F91), CRC_EXTRA values recomputed from the schema strings of the
document, and frames laid out with ``struct`` from the document's tables.
Also: the pty transport, encoder odometry and the fault injector.
"""

import math
import os
import random
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from linkkit import crc_bitwise
from omnimpc import TABLE_I, InputError
from omnimpc.experiments.setup import ROBOT
from omnimpc.link import codec
from omnimpc.link.codec import Decoder, MsgType
from omnimpc.link.faults import FaultConfig, FaultInjector
from omnimpc.link.odometry import EncoderOdometry
from omnimpc.link.transport import SerialTransport, open_pty
from omnimpc.model import integrate_pose
from omnimpc.plant import Plant

DOC = Path(__file__).resolve().parent.parent / "docs" / "protocol.md"


# ---- independent references ------------------------------------------------
def doc_types() -> dict:
    """name -> (code, extra, schema) from the table in docs/protocol.md."""
    rows = re.findall(r"^(\w+)\s+0x([0-9A-F]{2})\s+0x([0-9A-F]{2})\s+(omnimpc-link/3 .+)$",
                      DOC.read_text(encoding="utf-8"), flags=re.M)
    return {name: (int(code, 16), int(extra, 16), schema.strip())
            for name, code, extra, schema in rows}


TYPES = doc_types()
EXTRA = {code: extra for code, extra, _ in TYPES.values()}


def ref_frame(code: int, seq: int, payload: bytes) -> bytes:
    """A frame by the document: markers, type, seq, payload, CRC over 2..29 + CRC_EXTRA."""
    assert len(payload) == 25
    body = bytes([code]) + struct.pack("<H", seq) + payload
    crc = crc_bitwise(bytes([EXTRA[code]]), crc_bitwise(body))
    return b"\xfd\x4f" + body + struct.pack("<H", crc)


def ref_valid(window: bytes) -> bool:
    """Would the document accept these 32 bytes (markers, type, CRC)?"""
    return (len(window) == 32 and window[:2] == b"\xfd\x4f" and window[2] in EXTRA
            and crc_bitwise(bytes([EXTRA[window[2]]]), crc_bitwise(window[2:30]))
            == struct.unpack("<H", window[30:])[0])


# one sample of each type: (encoded by the codec, laid out by the document, expected fields)
def samples():
    c = MsgType
    out = [
        (codec.encode_command(7, [1.2344, -5.9996, 0.0], status_seq=6, status_t_ms=2**32 + 150),
         ref_frame(c.COMMAND, 7, struct.pack("<3hHBI12x", 1234, -6000, 0, 6, 1, 150)),
         {"seq": 7, "u": (1.234, -6.0, 0.0), "u_mV": (1234, -6000, 0), "status_seq": 6,
          "flags": 1, "status_t_ms": 150}),
        (codec.encode_ping(65535, 0xDEADBEEF),
         ref_frame(c.PING, 65535, struct.pack("<I21x", 0xDEADBEEF)),
         {"seq": 65535, "token": 0xDEADBEEF}),
        (codec.encode_status(300, 12345678, [-5, 2**31 - 1, -2**31], [6.0, -6.0, 0.001],
                             299, 0x15),
         ref_frame(c.STATUS, 300, struct.pack("<I3i3hHB", 12345678, -5, 2**31 - 1, -2**31,
                                               6000, -6000, 1, 299, 0x15)),
         {"seq": 300, "t_ms": 12345678, "counts": (-5, 2**31 - 1, -2**31),
          "u_mV": (6000, -6000, 1), "cmd_seq": 299, "flags": 0x15}),
        (codec.encode_pong(1, 42, 999, 50, 150, 38912,
                           {"frames": 70000, "crc_errors": 3, "framing_errors": 2,
                            "seq_lost": 1}),
         ref_frame(c.PONG, 1, struct.pack("<IIBHHIHHHH", 42, 999, 3, 50, 150, 38912,
                                           70000 % 65536, 3, 2, 1)),
         {"seq": 1, "token": 42, "t_ms": 999, "version": 3, "period_ms": 50,
          "watchdog_ms": 150, "counts_per_rev": 38912, "rx_frames": 70000 % 65536,
          "rx_crc_errors": 3, "rx_framing_errors": 2, "rx_lost": 1}),
        (codec.encode_pose(2, [1.0, -0.25, 2 * math.pi], [0.5, 0.0, -1.5], 300),
         ref_frame(c.POSE, 2, struct.pack("<3f3fB", 1.0, -0.25, 2 * math.pi, 0.5, 0.0, -1.5,
                                          300 % 256)),
         {"seq": 2, "pose": (1.0, -0.25, float(np.float32(2 * math.pi))),
          "twist": (0.5, 0.0, -1.5), "tick": 300 % 256}),
        (codec.encode_session(3, 0xCAFEBABE, bytes(range(1, 9)),
                              {"bad_signature": 70001, "stale": 2, "unsigned_rejected": 3,
                               "late": 65537}),
         ref_frame(c.SESSION, 3, struct.pack("<I8sHHHH5x", 0xCAFEBABE, bytes(range(1, 9)),
                                             70001 % 65536, 2, 3, 65537 % 65536)),
         {"seq": 3, "token": 0xCAFEBABE, "nonce": bytes(range(1, 9)),
          "rx_bad_signature": 70001 % 65536, "rx_stale": 2, "rx_unsigned": 3, "rx_late": 1}),
        # onboard mode: 0.1 mm/s and 1 mrad/s, half away from zero, the last row held
        (codec.encode_reference(4, [[0.30004, -0.12345, 1.2345], [-3.2767, 3.2767, -32.767]],
                                status_seq=0xA1B2, status_t_ms=0x0C0D0E0F),
         ref_frame(c.REFERENCE, 4, struct.pack("<9hHIB", 3000, -1235, 1235, -32767, 32767,
                                               -32767, -32767, 32767, -32767, 0xA1B2,
                                               0x0C0D0E0F, 1)),
         {"seq": 4, "raw": (3000, -1235, 1235, *(-32767, 32767, -32767) * 2), "flags": 1,
          "status_seq": 0xA1B2, "status_t_ms": 0x0C0D0E0F}),
    ]
    return out


SAMPLES = samples()


def check_fields(msg, want: dict) -> None:
    for key, value in want.items():
        assert getattr(msg, key) == value, key


# ---- CRC and type table ----------------------------------------------------
def test_crc_check_value():
    assert crc_bitwise(b"123456789") == 0x6F91
    assert codec.crc16(b"123456789") == 0x6F91
    assert codec.crc16(b"6789", crc=codec.crc16(b"12345")) == 0x6F91


@given(st.binary(max_size=200))
def test_crc_matches_bitwise_definition(data):
    assert codec.crc16(data) == crc_bitwise(data)


def test_type_table_matches_document():
    assert set(TYPES) == {t.name for t in MsgType}
    for name, (code, extra, schema) in TYPES.items():
        assert MsgType[name] == code
        assert codec.schema(code) == schema
        c = crc_bitwise(schema.encode("ascii"))
        assert extra == (c & 0xFF) ^ (c >> 8) == codec.crc_extra(code), name
    codes = [t.value for t in MsgType]
    for i, a in enumerate(codes):  # any 3 bit flips leave the type invalid or unchanged
        for b in codes[:i]:
            assert bin(a ^ b).count("1") >= 4


# ---- layout and round trips -----------------------------------------------
@pytest.mark.parametrize("encoded,reference,want", SAMPLES, ids=[t.name for t in MsgType])
def test_encoders_follow_the_document_byte_by_byte(encoded, reference, want):
    assert len(encoded) == codec.FRAME_SIZE == 32
    assert encoded == reference
    assert ref_valid(encoded)


@pytest.mark.parametrize("encoded,reference,want", SAMPLES, ids=[t.name for t in MsgType])
def test_round_trip_every_type(encoded, reference, want):
    d = Decoder()
    (msg,) = d.feed(encoded)
    check_fields(msg, want)
    check_fields(codec.decode_frame(encoded), want)
    c = d.counters()
    assert c["frames"] == 1 and c["crc_errors"] == c["framing_errors"] == 0


# ---- corruption ---------------------------------------------------------------
@pytest.mark.parametrize("encoded,reference,want", SAMPLES, ids=[t.name for t in MsgType])
def test_every_single_bit_flip_is_rejected_and_counted_once(encoded, reference, want):
    nxt = codec.encode_ping(4242, 1)
    for bit in range(256):
        bad = bytearray(encoded)
        bad[bit // 8] ^= 1 << (bit % 8)
        assert not ref_valid(bytes(bad))
        with pytest.raises(ValueError, match="rejected"):
            codec.decode_frame(bytes(bad))
        d = Decoder()
        assert d.feed(bytes(bad)) == []
        (msg,) = d.feed(nxt)  # and the stream goes on
        assert msg.seq == 4242
        c = d.counters()
        assert c["crc_errors"] + c["framing_errors"] == 1, bit
        if bit >= 24:  # markers and type intact: only the CRC can catch it, and does
            assert c["crc_errors"] == 1


@pytest.mark.parametrize("encoded,reference,want", SAMPLES, ids=[t.name for t in MsgType])
def test_every_truncation_is_rejected(encoded, reference, want):
    nxt = codec.encode_status(9, 450, [1, 2, 3], [0.0, 0.0, 0.0], 8, 0)
    for k in range(32):
        d = Decoder()
        assert d.feed(encoded[:k]) == []
        msgs = d.feed(nxt)
        assert [m.seq for m in msgs] == [9], k


def test_consecutive_damaged_headers_count_once_each():
    a, b = bytearray(codec.encode_ping(1, 1)), bytearray(codec.encode_ping(2, 2))
    a[0] ^= 0x01  # start marker
    b[2] ^= 0x40  # type
    d = Decoder()
    msgs = d.feed(codec.encode_ping(0, 0) + bytes(a + b) + codec.encode_ping(3, 3))
    assert [m.seq for m in msgs] == [0, 3]
    c = d.counters()
    assert (c["framing_errors"], c["crc_errors"], c["seq_lost"]) == (2, 0, 2)


def test_invalid_payload_with_good_crc_is_counted_not_delivered():
    frame = ref_frame(MsgType.PING, 5, struct.pack("<I20xB", 1, 1))  # a reserved byte set
    d = Decoder()
    assert d.feed(frame) == []
    c = d.counters()
    assert c["invalid"] == 1 and c["crc_errors"] == 0 and c["frames"] == 0
    nan_pose = ref_frame(MsgType.POSE, 6, struct.pack("<3f3fB", 0, math.nan, 0, 0, 0, 0, 0))
    assert d.feed(nan_pose) == [] and d.counters()["invalid"] == 2


def test_random_stream_yields_only_frames_valid_by_the_document():
    """Garbage rich in marker bytes, with real frames and single-bit-flipped copies spliced in."""
    rng = random.Random(2024)
    stream, sent = bytearray(), []
    alphabet = [0xFD, 0x4F, *[t.value for t in MsgType]]
    for i in range(3000):
        for _ in range(rng.randrange(40)):
            stream.append(rng.choice(alphabet) if rng.random() < 0.5 else rng.randrange(256))
        frame = codec.encode_status(i, 50 * i, [rng.randrange(-9999, 9999)] * 3,
                                    [0.0, 0.0, 0.0], 0, 0)
        if rng.random() < 0.3:  # a corrupted copy first: must never come out
            bad = bytearray(frame)
            bit = rng.randrange(256)
            bad[bit // 8] ^= 1 << (bit % 8)
            stream += bad
        stream += frame
        sent.append(frame)
    d = Decoder()
    got = d.feed(bytes(stream))
    valid_windows = {bytes(stream[i:i + 32]) for i in range(len(stream) - 31)
                     if stream[i] == 0xFD and ref_valid(bytes(stream[i:i + 32]))}
    assert all(isinstance(m, codec.Status) for m in got)
    delivered = [codec.encode_status(m.seq, m.t_ms, m.counts, m.u, m.cmd_seq, m.flags)
                 for m in got]
    assert all(w in valid_windows for w in delivered)  # each one a window the document accepts
    assert delivered == sent  # every real frame, nothing else
    assert d.counters()["crc_errors"] > 500


def test_decoder_counts_drops_and_sequence():
    d = Decoder()
    frames = {s: codec.encode_ping(s, s) for s in (65534, 65535, 0, 1, 4, 5, 5, 2, 3)}
    for s in (65534, 65535, 0, 1, 4, 5):
        d.feed(frames[s])
    d.feed(frames[5])  # duplicate
    c = d.counters()
    assert (c["seq_lost"], c["seq_gaps"], c["seq_backwards"]) == (2, 1, 1)
    d.clear_counters()
    assert d.next_seq == 6 and d.counters()["frames"] == 0
    bad = bytearray(codec.encode_ping(6, 0))
    bad[10] ^= 0x10
    d.feed(bytes(bad))
    assert d.counters()["crc_errors"] == 1
    assert d.counters(at_last_frame=True)["crc_errors"] == 0  # after the last good frame
    d.clear_counters()  # restarts at the last good frame: the error after it stays counted
    assert d.counters()["crc_errors"] == 1
    d.feed(codec.encode_ping(7, 0))
    assert d.counters()["seq_lost"] == 1 and d.counters()["frames"] == 1


# ---- property tests ----------------------------------------------------------
u16 = st.integers(0, 65535)
volts = st.floats(-32.767, 32.767, allow_nan=False)
f32 = st.floats(-1e6, 1e6, allow_nan=False, width=32)


@given(u16, st.tuples(volts, volts, volts), u16, st.booleans())
def test_command_round_trip(seq, u, status_seq, enable):
    (m,) = Decoder().feed(codec.encode_command(seq, u, status_seq, enable))
    assert m.seq == seq and m.status_seq == status_seq and m.flags == int(enable)
    assert m.u_mV == tuple(codec.volts_to_mV(v) for v in u)
    assert all(abs(a - b) <= 0.0005 + 1e-12 for a, b in zip(m.u, u, strict=True))


@given(u16, st.integers(0, 2**32 - 1), st.lists(st.integers(-2**31, 2**31 - 1), min_size=3,
                                                 max_size=3),
       st.tuples(volts, volts, volts), u16, st.integers(0, 0x1F))
def test_status_round_trip(seq, t_ms, counts, u, cmd_seq, flags):
    frame = codec.encode_status(seq, t_ms, counts, u, cmd_seq, flags)
    (m,) = Decoder().feed(frame)
    assert (m.seq, m.t_ms, m.counts, m.cmd_seq, m.flags) == (seq, t_ms, tuple(counts), cmd_seq,
                                                            flags)
    assert frame == ref_frame(MsgType.STATUS, seq, struct.pack(
        "<I3i3hHB", t_ms, *counts, *(codec.volts_to_mV(v) for v in u), cmd_seq, flags))


@given(u16, st.tuples(f32, f32, f32), st.tuples(f32, f32, f32), st.integers(0, 255))
def test_pose_round_trip(seq, pose, twist, tick):
    (m,) = Decoder().feed(codec.encode_pose(seq, pose, twist, tick))
    assert m.pose == pose and m.twist == twist and m.tick == tick  # float32 values exact


@given(u16, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1), u16, u16,
       st.integers(0, 2**32 - 1), st.lists(u16, min_size=4, max_size=4))
def test_pong_round_trip(seq, token, t_ms, period, wd, cpr, rx):
    names = ("frames", "crc_errors", "framing_errors", "seq_lost")
    (m,) = Decoder().feed(codec.encode_pong(seq, token, t_ms, period, wd, cpr,
                                            dict(zip(names, rx, strict=True))))
    assert (m.token, m.t_ms, m.period_ms, m.watchdog_ms, m.counts_per_rev) == (
        token, t_ms, period, wd, cpr)
    assert (m.rx_frames, m.rx_crc_errors, m.rx_framing_errors, m.rx_lost) == tuple(rx)


@given(st.binary(max_size=300), u16, st.integers(0, 2**32 - 1))
def test_resynchronises_after_any_garbage(garbage, seq, token):
    d = Decoder()
    msgs = d.feed(garbage + codec.encode_ping(seq, token) + codec.encode_ping(seq + 1, 0))
    assert [(m.seq, getattr(m, "token", None)) for m in msgs[-2:]] == [
        (seq, token), ((seq + 1) & 0xFFFF, 0)]


@settings(max_examples=50)
@given(st.lists(st.integers(1, 70), min_size=1, max_size=60), st.randoms(use_true_random=False))
def test_chunking_does_not_change_the_result(cuts, rnd):
    stream = b"".join(bytes(rnd.randrange(256) for _ in range(rnd.randrange(20)))
                      + codec.encode_ping(i, i) for i in range(20))
    whole = Decoder()
    a = whole.feed(stream)
    parts, pos, i = Decoder(), 0, 0
    b = []
    while pos < len(stream):
        n = cuts[i % len(cuts)]
        b += parts.feed(stream[pos:pos + n])
        pos, i = pos + n, i + 1
    assert a == b and whole.counters() == parts.counters()


# ---- what is never sent ----------------------------------------------------------
def test_nan_inf_and_out_of_range_are_never_encoded():
    with pytest.raises(InputError, match=r"u\[1\].*not finite"):
        codec.encode_command(0, [0.0, math.nan, 0.0])
    with pytest.raises(InputError, match=r"u\[2\]"):
        codec.encode_command(0, [0.0, 0.0, -math.inf])
    with pytest.raises(ValueError, match=r"u\[0\] = 40\.0 V"):
        codec.encode_command(0, [40.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"pose\[1\]"):
        codec.encode_pose(0, [0.0, math.nan, 0.0], [0.0, 0.0, 0.0], 0)
    with pytest.raises(ValueError, match=r"token = 4294967296"):
        codec.encode_pong(0, 2**32, 0, 50, 150, 1000)
    with pytest.raises(ValueError, match=r"flags = 32: reserved"):
        codec.encode_status(0, 0, [0, 0, 0], [0.0, 0.0, 0.0], 0, 0x20)
    with pytest.raises(InputError, match="3 motor voltages"):
        codec.encode_command(0, [1.0, 2.0])
    assert codec.volts_to_mV(0.0015) == 2 and codec.volts_to_mV(-0.0025) == -3  # half away
    assert codec.quantize_voltages([1.23456, -0.0004, 6.0]) == (1.235, 0.0, 6.0)


def test_seq_counter_wraps():
    s = codec.SeqCounter(65534)
    assert [s.next() for _ in range(3)] == [65534, 65535, 0]


# ---- transport, odometry, faults ----------------------------------------------------
def test_pty_carries_every_byte_value_both_ways():
    master, path = open_pty()
    port = SerialTransport(path)
    try:
        data = bytes(range(256)) * 4
        master.write(data)
        got = b""
        while len(got) < len(data):
            chunk = port.read(1.0)
            assert chunk, "pty delivered nothing"
            got += chunk
        assert got == data
        port.write(data)
        got = b""
        while len(got) < len(data):
            got += master.read(1.0)
        assert got == data  # raw mode: no echo, no CR/LF translation
        assert master.read(0.05) == b""
    finally:
        port.close()
        master.close()


def test_odometry_reproduces_the_plant_encoders_exactly():
    plant = Plant(TABLE_I, ROBOT)
    plant.reset()
    q = 2 * math.pi / ROBOT.encoder_cpr

    def counts():
        return [math.floor(a / q) for a in plant.wheel_angle]

    odo = EncoderOdometry(TABLE_I, ROBOT.encoder_cpr)
    odo.start(0, counts())
    pose = np.zeros(3)
    rng = np.random.default_rng(1)
    for k in range(1, 60):
        m = plant.step(rng.uniform(-6, 6, 3))
        assert odo.update(50 * k, counts())
        pose = integrate_pose(pose, m.x, TABLE_I.T_s)  # what run_closed_loop does
        np.testing.assert_array_equal(odo.x, m.x)
        np.testing.assert_array_equal(odo.pose, pose)
    # a lost status: the next one covers both periods, no motion is lost
    odo_before, true_before = odo.pose.copy(), plant.pose.copy()
    plant.step([3.0, 3.0, 3.0])
    plant.step([3.0, 3.0, 3.0])
    assert odo.update(50 * 61, counts()) and odo.periods == 61
    assert not odo.update(50 * 61, counts())  # a repeat changes nothing
    turned_odo, turned = odo.pose[2] - odo_before[2], plant.pose[2] - true_before[2]
    assert abs(turned) > 0.05 and abs(turned_odo - turned) < 1e-3 * abs(turned) + 1e-3


def test_fault_injector_is_seeded_and_counts_what_it_did(tmp_path):
    frames = [codec.encode_ping(i, i) for i in range(2000)]
    cfg = FaultConfig(drop=0.05, corrupt=0.05, delay=0.01, seed=3)
    runs = []
    for i in range(2):
        inj = FaultInjector(cfg, tmp_path / f"f{i}.csv")
        runs.append([inj.outgoing(f, 1.0) for f in frames])
        inj.close()
    assert runs[0] == runs[1]
    assert (tmp_path / "f0.csv").read_text() == (tmp_path / "f1.csv").read_text()
    out = runs[0]
    dropped = sum(f is None for f, _ in out)
    corrupted = sum(f is not None and f != frames[i] for i, (f, _) in enumerate(out))
    assert dropped == inj.counts["dropped"] and corrupted == inj.counts["corrupted"]
    assert 50 < dropped < 160 and 50 < corrupted < 160
    assert all(t == pytest.approx(1.01) for f, t in out if f is not None)
    d = Decoder()
    d.feed(b"".join(f for f, _ in out if f is not None))
    c = d.counters()
    assert c["seq_lost"] == dropped + corrupted
    assert c["crc_errors"] + c["framing_errors"] == corrupted
    with pytest.raises(ValueError, match="drop"):
        FaultConfig(drop=1.5)


def test_bad_pty_path_is_a_clear_error():
    from omnimpc.link.transport import LinkError

    with pytest.raises(LinkError, match="cannot open"):
        SerialTransport(os.path.join("/nonexistent", "tty"))


# ---- the shared vectors of version 3 (tests/link_vectors.py, core/tests/link_vectors.h) --
def test_shared_vectors_are_the_documents_and_the_codec_makes_them():
    import link_vectors as lv

    # the header C checks link.c against is exactly the independent derivation
    assert lv.HEADER.read_text(encoding="ascii") == lv.header_text()
    want = dict(lv.vectors())
    c, r = lv.COMMAND_FIELDS, lv.REFERENCE_FIELDS
    assert codec.encode_command(7, [v / 1000 for v in c["u_mV"]], c["status_seq"],
                                status_t_ms=c["status_t_ms"]) == want["command"]
    rows = [[row[0] * 1e-4, row[1] * 1e-4, row[2] * 1e-3] for row in r["xbar"]]
    assert codec.encode_reference(4, rows, status_seq=r["status_seq"],
                                  status_t_ms=r["status_t_ms"]) == want["reference"]
    ts = lv.TIMESTAMP
    # a clock 0.4 of a 10 us unit past ts: the timestamp is truncated to ts whatever the
    # round-off (a double near 1.4e9 s resolves 2.4e-7 s, 0.024 of a unit)
    pc = codec.Auth(lv.KEY, link_id=lv.LINK_PC, nonce=lv.NONCE,
                    clock=lambda: codec._EPOCH_2015 + (ts + 0.4) / 100_000.0)
    signed_cmd = codec.encode_command(7, [v / 1000 for v in c["u_mV"]], c["status_seq"],
                                      auth=pc, status_t_ms=c["status_t_ms"])
    assert signed_cmd == want["command_signed"]
    assert codec.encode_reference(4, rows, auth=pc, status_seq=r["status_seq"],
                                  status_t_ms=r["status_t_ms"]) == want["reference_signed"]
    robot = codec.Auth(lv.KEY, link_id=1, nonce=lv.NONCE)
    m = codec.decode_frame(want["command_signed"], auth=robot)
    assert m.status_t_ms == 150 and m.sig.verified and m.sig.timestamp == ts
