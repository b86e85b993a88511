"""The robot link end to end: emulator logic on a scripted clock, then real processes on a pty.

Process tests run ``python -m omnimpc.cli robot-sim --port pty`` and ``... run``
as separate processes talking over a pseudo-terminal, in real time (50 ms
periods), two pairs at a time to keep the file near 40 s.  Nothing asserts
on wall-clock timing: the emulator's and the supervisor's logs say what
happened in each period, and the assertions are about that.  Waits on the
wall clock are hang guards only (generous, never what a check is judged on):
a loaded machine may stop a process for a second and the test still passes.
"""

import csv
import json
import math
import select
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from linkkit import ScriptedLink
from omnimpc import TABLE_I
from omnimpc.contracts import ControlResult
from omnimpc.controllers import make_controller
from omnimpc.experiments.setup import robot
from omnimpc.guidance import GoalGuidance
from omnimpc.link import codec
from omnimpc.link.emulator import RobotEmulator
from omnimpc.log import read_log
from omnimpc.loop import run_closed_loop
from omnimpc.plant import Plant

T = TABLE_I.T_s
W = 3 * T  # the emulator's default watchdog


# ---- emulator logic on a scripted clock ------------------------------------------
def read_rows(path):
    """Rows of a CSV log as floats; a row still being written (incomplete) is left out."""
    with open(path, newline="", encoding="utf-8") as fh:
        text = fh.read()
    if not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(text.splitlines())]


def commands(us, delay=0.005, first_seq=0):
    """COMMAND k arriving ``delay`` after tick k, answering STATUS k (seq 2k: STATUS + POSE)."""
    return [(k * T + delay, codec.encode_command(first_seq + k, u, status_seq=2 * k,
                                               status_t_ms=round(k * T * 1000)))
            for k, u in enumerate(us)]


def test_tick_mode_is_the_in_process_plant_and_the_watchdog_stops_it(tmp_path):
    rng = np.random.default_rng(5)
    us = [tuple(rng.uniform(-6, 6, 3)) for _ in range(40)]
    link = ScriptedLink(commands(us))
    emu = RobotEmulator(link, log_path=tmp_path / "emu.csv", clock=link.clock)
    emu.run(duration=3.0)
    # the same voltages (after the 1 mV quantisation) in-process: held 3 periods, then zero
    ref = robot(TABLE_I)
    applied = [codec.quantize_voltages(u) for u in us]
    for u in applied + [applied[-1]] * 3 + [(0.0, 0.0, 0.0)] * 17:
        ref.step(u)
    np.testing.assert_array_equal(emu.plant.pose, ref.pose)
    rows = read_rows(tmp_path / "emu.csv")
    assert all(r["on_time"] == 1 for r in rows[:40])
    last = 39 * T + 0.005
    zero = [r for r in rows if r["u1"] == r["u2"] == r["u3"] == 0.0 and r["tick"] >= 40]
    assert zero[0]["tick"] == 43 and zero[0]["watchdog"] == 1
    assert W <= zero[0]["zero_from_s"] - last <= W + T  # within the watchdog time + a period
    assert all(r["watchdog"] == 1 for r in rows if r["tick"] >= 43)
    # STATUS frames report it: WATCHDOG flag, zero volts, the last command's seq
    statuses = [m for _, d in link.sent for m in codec.Decoder().feed(d)
                if isinstance(m, codec.Status)]
    st44 = next(m for m in statuses if m.t_ms == 44 * 50)
    assert st44.flags & codec.StatusFlag.WATCHDOG and st44.u == (0.0, 0.0, 0.0)
    assert st44.cmd_seq == 39 and not st44.flags & codec.StatusFlag.ENABLED
    assert statuses[0].flags & codec.StatusFlag.WATCHDOG  # tripped at power-up


def test_arrival_mode_cuts_exactly_at_the_watchdog_time(tmp_path):
    us = [(2.0, 2.0, 2.0)] * 10
    link = ScriptedLink(commands(us, delay=0.012))
    emu = RobotEmulator(link, apply="arrival", watchdog=0.12, log_path=tmp_path / "emu.csv",
                        clock=link.clock)
    emu.run(duration=1.0)
    rows = read_rows(tmp_path / "emu.csv")
    cut = [r for r in rows if not math.isnan(r["zero_from_s"])]
    assert len(cut) == 1
    assert cut[0]["zero_from_s"] == pytest.approx(9 * T + 0.012 + 0.12)


def test_ping_motor_off_and_crossed_frames(tmp_path):
    inbox = [(0.010, codec.encode_ping(0, 77)),
             (0.060, codec.encode_command(1, [3.0, 3.0, 3.0], 2, status_t_ms=50)),
             (0.110, codec.encode_stop(2, 4)),
             (0.160, codec.encode_status(0, 0, [0, 0, 0], [0, 0, 0], 0, 0))]  # an echo
    link = ScriptedLink(inbox)
    emu = RobotEmulator(link, log_path=tmp_path / "emu.csv", clock=link.clock)
    summary = emu.run(duration=0.3)
    msgs = [m for _, d in link.sent for m in codec.Decoder().feed(d)]
    (pong,) = [m for m in msgs if isinstance(m, codec.Pong)]
    assert (pong.token, pong.period_ms, pong.watchdog_ms, pong.counts_per_rev) == (
        77, 50, 150, 512 * 4 * 19)
    rows = read_rows(tmp_path / "emu.csv")
    assert rows[1]["enabled"] == 1 and rows[1]["u1"] == 3.0
    assert rows[2]["enabled"] == 0 and rows[2]["watchdog"] == 0 and rows[2]["u1"] == 0.0
    assert summary["unexpected"] == 1 and summary["pings"] == 1


def test_emulator_refuses_what_it_cannot_emulate():
    from omnimpc.errors import ParameterError
    from omnimpc.plant import PlantConfig

    link = ScriptedLink([])
    with pytest.raises(ParameterError, match="encoder_cpr"):
        RobotEmulator(link, plant_config=PlantConfig())
    with pytest.raises(ParameterError, match="T_s"):
        RobotEmulator(link, params=TABLE_I.replace(T_s=0.0505))
    with pytest.raises(ParameterError, match="apply"):
        RobotEmulator(link, apply="later")


# ---- real processes on a pty --------------------------------------------------------
PY = [sys.executable, "-m", "omnimpc.cli"]
LINK_LOSS = "20"  # periods; a loaded CI machine may stall a process for 100+ ms
HANG = "30"  # s: --connect-timeout / --timeout of the tools, a hang guard (they return at once)


class Pair:
    """An emulator process on a new pty, and optionally a supervisor process on it."""

    def __init__(self, tmp, emu_args=(), name="pair"):
        self.dir = tmp / name
        self.dir.mkdir()
        self.emu_log, self.run_log = self.dir / "emu.csv", self.dir / "run.csv"
        self._files = [open(self.dir / "emu.err", "w"), open(self.dir / "run.err", "w")]  # noqa: SIM115
        self.emu = subprocess.Popen(
            [*PY, "robot-sim", "--port", "pty", "--insecure", "--log", str(self.emu_log),
             "--summary", str(self.dir / "emu.json"), "--duration", "120", *emu_args],
            stdout=subprocess.PIPE, stderr=self._files[0], text=True)
        ready, _, _ = select.select([self.emu.stdout], [], [], 30)
        assert ready, "robot-sim printed no pty path"
        self.port = self.emu.stdout.readline().strip()
        assert self.port.startswith("/dev/"), self.port
        self.sup = None

    def start_supervisor(self, *args):
        self.sup = subprocess.Popen(
            [*PY, "run", "--port", self.port, "--insecure", "--controller", "MPC-COMP",
             "--trajectory", "square", "--log", str(self.run_log), "--summary",
             str(self.dir / "run.json"), "--quiet", "--link-loss", LINK_LOSS,
             "--connect-timeout", HANG, *args],
            stdout=subprocess.DEVNULL, stderr=self._files[1])
        return self.sup

    def wait_supervisor(self, timeout=90):
        return self.sup.wait(timeout)

    def stop_emulator(self):
        if self.emu.poll() is None:
            self.emu.send_signal(signal.SIGTERM)
            self.emu.wait(20)

    def kill_all(self):
        for p in (self.sup, self.emu):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)
        self.emu.stdout.close()
        for fh in self._files:
            fh.close()

    def summary(self):
        return json.loads((self.dir / "run.json").read_text())

    def emu_rows(self):
        return read_rows(self.emu_log)

    def err(self):
        return (self.dir / "run.err").read_text()[-2000:] + (self.dir / "emu.err").read_text()


def wait_for(cond, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def enabled_periods(pair):
    try:
        return sum(r["enabled"] == 1 for r in pair.emu_rows())
    except (FileNotFoundError, KeyError, ValueError, TypeError):
        return 0


def periods_after_last_command(pair):
    """Robot periods logged after the last one in which a command arrived."""
    try:
        rows = pair.emu_rows()
    except (FileNotFoundError, KeyError, ValueError, TypeError):
        return 0
    fresh = [i for i, r in enumerate(rows) if r["fresh"] == 1]
    return len(rows) - 1 - fresh[-1] if fresh else 0


@pytest.fixture(scope="module")
def squares(tmp_path_factory):
    """The square twice at once: a clean link, and 5 % loss + 5 % corruption."""
    tmp = tmp_path_factory.mktemp("squares")
    clean = Pair(tmp, name="clean")
    faulty = Pair(tmp, ("--drop", "0.05", "--corrupt", "0.05", "--seed", "7", "--fault-log",
                        str(tmp / "faults.csv")), name="faulty")
    try:
        clean.start_supervisor()
        faulty.start_supervisor()
        rc = {"clean": clean.wait_supervisor(), "faulty": faulty.wait_supervisor()}
        clean.stop_emulator()
        faulty.stop_emulator()
        yield {"clean": clean, "faulty": faulty, "rc": rc, "faults": tmp / "faults.csv"}
    finally:
        clean.kill_all()
        faulty.kill_all()


class Quantised:
    """The controller as seen through the link: its voltages in 1 mV steps."""

    def __init__(self, ctrl):
        self.ctrl, self.H_p, self.name = ctrl, ctrl.H_p, ctrl.name

    def step(self, x, xbar):
        r = self.ctrl.step(x, xbar)
        return ControlResult(u=codec.quantize_voltages(r.u), u_c=r.u_c, u_f=r.u_f,
                             status=r.status, iterations=r.iterations, fallback=r.fallback,
                             solve_time=r.solve_time)


def test_square_completes_over_the_link(squares):
    pair = squares["clean"]
    assert squares["rc"]["clean"] == 0, pair.err()
    s = pair.summary()
    assert s["reason"] == "done" and s["completed"] and len(s["arrivals"]) == 4
    emu = json.loads((pair.dir / "emu.json").read_text())
    assert emu["tx_frames"] > 0 and emu["rx_crc_errors"] == 0
    # the supervisor's last words were motor-off commands
    rows = pair.emu_rows()
    assert rows[-1]["u1"] == rows[-1]["u2"] == rows[-1]["u3"] == 0.0
    assert any(r["enabled"] == 0 and r["watchdog"] == 0 and r["fresh"] == 1 for r in rows)


def test_trajectory_matches_the_in_process_simulation(squares):
    """The same run in-process: run_closed_loop(measure_pose=True), voltages in 1 mV steps.

    Tolerance.  Over the link the controller sees exactly the in-process
    numbers: encoder counts are integers, the odometry repeats the plant's
    measurement operation for operation, and both runs quantise u to 1 mV.
    Until the first period disturbed by scheduling (the supervisor got no
    STATUS in time, or its COMMAND reached the emulator after the tick) the
    only difference is that POSE frames carry float32: |d| <= 1e-6 m and
    1e-6 rad (half an ulp of float32 is 1.2e-7 m at 2 m, 2.4e-7 rad at 2 pi),
    and u must agree to the mV.  After such a hiccup - a loaded 2-core
    machine stalls a process for tens of ms now and then, or for a second
    under heavy load - the runs part: how far depends on how many hiccups the
    machine's load caused, so that is reported, not judged.  What must hold
    however loaded the machine: the square completes (the fixture's exit
    status), and the pose the guidance used is the robot's, within 1 mm
    (odometry from the encoder counts against the POSE frames: 0.24 mm over
    the clean square, from encoder quantisation; a pose dead-reckoned over a
    lost period would be off by centimetres).
    """
    pair = squares["clean"]
    assert squares["rc"]["clean"] == 0, pair.err()
    ref = run_closed_loop(Quantised(make_controller("MPC-COMP", TABLE_I)), GoalGuidance(),
                          robot(TABLE_I), 40.0, measure_pose=True)
    sup = read_log(pair.run_log)
    emu = {int(r["status_seq"]): r for r in pair.emu_rows()}
    # rows by period: after a hiccup the supervisor may skip periods to catch up
    k_sup = np.rint(sup["t_s"] / T).astype(int)
    keep = k_sup < len(ref["t_s"])
    sup = {key: v[keep] for key, v in sup.items()}
    ref_at = {key: v[k_sup[keep]] for key, v in ref.log.items()}
    n = len(sup["t_s"])
    # the clean prefix: every period in turn, its status fresh at the PC, its command on
    # time at the robot
    ok = [k_sup[k] == k and bool(sup["fresh"][k])
          and emu.get(int(sup["status_seq"][k]), {}).get("on_time") == 1 for k in range(n)]
    clean = ok.index(False) if False in ok else n
    for a, b, tol in (("x_m", "x_true_m", 1e-6), ("y_m", "y_true_m", 1e-6),
                      ("theta_rad", "theta_true_rad", 1e-6)):
        np.testing.assert_allclose(sup[b][:clean], ref_at[a][:clean], rtol=0, atol=tol,
                                   err_msg=f"{b} in the first {clean} clean periods")
    for i in (1, 2, 3):
        np.testing.assert_allclose(sup[f"u{i}"][:clean], ref_at[f"u{i}"][:clean], rtol=0,
                                   atol=1e-9)
    dev = max(float(np.nanmax(np.abs(sup[b] - ref_at[a]))) for a, b in (
        ("x_m", "x_true_m"), ("y_m", "y_true_m")))
    dth = float(np.nanmax(np.abs(sup["theta_true_rad"] - ref_at["theta_rad"])))
    arrivals = pair.summary()["arrivals"]
    print(f"\nclean periods {clean}/{n}; max deviation {dev:.3g} m, {dth:.3g} rad; "
          f"arrivals {arrivals} vs {ref.arrivals}")
    measured = np.hypot(sup["x_m"] - sup["x_true_m"], sup["y_m"] - sup["y_true_m"])
    assert np.nanmax(measured) < 1e-3 and len(arrivals) == 4
    if clean == n:
        assert arrivals == ref.arrivals and n == len(ref["t_s"])


def test_square_completes_with_5_percent_loss_and_corruption(squares):
    pair = squares["faulty"]
    assert squares["rc"]["faulty"] == 0, pair.err()
    s = pair.summary()
    assert s["reason"] == "done" and s["completed"]
    assert s["timeouts"] > 0  # lost statuses really happened


def test_injected_faults_are_counted_exactly(squares):
    """Frames between the run's first STATUS and the last valid frame the supervisor read."""
    pair = squares["faulty"]
    s = pair.summary()
    first, last = s["first_seq"], s["last_seq"]
    assert last > first  # no seq wrap in a 15 s run started within the first minute
    with open(squares["faults"], newline="", encoding="utf-8") as fh:
        faults = [r for r in csv.DictReader(fh) if first < int(r["seq"]) < last]
    dropped = sum(r["fault"] == "drop" for r in faults)
    corrupted = sum(r["fault"] == "corrupt" for r in faults)
    c = s["link_at_last_frame"]
    print(f"\ninjected: {dropped} dropped, {corrupted} corrupted; counted: {c['seq_lost']} lost, "
          f"{c['crc_errors']} CRC + {c['framing_errors']} framing errors")
    assert dropped > 10 and corrupted > 10
    assert c["seq_lost"] == dropped + corrupted  # a corrupted frame is a missing frame too
    assert c["crc_errors"] + c["framing_errors"] == corrupted  # one error per corrupted frame
    assert c["frames"] == (last - first) - dropped - corrupted  # and the rest arrived
    assert c["invalid"] == 0 and c["seq_backwards"] == 0


@pytest.fixture(scope="module")
def stops(tmp_path_factory):
    """Mid-run: SIGKILL one supervisor (the watchdog must act), SIGTERM another (it must)."""
    tmp = tmp_path_factory.mktemp("stops")
    killed, termed = Pair(tmp, name="killed"), Pair(tmp, name="termed")
    try:
        lt = subprocess.run([*PY, "link-test", "--port", killed.port, "--insecure", "--count",
                             "20", "--timeout", HANG, "--json"], capture_output=True, text=True,
                            timeout=120)
        killed.start_supervisor()
        termed.start_supervisor()
        for pair in (killed, termed):
            wait_for(lambda p=pair: enabled_periods(p) >= 40, 60, "2 s of driving")
        killed.sup.kill()
        termed.sup.send_signal(signal.SIGTERM)
        rc_term = termed.wait_supervisor(30)
        killed.sup.wait(10)
        for pair in (killed, termed):  # let the watchdog run out, in the emulators' own time
            wait_for(lambda p=pair: periods_after_last_command(p) >= 10, 60, "10 periods")
        killed.stop_emulator()
        termed.stop_emulator()
        yield {"killed": killed, "termed": termed, "rc_term": rc_term, "link_test": lt}
    finally:
        killed.kill_all()
        termed.kill_all()


def test_watchdog_zeroes_the_motors_after_the_supervisor_dies(stops):
    rows = stops["killed"].emu_rows()
    fresh = [r for r in rows if r["fresh"] == 1]
    last_cmd = fresh[-1]["last_cmd_s"]
    assert any(r["enabled"] == 1 and abs(r["u1"]) > 0.1 for r in fresh)  # it was driving
    after = [r for r in rows if r["t_start_s"] > fresh[-1]["t_start_s"]]
    assert len(after) >= 5
    first_zero = next(r for r in after if r["u1"] == r["u2"] == r["u3"] == 0.0)
    assert first_zero["watchdog"] == 1
    assert W - 1e-9 <= first_zero["zero_from_s"] - last_cmd <= W + T + 1e-9
    tz = first_zero["t_start_s"]
    assert all(r["u1"] == r["u2"] == r["u3"] == 0.0 and r["watchdog"] == 1
               for r in after if r["t_start_s"] >= tz)
    # before the watchdog time was up, the last voltages were held (not zeroed early)
    assert all(r["enabled"] == 1 for r in after if r["t_start_s"] < tz)


def test_sigterm_stops_the_supervisor_with_motors_off(stops):
    pair = stops["termed"]
    assert stops["rc_term"] == 128 + signal.SIGTERM, pair.err()
    assert pair.summary()["reason"] == "interrupted"
    rows = pair.emu_rows()
    driving = max(i for i, r in enumerate(rows) if r["enabled"] == 1)
    off = rows[driving + 1]  # the period after the last driven one: motors off by command
    assert off["fresh"] == 1 and off["enabled"] == 0 and off["watchdog"] == 0
    assert off["u1"] == off["u2"] == off["u3"] == 0.0
    log = read_log(pair.run_log)
    # flushed as it went: a row per command, so at least one per period the robot drove
    # on a fresh command (robot time: the supervisor may skip periods on a loaded machine)
    driven = sum(r["enabled"] == 1 and r["fresh"] == 1 for r in rows)
    assert driven > 0 and len(log["t_s"]) >= driven and np.all(np.isfinite(log["u1"]))


def test_link_test_reports_latency_and_no_errors(stops):
    lt = stops["link_test"]
    assert lt.returncode == 0, lt.stderr
    rep = json.loads(lt.stdout)
    assert rep["answered"] == rep["pings"] == 20 and rep["lost"] == 0
    # the robot reports the protocol of the one codec (core/include/omnimpc/link.h): v3
    # since freshness bound to STATUS (docs/protocol.md)
    assert codec.PROTOCOL_VERSION == 3
    assert rep["robot"] == {"version": codec.PROTOCOL_VERSION, "period_ms": 50,
                            "watchdog_ms": 150, "counts_per_rev": 38912}
    assert rep["pc_decoder"]["crc_errors"] == 0 and rep["robot_decoder"]["crc_errors"] == 0
    assert 0 < rep["rtt_s"]["median"] <= rep["rtt_s"]["max"]
    print(f"\nlink-test on a pty: round trip median {rep['rtt_s']['median'] * 1e3:.3f} ms, "
          f"max {rep['rtt_s']['max'] * 1e3:.3f} ms")


def test_run_without_a_robot_fails_cleanly(tmp_path):
    from omnimpc.link.transport import open_pty

    master, path = open_pty()  # nobody answers on the other side
    try:
        out = subprocess.run([*PY, "run", "--port", path, "--insecure", "--connect-timeout", "0.5",
                              "--quiet"], capture_output=True, text=True, timeout=60)
    finally:
        master.close()
    assert out.returncode == 3 and "no PONG" in out.stderr


def test_plant_is_the_emulators_plant():
    # the emulator drives omnimpc.plant.Plant with the experiments' robot configuration
    emu = RobotEmulator(ScriptedLink([]))
    assert isinstance(emu.plant, Plant) and emu.plant.config == robot(TABLE_I).config


def test_nan_from_the_controller_is_never_sent(tmp_path):
    """In-process, emulator in a thread: a controller that returns NaN gets zero volts sent."""
    import threading

    from omnimpc.link.session import LinkSession
    from omnimpc.link.supervisor import Supervisor
    from omnimpc.link.transport import SerialTransport, open_pty

    class Flaky:
        H_p, name, calls = 3, "flaky", 0

        def step(self, x, xbar):
            self.calls += 1
            u = (math.nan, 1.0, 1.0) if self.calls % 2 else (1.0, 1.0, 1.0)
            return ControlResult(u=u, u_c=u)

    master, path = open_pty()
    stop = threading.Event()
    emu = RobotEmulator(master, log_path=tmp_path / "emu.csv")
    th = threading.Thread(target=emu.run, kwargs={"duration": 30, "should_stop": stop.is_set})
    th.start()
    port = SerialTransport(path)
    try:
        res = Supervisor(LinkSession(port), Flaky(), GoalGuidance(), TABLE_I, duration=0.5,
                         link_loss=20).run()
    finally:
        port.close()
        stop.set()
        th.join(10)
        master.close()
    assert res.summary["nonfinite_commands"] >= 4
    sent = np.column_stack([res["u1"], res["u2"], res["u3"]])
    assert np.all(np.isfinite(sent)) and (sent == 0).all(axis=1).sum() >= 4
    assert emu.decoder.counters()["invalid"] == 0


def test_identification_plan_plays_over_the_link(tmp_path):
    """`omnimpc run --plan` commands the plan row by row and logs it for `identify fit`."""
    from omnimpc.identify.plan import design_plan, read_plan, write_plan

    plan_path = tmp_path / "plan.csv"
    write_plan(design_plan(TABLE_I, levels=2, hold=0.5, axes=("v",)), plan_path)
    plan = read_plan(plan_path)
    pair = Pair(tmp_path, name="plan")
    try:
        pair.start_supervisor("--plan", str(plan_path))
        assert pair.wait_supervisor() == 0, pair.err()
        rows = read_rows(pair.run_log)
    finally:
        pair.kill_all()
    n = min(len(rows), plan.t.size)
    assert n >= plan.t.size - 2  # every row played (the last may end the run)
    sent = np.array([[r["u1"], r["u2"], r["u3"]] for r in rows[:n]])
    np.testing.assert_allclose(sent, plan.u[:n], atol=5e-4)  # 1 mV frames
    assert max(r["v"] for r in rows) > 0.01  # and the robot moved


def test_onboard_against_a_robot_without_a_controller_stops_with_one_line(tmp_path):
    # robot-sim takes COMMANDs only: REFERENCEs are never acknowledged by a STATUS
    pair = Pair(tmp_path, name="not-onboard")
    try:
        sup = pair.start_supervisor("--onboard")
        assert pair.wait_supervisor() == 1, pair.err()
        s = pair.summary()
        assert s["reason"] == "not-onboard" and s["arrivals"] == []
        errors = [ln for ln in (pair.dir / "run.err").read_text().splitlines()
                  if ln.startswith("omnimpc: error:")]
        assert len(errors) == 1 and "ignores REFERENCE frames" in errors[0]
        assert sup.returncode == 1
    finally:
        pair.kill_all()


def test_run_takes_the_robust_signs_encoder_from_the_robots_pong(tmp_path):
    """Issue 25 item 4: without --cpr the robust sign is built for the counts/rev the robot
    reports (robot-sim: the experiments' robot, 38 912); a --cpr that disagrees is used and
    warned about; --onboard without --controller does not name a controller it cannot know."""
    cpr = robot(TABLE_I).config.encoder_cpr  # what robot-sim's PONG reports
    assert cpr == 512 * 4 * 19 != 1216
    pair = Pair(tmp_path, name="cpr")
    try:
        pair.start_supervisor("--controller", "MPC-COMP-OF", "--duration", "0.5")
        assert pair.wait_supervisor() == 1, pair.err()  # 0.5 s: the square is not done
        s = pair.summary()
        assert s["sign_cpr"] == s["robot"]["counts_per_rev"] == cpr
        assert "warning" not in (pair.dir / "run.err").read_text()
        pair.start_supervisor("--controller", "MPC-COMP-OF", "--duration", "0.5", "--cpr", "1216")
        pair.wait_supervisor()
        assert pair.summary()["sign_cpr"] == 1216
        warns = [ln for ln in (pair.dir / "run.err").read_text().splitlines()
                 if ln.startswith("omnimpc: warning:")]
        assert warns == [f"omnimpc: warning: --cpr 1216 but the robot reports {cpr} counts/rev: "
                         "the robust sign uses --cpr 1216 (odometry the robot's); leave --cpr "
                         "out to use the robot's"]
        out = subprocess.run(
            [*PY, "run", "--port", pair.port, "--insecure", "--onboard", "--summary",
             str(tmp_path / "o.json"),
             "--quiet", "--connect-timeout", HANG], capture_output=True, text=True, timeout=90)
        assert out.returncode == 1, out.stderr  # robot-sim runs no controller: not-onboard
        assert json.loads((tmp_path / "o.json").read_text())["controller"] == "onboard"
    finally:
        pair.kill_all()


def test_the_controller_run_builds_for_the_robot_has_its_encoder():
    from types import SimpleNamespace

    from omnimpc.cli.link import _for_robot

    pong = SimpleNamespace(counts_per_rev=38912)
    first = make_controller("MPC-COMP-OF", TABLE_I)  # what run builds before connecting
    chosen = {}
    ctrl = _for_robot(first, SimpleNamespace(cpr=None, controller="MPC-COMP-OF"), TABLE_I,
                      pong, chosen)
    assert ctrl is not first and ctrl.tuning.encoder_cpr == 38912 == chosen["sign_cpr"]
    same = _for_robot(first, SimpleNamespace(cpr=None, controller="MPC-COMP-OF"), TABLE_I,
                      SimpleNamespace(counts_per_rev=1216), {})
    assert same is first  # built for 1216 already: not built twice
