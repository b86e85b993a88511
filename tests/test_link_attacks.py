"""Attacks on the radio link by real processes over ptys (docs/protocol.md section 9).

``robot-sim`` is the robot, ``run`` the supervisor.  Between them a relay
stands for the radio channel: it forwards both directions and records what
the PC sends, as anyone listening on the channel could.  The attacker is a
second writer on the robot's port.  Without a key the supervisor must notice
a takeover within 3 periods (the robot's STATUS frames report a command it
did not send); with a key the robot must apply no foreign, replayed or
flooded command and the square must complete.
"""

import csv
import json
import select
import subprocess
import sys

import pytest

from linkkit import stop_process
from omnimpc.link import keys

PY = [sys.executable, "-m", "omnimpc.cli"]

RELAY = r"""
import json, os, select, sys, time, tty
robot_port, record, stop_file = sys.argv[1], sys.argv[2], sys.argv[4]
replay_delay = float(sys.argv[3])
robot = os.open(robot_port, os.O_RDWR | os.O_NOCTTY)
master, slave = os.openpty()
tty.setraw(master); tty.setraw(slave)
print(os.ttyname(slave), flush=True)
log, later, t0 = [], [], time.monotonic()
while not os.path.exists(stop_file):
    r, _, _ = select.select([master, robot], [], [], 0.005)
    now = time.monotonic()
    if master in r:
        data = os.read(master, 4096)
        os.write(robot, data)
        log.append((now - t0, data.hex()))
        if replay_delay > 0:
            later.append((now + replay_delay, data))
    if robot in r:
        try:
            os.write(master, os.read(robot, 4096))
        except OSError:
            pass
    while later and later[0][0] <= now:   # the capture, replayed into the same session
        os.write(robot, later.pop(0)[1])
with open(record, "w") as fh:
    json.dump(log, fh)
"""

REPLAY = r"""
import json, os, sys, time
port, record = sys.argv[1], sys.argv[2]
log = json.load(open(record))
fd = os.open(port, os.O_WRONLY | os.O_NOCTTY)
t0 = time.monotonic()
frames = 0
for t, hexdata in log:                      # the whole captured run, at its own pace
    while time.monotonic() - t0 < t:
        time.sleep(0.001)
    os.write(fd, bytes.fromhex(hexdata))
    frames += 1
print(frames)
"""

ATTACKER = r"""
import os, random, sys, time
from omnimpc.link import codec
port, seconds, start = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
flood, run_log = sys.argv[4] == "1", sys.argv[5]
rng = random.Random(5)
fd = os.open(port, os.O_WRONLY | os.O_NOCTTY)
# start once the supervisor has driven `start` periods (its log, flushed per row): robot
# time, however long a loaded machine takes to start it; 120 s is only a hang guard
guard = time.monotonic() + 120
while time.monotonic() < guard:
    try:
        if open(run_log).read().count("\n") > start:
            break
    except OSError:
        pass
    time.sleep(0.01)
end, i, sent = time.monotonic() + seconds, 0, 0
while time.monotonic() < end:
    os.write(fd, codec.encode_command(30000 + i % 30000, (6.0, 6.0, 6.0)))
    sent += 1
    if flood:                                # and garbage, as fast as the line takes it
        os.write(fd, bytes(rng.randrange(256) for _ in range(64)))
    else:
        time.sleep(0.01)
    i += 1
print(sent)
"""


def start(args, tmp_path, name):
    err = open(tmp_path / f"{name}.err", "w")  # noqa: SIM115
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=err, text=True)
    ready, _, _ = select.select([p.stdout], [], [], 30)
    assert ready, f"{name} printed no pty path"
    return p, p.stdout.readline().strip(), err


def rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return [{k: float(v) for k, v in r.items() if v not in ("", None)}
                for r in csv.DictReader(fh)]


def finish(p, err):
    stop_process(p, err)


def run_square(tmp_path, robot_args, run_args, attacker=None, replay_delay=0.0):
    """robot-sim + relay + run (+ an attacker process); returns the pieces to check."""
    emu, robot_port, emu_err = start([*PY, "robot-sim", "--port", "pty", "--duration", "300",
                                      "--log", str(tmp_path / "emu.csv"), "--summary",
                                      str(tmp_path / "emu.json"), *robot_args], tmp_path, "emu")
    stop_file = tmp_path / "stop"
    relay, pc_port, relay_err = start([sys.executable, "-c", RELAY, robot_port,
                                       str(tmp_path / "capture.json"), str(replay_delay),
                                       str(stop_file)], tmp_path, "relay")
    att = None
    try:
        sup = subprocess.Popen([*PY, "run", "--port", pc_port, "--quiet", "--link-loss", "20",
                                "--connect-timeout", "30",
                                "--log", str(tmp_path / "run.csv"), "--summary",
                                str(tmp_path / "run.json"), *run_args],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if attacker is not None:
            att = subprocess.Popen([sys.executable, "-c", ATTACKER, robot_port, *attacker,
                                    str(tmp_path / "run.csv")], stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True)
        _, sup_err = sup.communicate(timeout=150)
        # the attacker waits up to 120 s for the run to start (a hang guard), then attacks
        sent = 0
        if att is not None:
            out, att_err = att.communicate(timeout=200)
            assert att.returncode == 0, att_err[-1500:]
            sent = int(out)
        stop_file.write_text("")
        relay.wait(120)  # a hang guard: its writes to a robot slowed by a flood may block
        return {"rc": sup.returncode, "err": sup_err, "attack_sent": sent, "emu": emu,
                "emu_err": emu_err, "robot_port": robot_port, "relay": (relay, relay_err)}
    except BaseException:
        finish(emu, emu_err)
        raise
    finally:
        stop_file.write_text("")
        finish(relay, relay_err)


def test_without_a_key_a_takeover_is_detected_within_3_periods(tmp_path):
    r = run_square(tmp_path, [], [], attacker=["10", "40", "0"])  # after 40 periods driven
    finish(r["emu"], r["emu_err"])
    assert r["rc"] == 3, r["err"][-1500:]
    assert "another transmitter is commanding the robot" in r["err"]
    assert "unauthenticated" in r["err"]
    emu = rows(tmp_path / "emu.csv")
    first = next(int(e["tick"]) for e in emu if e["fresh"] == 1 and e["cmd_seq"] >= 30000)
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["reason"] == "foreign-commands"
    # robot periods from the first one driven by the attacker to the STATUS that gave it away
    detected_after = round(summary["foreign_status_t_ms"] / 50) - first
    assert 1 <= detected_after <= 3, (first, summary)
    print(f"\nunkeyed takeover: attacker sent {r['attack_sent']} frames; the robot applied "
          f"the first in period {first}; the supervisor stopped after {detected_after} "
          "period(s)")


def test_without_a_key_a_replay_during_the_run_is_detected(tmp_path):
    r = run_square(tmp_path, [], [], replay_delay=1.0)  # the radio's capture, 1 s late
    finish(r["emu"], r["emu_err"])
    assert r["rc"] == 3, r["err"][-1500:]
    assert "another transmitter is commanding the robot" in r["err"] and "replayed" in r["err"]
    summary = json.loads((tmp_path / "run.json").read_text())
    emu = rows(tmp_path / "emu.csv")
    applied = [(int(e["tick"]), int(e["cmd_seq"])) for e in emu if e["fresh"] == 1]
    back = next(t for (t, s), (_, s0) in zip(applied[1:], applied, strict=False)
                if ((s - s0) & 0xFFFF) > 0x8000)
    detected_after = round(summary["foreign_status_t_ms"] / 50) - back
    assert 1 <= detected_after <= 3, (back, summary)
    print(f"\nunkeyed replay 1 s late: first replayed command applied in period {back}; "
          f"the supervisor stopped after {detected_after} period(s)")


@pytest.fixture(scope="module")
def keyed(tmp_path_factory):
    """A keyed square with a flood attacker, its capture replayed 1 s later during the run."""
    tmp = tmp_path_factory.mktemp("keyed")
    key = keys.generate_key_file(tmp / "robot.key")
    r = run_square(tmp, ["--key", str(key)], ["--key", str(key)],
                   attacker=["8", "60", "1"], replay_delay=1.0)
    r["tmp"], r["key"] = tmp, key
    try:  # after the run: the whole capture once more, into the same robot
        r["rows_before_replay"] = len(rows(tmp / "emu.csv"))
        r["replay"] = subprocess.run([sys.executable, "-c", REPLAY, r["robot_port"],
                                      str(tmp / "capture.json")], capture_output=True,
                                     text=True, timeout=120)
    finally:
        finish(r["emu"], r["emu_err"])  # the robot writes its counters (emu.json) at exit
    return r


def test_keyed_square_completes_with_nothing_foreign_or_replayed_applied(keyed):
    tmp = keyed["tmp"]
    assert keyed["rc"] == 0, keyed["err"][-1500:]
    summary = json.loads((tmp / "run.json").read_text())
    assert summary["completed"] and summary["foreign_statuses"] == 0
    emu = rows(tmp / "emu.csv")
    applied = [int(e["cmd_seq"]) for e in emu if e["fresh"] == 1]
    assert applied and max(applied) < 30000          # none of the attacker's
    assert len(applied) == len(set(applied))          # no command of the run applied twice
    robot = json.loads((tmp / "emu.json").read_text())
    assert robot["rx_unsigned_rejected"] >= keyed["attack_sent"] > 50
    assert robot["rx_stale"] > 100                    # the replayed capture, one by one
    print(f"\nkeyed: flood of {keyed['attack_sent']} unsigned commands + garbage, capture "
          f"replayed 1 s late: applied 0; robot rejected unsigned "
          f"{robot['rx_unsigned_rejected']}, stale {robot['rx_stale']}, bad signature "
          f"{robot['rx_bad_signature']}")


def test_keyed_capture_replayed_after_the_run_drives_nothing(keyed):
    tmp, out = keyed["tmp"], keyed["replay"]
    assert out.returncode == 0, out.stderr
    after = rows(tmp / "emu.csv")[keyed["rows_before_replay"]:]
    assert after and not any(e["fresh"] == 1 and e["enabled"] == 1 for e in after)
    robot = json.loads((tmp / "emu.json").read_text())
    print(f"\nkeyed: {out.stdout.strip()} captured writes replayed after the run: 0 applied "
          f"(robot: stale {robot['rx_stale']}, bad signature {robot['rx_bad_signature']})")
