"""Signing end to end: the emulator with a key against an attacker, and the tools with --key.

The scripted-clock test feeds the emulator, in every period, its supervisor's
signed command plus an attacker's: an unsigned command, one signed with a
wrong key, a bit-flipped copy, and replays of the supervisor's own commands;
the emulator's per-period log says what it applied.  The process tests run
``robot-sim --key`` with ``link-test --key`` and ``run --key`` over a pty, and
the keyed square with a real attacker process writing to the robot's pty.
"""

import csv
import json
import os
import random
import select
import subprocess
import sys

import numpy as np

from linkkit import ScriptedLink, stop_process
from omnimpc import TABLE_I
from omnimpc.link import codec, keys
from omnimpc.link.emulator import RobotEmulator

T = TABLE_I.T_s


def read_rows(path):
    """Rows of a CSV log as floats."""
    with open(path, newline="", encoding="utf-8") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


PY = [sys.executable, "-m", "omnimpc.cli"]
KEY = bytes(range(100, 132))
EVIL = (6.0, 6.0, 6.0)


def attack_inbox(pc, evil, us, rng):
    """Per period k: the supervisor's command k, then the attacker's frames."""
    inbox, genuine = [], []
    for k, u in enumerate(us):
        good = codec.encode_command(k, u, status_seq=2 * k, auth=pc, status_t_ms=50 * k)
        genuine.append(good)
        flipped = bytearray(good)
        bit = rng.randrange(8 * len(good))
        flipped[bit // 8] ^= 1 << (bit % 8)
        inbox += [(k * T + 0.005, good),
                  (k * T + 0.010, codec.encode_command(1000 + k, EVIL)),  # unsigned
                  (k * T + 0.012, codec.encode_command(2000 + k, EVIL, auth=evil)),  # wrong key
                  (k * T + 0.014, bytes(flipped)),
                  (k * T + 0.016, good)]  # replayed at once
        if k:
            inbox.append((k * T + 0.018, genuine[k - 1]))  # and the previous one
    return inbox


def test_keyed_robot_applies_only_its_supervisor_commands(tmp_path):
    rng = random.Random(14)
    us = [tuple(rng.uniform(-2, 2) for _ in range(3)) for _ in range(30)]
    link = ScriptedLink([])
    emu = RobotEmulator(link, log_path=tmp_path / "emu.csv", clock=link.clock, key=KEY)
    pc = codec.Auth(KEY, link_id=0, nonce=emu.auth.nonce)  # as after the handshake
    wrong = bytearray(KEY)
    wrong[5] ^= 0x10
    evil = codec.Auth(bytes(wrong), link_id=0, nonce=emu.auth.nonce)
    link.inbox = sorted(attack_inbox(pc, evil, us, rng))
    emu.run(duration=len(us) * T)
    rows = read_rows(tmp_path / "emu.csv")
    assert len(rows) >= len(us)
    for r in rows[:len(us)]:
        k = int(r["tick"])
        assert (r["u1"], r["u2"], r["u3"]) == codec.quantize_voltages(us[k]), k
        assert r["cmd_seq"] == k and r["fresh"] == 1
    c = emu.decoder.counters()
    n = len(us)
    assert c["frames"] == n  # the supervisor's commands, nothing else
    assert (c["unsigned_rejected"], c["bad_signature"], c["stale"]) == (n, n, 2 * n - 1)
    assert c["crc_errors"] + c["framing_errors"] == n  # the bit flips
    # everything the robot sent is signed in its session and verifies at the PC
    pc_rx = codec.Decoder(codec.Auth(KEY, link_id=0, nonce=emu.auth.nonce))
    sent = b"".join(d for _, d in link.sent)
    msgs = pc_rx.feed(sent)
    assert msgs and all(m.sig is not None and m.sig.verified for m in msgs)
    assert pc_rx.counters()["frames"] == len(msgs) and len(sent) == 48 * len(msgs)


def test_unkeyed_robot_obeys_the_attacker(tmp_path):
    """The same attack without a key: an attacker who answers each STATUS before the
    supervisor (it heard the STATUS too) is obeyed; the supervisor's command, answering a
    STATUS already answered, is not (docs/protocol.md sec. 6 "Freshness"), and one that
    names no recent STATUS never is."""
    rng = random.Random(14)
    us = [tuple(rng.uniform(-2, 2) for _ in range(3)) for _ in range(10)]
    inbox = [(k * T + 0.005, codec.encode_command(k, u, status_seq=2 * k, status_t_ms=50 * k))
             for k, u in enumerate(us)]
    inbox += [(k * T + 0.003, codec.encode_command(1000 + k, EVIL, status_t_ms=50 * k))
              for k in range(len(us))]
    inbox += [(k * T + 0.010, codec.encode_command(2000 + k, EVIL)) for k in range(1, len(us))]
    link = ScriptedLink(inbox)
    emu = RobotEmulator(link, log_path=tmp_path / "emu.csv", clock=link.clock)
    summary = emu.run(duration=len(us) * T)
    rows = read_rows(tmp_path / "emu.csv")[:len(us)]
    assert all((r["u1"], r["u2"], r["u3"]) == EVIL and 1000 <= r["cmd_seq"] < 2000
               for r in rows)
    assert summary["late"] == 2 * len(us) - 1  # the supervisor's, and the stale ones


def test_new_emulator_is_a_new_session():
    a = RobotEmulator(ScriptedLink([]), key=KEY)
    b = RobotEmulator(ScriptedLink([]), key=KEY)
    assert a.auth.nonce != b.auth.nonce and len(a.auth.nonce) == 8


# ---- processes over a pty -------------------------------------------------------------------
def start_robot(tmp_path, *args):
    err = open(tmp_path / "emu.err", "w")  # noqa: SIM115
    emu = subprocess.Popen([*PY, "robot-sim", "--port", "pty", "--duration", "60",
                            "--log", str(tmp_path / "emu.csv"), *args],
                           stdout=subprocess.PIPE, stderr=err, text=True)
    ready, _, _ = select.select([emu.stdout], [], [], 30)
    assert ready, "robot-sim printed no pty path"
    return emu, emu.stdout.readline().strip(), err


def stop(emu, err):
    stop_process(emu, err)


def test_tools_with_a_key_over_a_pty(tmp_path):
    key = tmp_path / "robot.key"
    out = subprocess.run([*PY, "keygen", "--out", str(key)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert os.stat(key).st_mode & 0o777 == 0o600 and len(keys.load_key(key)) == 32
    emu, port, err = start_robot(tmp_path, "--key", str(key))
    try:
        # --timeout: a hang guard, a PONG counts however late it comes (a loaded machine)
        lt = subprocess.run([*PY, "link-test", "--port", port, "--count", "10", "--json",
                             "--timeout", "30", "--key", str(key)], capture_output=True,
                            text=True, timeout=120)
        assert lt.returncode == 0, lt.stderr
        assert "unauthenticated" not in lt.stderr
        rep = json.loads(lt.stdout)
        assert rep["answered"] == rep["pings"] == 10 and rep["lost"] == 0
        pc = rep["pc_decoder"]
        assert pc["crc_errors"] == pc["framing_errors"] == pc["unsigned_rejected"] == 0
        # without the key: refused unless --insecure, and then the keyed robot does not
        # answer, and the PC says why (docs/protocol.md section 9)
        bare = subprocess.run([*PY, "link-test", "--port", port, "--count", "3", "--timeout",
                               "0.2"], capture_output=True, text=True, timeout=60)
        assert bare.returncode == 2 and "--insecure" in bare.stderr, bare.stderr
        bare = subprocess.run([*PY, "link-test", "--port", port, "--count", "3", "--timeout",
                               "0.2", "--insecure"], capture_output=True, text=True, timeout=60)
        assert bare.returncode == 3 and "unauthenticated" in bare.stderr
        assert "signs its frames (it has a key)" in bare.stderr, bare.stderr
        # the supervisor drives it with signed commands for 4 s (80 periods; 10 driven on a
        # fresh command are asked: room for what a loaded machine costs)
        run = subprocess.run([*PY, "run", "--port", port, "--key", str(key), "--duration", "4",
                              "--quiet", "--connect-timeout", "30", "--summary",
                              str(tmp_path / "run.json")],
                             capture_output=True, text=True, timeout=120)
        assert run.returncode in (0, 1), run.stderr  # 1: the square is not done in 4 s
        summary = json.loads((tmp_path / "run.json").read_text())
        assert summary["link"]["bad_signature"] == 0 and summary["link"]["stale"] == 0
    finally:
        stop(emu, err)
    rows = read_rows(tmp_path / "emu.csv")
    driven = [r for r in rows if r["enabled"] == 1 and r["fresh"] == 1]
    assert len(driven) >= 10 and np.all([abs(r["u1"]) + abs(r["u2"]) > 0 for r in driven[5:]])


def test_a_key_file_others_can_read_is_refused(tmp_path):
    key = keys.generate_key_file(tmp_path / "k")
    os.chmod(key, 0o644)
    out = subprocess.run([*PY, "link-test", "--port", "/dev/null", "--key", str(key)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and "chmod 600" in out.stderr  # bad input
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1


ATTACKER = r"""
import json, os, random, sys, time
from omnimpc.link import codec
port, key, seconds = sys.argv[1], bytes.fromhex(sys.argv[2]), float(sys.argv[3])
rng = random.Random(11)
wrong = bytearray(key); wrong[0] ^= 0x80
forger = codec.Auth(bytes(wrong), 0, os.urandom(8))      # a wrong key
recorder = codec.Auth(key, 0, os.urandom(8))             # right key, an earlier session
fd = os.open(port, os.O_WRONLY | os.O_NOCTTY)
sent = {"unsigned": 0, "wrong_key": 0, "old_session": 0, "bit_flipped": 0}
end, i = time.monotonic() + seconds, 0
while time.monotonic() < end:
    u = (5.5, -5.5, 5.5)
    old = recorder.sign(codec.encode_command(41000 + i, u))
    flipped = bytearray(old)
    bit = rng.randrange(8 * len(old))
    flipped[bit // 8] ^= 1 << (bit % 8)
    for name, frame in (("unsigned", codec.encode_command(40000 + i, u)),
                        ("wrong_key", codec.encode_command(42000 + i, u, auth=forger)),
                        ("old_session", old), ("bit_flipped", bytes(flipped))):
        os.write(fd, frame)  # one write per frame: a tty write is not interleaved
        sent[name] += 1
    i += 1
    time.sleep(0.02)
os.close(fd)
print(json.dumps(sent))
"""


def test_keyed_square_completes_under_attack(tmp_path):
    """A second writer on the robot's pty for 20 s of the square: unsigned commands, commands
    signed with a wrong key, a recording of an earlier session, bit-flipped copies."""
    key = keys.generate_key_file(tmp_path / "robot.key")
    emu, port, err = start_robot(tmp_path, "--key", str(key), "--summary",
                                 str(tmp_path / "emu.json"))
    try:
        sup = subprocess.Popen([*PY, "run", "--port", port, "--key", str(key), "--quiet",
                                "--link-loss", "20", "--connect-timeout", "30", "--summary",
                                str(tmp_path / "run.json")],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        attacker = subprocess.run([sys.executable, "-c", ATTACKER, port,
                                   keys.load_key(key).hex(), "20"],
                                  capture_output=True, text=True, timeout=120)
        assert attacker.returncode == 0, attacker.stderr
        sent = json.loads(attacker.stdout)
        _, sup_err = sup.communicate(timeout=120)
        assert sup.returncode == 0, sup_err[-2000:]  # the square completed
    finally:
        stop(emu, err)
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["completed"] is True and summary["reason"] != "link-lost"
    assert summary["link"]["bad_signature"] == summary["link"]["stale"] == 0
    robot_rx = json.loads((tmp_path / "emu.json").read_text())
    rows = read_rows(tmp_path / "emu.csv")
    applied = [r for r in rows if r["fresh"] == 1]
    assert applied and all(r["cmd_seq"] < 40000 for r in applied)  # none of the attacker's
    assert robot_rx["rx_unsigned_rejected"] == sent["unsigned"] > 100
    assert robot_rx["rx_bad_signature"] == sent["wrong_key"] + sent["old_session"]
    assert robot_rx["rx_crc_errors"] + robot_rx["rx_framing_errors"] >= sent["bit_flipped"]
    print(f"\nattack on a keyed robot: sent {sent}; applied 0 of them; robot rejected "
          f"unsigned {robot_rx['rx_unsigned_rejected']}, bad signature "
          f"{robot_rx['rx_bad_signature']}, stale {robot_rx['rx_stale']}")
