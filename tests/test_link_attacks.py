"""Attacks on the radio link by real processes over ptys (docs/protocol.md section 9).

``robot-sim`` is the robot, ``run`` the supervisor.  Between them a relay
stands for the radio channel: it forwards both directions and records what
the PC sends, as anyone listening on the channel could; in the attacks of
issue 23 it also holds back, releases and injects frames (ATTACK_RELAY).  The
other attacker is a second writer on the robot's port.  Everything is judged
in robot time: the emulator's per-period log (what it applied, its true pose)
and the supervisor's summary (the robot time of the STATUS that gave the attack
away).  Each test prints its row of the attack table (docs/protocol.md sec. 9).

The PING flood against the firmware's watchdog is firmware/tools/flood.py
(make firmware-test): it needs the host firmware's blocking transmitter.
"""

import csv
import json
import math
import select
import subprocess
import sys
import time

import pytest

from linkkit import stop_process
from omnimpc.link import codec, keys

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
                                      str(tmp_path / "emu.json"),
                                      *(robot_args or ["--insecure"])], tmp_path, "emu")
    stop_file = tmp_path / "stop"
    relay, pc_port, relay_err = start([sys.executable, "-c", RELAY, robot_port,
                                       str(tmp_path / "capture.json"), str(replay_delay),
                                       str(stop_file)], tmp_path, "relay")
    att = None
    try:
        sup = subprocess.Popen([*PY, "run", "--port", pc_port, "--quiet", "--link-loss", "20",
                                "--connect-timeout", "30",
                                *([] if "--key" in run_args else ["--insecure"]),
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


def test_without_a_key_blind_commands_and_late_replays_are_never_applied(tmp_path):
    """A second writer sending commands that answer no STATUS (from the 20th driven period),
    and the radio's capture of the run replayed 1 s late: the robot applies none of them
    (freshness, docs/protocol.md sec. 6), counts them as late, and the square goes on."""
    r = run_square(tmp_path, [], ["--duration", "6"], attacker=["4", "20", "0"],
                   replay_delay=1.0)
    finish(r["emu"], r["emu_err"])
    assert "unauthenticated" in r["err"]
    emu = rows(tmp_path / "emu.csv")
    # the commands that drove (a replayed motors-off command is obeyed: stopping is safe)
    applied = [int(e["cmd_seq"]) for e in emu if e["fresh"] == 1 and e["enabled"] == 1]
    assert applied and max(applied) < 30000  # none of the attacker's
    back = [(a, b) for a, b in zip(applied, applied[1:], strict=False)
            if ((b - a) & 0xFFFF) > 0x8000 or a == b]
    assert back == []  # no replayed command of the run drove
    robot = json.loads((tmp_path / "emu.json").read_text())
    assert robot["late"] >= r["attack_sent"] > 50
    print(f"\nattack | no key | blind commands {r['attack_sent']} + replay 1 s late | applied 0 "
          f"| robot counted {robot['late']} late | moved 0 m by the attack")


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
    # the commands that drove (a replayed motors-off command is obeyed: stopping is safe)
    applied = [int(e["cmd_seq"]) for e in emu if e["fresh"] == 1 and e["enabled"] == 1]
    assert applied and max(applied) < 30000          # none of the attacker's
    assert len(applied) == len(set(applied))          # no command of the run drove twice
    robot = json.loads((tmp / "emu.json").read_text())
    assert robot["rx_unsigned_rejected"] >= keyed["attack_sent"] > 50
    # the replayed capture, one by one: stale by timestamp, or (after a replayed PING has
    # started a PC session) late by the robot's clock
    assert robot["rx_stale"] + robot["late"] > 100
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


# ---- issue 23: a relay that holds back, releases and injects ----------------------------
ATTACK_RELAY = r"""
import json, os, select, sys, time, tty
from omnimpc.link import codec
robot_port, mode, stop_file, out = sys.argv[1:5]
robot = os.open(robot_port, os.O_RDWR | os.O_NOCTTY)
master, slave = os.openpty()
tty.setraw(master); tty.setraw(slave)
print(os.ttyname(slave), flush=True)

def frames(buf):
    # whole frames at the front of buf (the senders write whole frames, no garbage)
    out = []
    while len(buf) >= 2:
        n = 48 if buf[1] == 0xB0 else 32
        if len(buf) < n:
            break
        out.append(bytes(buf[:n])); del buf[:n]
    return out

up, down, held = bytearray(), bytearray(), []
spy = codec.Decoder()           # no key: what anyone on the channel reads
pc_seq, injected, released = None, 0, 0
while not os.path.exists(stop_file):
    r, _, _ = select.select([master, robot], [], [], 0.005)
    if master in r:                                   # PC -> robot
        up += os.read(master, 4096)
        for f in frames(up):
            pc_seq = f[3] | f[4] << 8
            if mode == "hold" and f[2] in (codec.MsgType.COMMAND, codec.MsgType.REFERENCE):
                held.append(f)                        # never reaches the robot (for now)
            else:
                os.write(robot, f)
    if robot in r:                                    # robot -> PC
        data = os.read(robot, 4096)
        down += data
        if mode == "preempt" and pc_seq is not None:
            for f in frames(down):
                for m in spy.feed(f):
                    if isinstance(m, codec.Status):   # answer it first, as the PC's next
                        os.write(robot, codec.encode_command(
                            (pc_seq + 1) & 0xFFFF, (30.0, 30.0, 30.0), m.seq,
                            status_t_ms=m.t_ms))
                        injected += 1
        else:
            down.clear()
        try:
            os.write(master, data)
        except OSError:
            pass
if mode == "hold":                                    # the supervisor is gone: release
    time.sleep(0.5)
    for f in held:
        os.write(robot, f)
        released += 1
        time.sleep(len(f) * 10 / 57600)               # at the line rate
json.dump({"held": len(held), "released": released, "injected": injected}, open(out, "w"))
"""


def run_relayed(tmp_path, mode, robot_args, run_args, after=0.0):
    """robot-sim <- ATTACK_RELAY (mode) <- run; the robot keeps running ``after`` [s] once the
    relay has finished, so what it did with the released frames is in its log."""
    emu, robot_port, emu_err = start([*PY, "robot-sim", "--port", "pty", "--duration", "120",
                                      "--log", str(tmp_path / "emu.csv"), "--summary",
                                      str(tmp_path / "emu.json"), *robot_args], tmp_path, "emu")
    stop_file = tmp_path / "stop"
    relay, pc_port, relay_err = start([sys.executable, "-c", ATTACK_RELAY, robot_port, mode,
                                       str(stop_file), str(tmp_path / "relay.json")],
                                      tmp_path, "relay")
    try:
        sup = subprocess.run([*PY, "run", "--port", pc_port, "--quiet", "--link-loss", "20",
                              "--log", str(tmp_path / "run.csv"), "--summary",
                              str(tmp_path / "run.json"), *run_args],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                             timeout=150)
        n_before = len(rows(tmp_path / "emu.csv"))
        stop_file.write_text("")
        relay.wait(60)
        if after:
            time.sleep(after)
    finally:
        stop_file.write_text("")
        finish(relay, relay_err)
        finish(emu, emu_err)
    return {"rc": sup.returncode, "err": sup.stderr, "n_before": n_before,
            "relay": json.loads((tmp_path / "relay.json").read_text()),
            "emu": rows(tmp_path / "emu.csv"), "robot": json.loads((tmp_path / "emu.json")
                                                                   .read_text()),
            "summary": json.loads((tmp_path / "run.json").read_text())}


def moved(rows_):
    """Path length of the robot's true position over these log rows [m]."""
    return sum(math.hypot(b["x_m"] - a["x_m"], b["y_m"] - a["y_m"])
               for a, b in zip(rows_, rows_[1:], strict=False))


def test_keyed_commands_held_back_and_released_later_drive_nothing(tmp_path):
    """Issue 23, item 1: the relay holds every COMMAND of a keyed run and releases them
    after ``run`` has stopped.  The supervisor stops with exit 3 (its commands are not
    applied) within a few periods; the robot applies none of the released commands: each
    answers a STATUS long gone (freshness), though its tag and timestamp are good."""
    key = keys.generate_key_file(tmp_path / "robot.key")
    r = run_relayed(tmp_path, "hold", ["--key", str(key)], ["--key", str(key)], after=1.0)
    assert r["rc"] == 3 and "applied none of the last 5 commands" in r["err"], r["err"][-800:]
    s = r["summary"]
    assert s["reason"] == "not-applied"
    # robot time: the robot's first period the run had a command for, to the STATUS that
    # made the supervisor stop - the 5 commands' freshness windows, 3 periods each
    detected = s["periods"]
    assert detected <= 5 + codec.FRESH_STATUSES + 3, s
    after = r["emu"][r["n_before"]:]
    assert r["relay"]["released"] == r["relay"]["held"] >= 5
    # nothing drove, ever (the supervisor's motors-off commands are always obeyed)
    assert after and not any(e["fresh"] == 1 and e["enabled"] == 1 for e in r["emu"])
    assert r["robot"]["late"] >= r["relay"]["released"] - 3  # the stops are always obeyed
    m = moved(r["emu"])
    assert m == 0.0
    print(f"\nattack | key | hold every COMMAND, release after the run | released "
          f"{r['relay']['released']} | applied 0 | detected after {detected} periods "
          f"(not-applied, exit 3) | moved {m:.2f} m")


def test_without_a_key_a_preempting_saturated_takeover_is_detected(tmp_path):
    """Issue 23, item 3: the relay reads each STATUS and at once sends a COMMAND answering
    it with the PC's next seq and 30 V (the robot clips to 6 V, SATURATED): it arrives
    before the PC's, which the robot then ignores (one command per STATUS).  The STATUS
    reports the PC's seq with 6 V the PC never sent: detected by the first STATUS the
    supervisor checks (the attack may start during its handshake, before it checks)."""
    r = run_relayed(tmp_path, "preempt", ["--insecure"], ["--insecure"])
    assert r["rc"] == 3 and "another transmitter is commanding the robot" in r["err"], \
        r["err"][-800:]
    s = r["summary"]
    emu = r["emu"]
    hit = [e for e in emu if e["fresh"] == 1 and e["u1"] == e["u2"] == e["u3"] == 6.0]
    assert hit, "the attack never drove the robot"
    first = int(hit[0]["tick"])
    detected = round(s["foreign_status_t_ms"] / 50) - first
    # the attack can start during the handshake: robot time from its first applied command
    # is reported; the supervisor stops at the first STATUS it checks, its period 0 or 1
    assert detected >= 1 and s["foreign_detected_period"] <= 1, (first, s)
    stop = first + detected
    m = moved([e for e in emu if first <= e["tick"] <= stop])
    before = sum(1 for e in hit if e["tick"] <= stop)
    print(f"\nattack | no key | pre-empt each STATUS, PC's seq, 30 V | injected "
          f"{r['relay']['injected']} | applied {before} until detected (the relay keeps "
          f"driving once the supervisor has stopped: {len(hit)} in all) | detected after "
          f"{detected} period(s) | moved {m:.3f} m until detected")


# ---- issue 23, items 4 and 5: what the supervisor takes as the robot's pose and origin --
class _Scripted:
    """A LinkSession stand-in: a PONG, then the given messages, all at once."""

    class transport:  # noqa: N801 - the attribute LinkSession has
        @staticmethod
        def discard_input():
            pass

    def __init__(self, pong, msgs):
        self.pong, self.msgs = pong, list(msgs)

    def clock(self):
        return 0.0

    def handshake(self, timeout):
        return self.pong, []

    def receive_until(self, deadline, done):
        out = []
        while self.msgs:
            out.append((0.0, self.msgs.pop(0)))
            if done(out[-1][1]):
                break
        return out


def _status(seq, t_ms):
    return codec.Status(seq, t_ms, (0, 0, 0), (0.0, 0.0, 0.0), (0, 0, 0), 0, 0)


def _pose(seq, x, tick):
    return codec.Pose(seq, (x, 0.0, 0.0), (0.0, 0.0, 0.0), tick)


def _supervisor(session):
    from omnimpc import TABLE_I
    from omnimpc.guidance import TABLE_II, GoalGuidance
    from omnimpc.link.supervisor import OnboardReference, Supervisor

    return Supervisor(session, OnboardReference("x"), GoalGuidance(TABLE_II), TABLE_I,
                      duration=1.0, pose_source="robot", onboard=True)


def test_a_restarted_pc_anchors_on_a_fresh_status_not_a_replayed_one():
    """Item 5: after a PC restart inside one robot boot, an old STATUS (replayed, or simply
    still in flight) must not become the odometry origin: the origin is a STATUS not older
    than this handshake's PONG (robot time)."""
    pong = codec.Pong(1, 7, 120_020, 3, 50, 150, 38912, 0, 0, 0, 0)
    old, fresh = _status(10, 110_000), _status(2401, 120_050)  # 10 s old, and the present
    sup = _supervisor(_Scripted(pong, [old, _pose(11, 9.0, 2200 % 256), fresh,
                                       _pose(2402, 1.0, 2401 % 256)]))
    _arrival, base = sup._connect()
    assert base is fresh
    print("\nattack | either | old STATUS before the handshake's PONG | origin taken from it: "
          "0 (was: phantom 0.84 m / 4.1 rad) ")


def test_a_pose_is_used_only_with_the_status_it_follows():
    """Item 4: POSE frames go with the STATUS right before them (by its full t_ms), never
    with one 256 periods older whose tick mod 256 is the same."""
    pong = codec.Pong(1, 7, 0, 3, 50, 150, 38912, 0, 0, 0, 0)
    sup = _supervisor(_Scripted(pong, []))
    sup.robot, sup._base_ms, sup._poses = pong, 0, {}
    sup._rx_status, sup._sent, sup._foreign = None, {}, 0
    sup.odo = type("O", (), {"update": staticmethod(lambda t, c: True), "periods": 0})()
    sup._robot_stale = sup._robot_watchdog = 0
    sup._pending, sup._unapplied, sup._unapplied_total = {}, 0, 0
    sup._acked, sup._last_applied = False, None
    t_old, t_now = 10 * 50, (10 + 256) * 50
    sup._absorb([(0.0, _status(1, t_old)), (0.0, _pose(2, 5.0, 10))])
    sup._absorb([(0.0, _status(3, t_now)), (0.0, _pose(9, 7.0, 99))])  # not its tick
    assert sup._poses.get(t_now) is None and sup._poses[t_old].pose[0] == 5.0
    sup._absorb([(0.0, _pose(4, 6.0, (10 + 256) % 256))])  # its tick: goes with STATUS 3
    assert sup._poses[t_now].pose[0] == 6.0
