"""The link survives stalls on either side (docs/protocol.md section 6, "Stalls").

Two kinds of test, both judged in robot time (the emulator's periods and log,
the supervisor's records), never on wall-clock windows:

* on a virtual clock (:class:`linkkit.VirtualLink`): the supervisor and the
  emulator in one process, the stall scheduled exactly - the robot stops and
  makes its ticks up in a burst (the emulator's own behaviour), the robot
  stops and has lost its ticks (a board whose tick interrupts coalesced, as
  QEMU under load), or the supervisor stops; 0.1, 0.3 and 1 s, and a stall
  longer than the link timeout;
* with real processes: ``omnimpc robot-sim`` and ``omnimpc run`` on a pty,
  one of them stopped with SIGSTOP and continued with SIGCONT 3 s into the
  square for 0.1, 0.3 and 1 s.  The tests print the stall table (stall, side,
  outcome, periods lost, motors zero within the watchdog).
"""

import json
import math
import os
import signal
import time

import numpy as np
import pytest

from linkkit import VirtualLink
from omnimpc import TABLE_I
from omnimpc.controllers import make_controller
from omnimpc.guidance import GoalGuidance
from omnimpc.link.emulator import RobotEmulator
from omnimpc.link.session import LinkSession
from omnimpc.link.supervisor import Supervisor
from test_link_e2e import Pair, enabled_periods, read_rows, wait_for

T = TABLE_I.T_s
W = 3 * T  # the emulator's default watchdog
STALLS = (0.1, 0.3, 1.0)
# Odometry against the robot's true pose (POSE frames): the clean square's own error
# (encoder quantisation, the mean twist over each period) is 0.24 mm; a pose dead-reckoned
# across a 1 s stall at 0.4 m/s would be off by centimetres to decimetres.
POSE_TOL = 1e-3


def command_gap(rows, after_tick):
    """The longest run of robot periods without a fresh command from ``after_tick`` on,
    while the run drove: (index of the last fresh row before it, periods)."""
    best, run, start = (None, 0), 0, None  # (None, 0): no period without a command
    for i, r in enumerate(rows):
        if r["tick"] < after_tick:
            continue
        if r["fresh"] == 1:
            if run > best[1] and start is not None:
                best = (start, run)
            run, start = 0, i
        else:
            run += 1
    return best


def watchdog_outcome(rows, last, gap):
    """What the robot did over a gap of ``gap`` periods after row ``last`` (its last fresh
    command): "held" (shorter than the watchdog: the last voltages held, not zeroed), or
    whether the motors were zero within the watchdog time plus one period (section 6)."""
    if last is None:  # a robot that lost its ticks had a command in every period it ran
        return "none", True
    seg = rows[last + 1:last + 1 + gap]
    t_cmd = rows[last]["last_cmd_s"]
    if gap * T <= W + 1e-9:
        return "held", all(r["watchdog"] == 0 for r in seg)
    zero = [r for r in seg if r["watchdog"] == 1]
    ok = bool(zero) and W - 1e-9 <= zero[0]["zero_from_s"] - t_cmd <= W + T + 1e-9 and all(
        r["u1"] == r["u2"] == r["u3"] == 0.0 for r in seg if r["tick"] >= zero[0]["tick"])
    return "zeroed", ok


# ---- virtual clock ------------------------------------------------------------------------
def virtual_square(tmp_path, robot_stalls=(), pc_stalls=(), then=0.0):
    """The square on a virtual clock; the robot runs ``then`` [s] more after the run."""
    link = VirtualLink(lambda end, clock: RobotEmulator(end, clock=clock,
                                                        log_path=tmp_path / "emu.csv"),
                       robot_stalls=robot_stalls, pc_stalls=pc_stalls)
    sup = Supervisor(LinkSession(link.pc, clock=link.clock), make_controller("MPC-COMP", TABLE_I),
                     GoalGuidance(), TABLE_I, duration=40.0, sleep=link.sleep)
    res = sup.run()
    link.run_robot(then)
    link.emu.close()
    return res, read_rows(tmp_path / "emu.csv")


# side: (robot stall kwargs, supervisor-side stall kwargs) as a function of the stall [s];
# the lost-ticks robot also shifts its phase by 33 ms (a stall is not a whole number of
# periods), which the supervisor must follow too
SIDES = {
    "robot": lambda d: {"robot_stalls": [(3.0, d, True)]},
    "robot-lost-ticks": lambda d: {"robot_stalls": [(3.0, d + 0.033, False)]},
    "supervisor": lambda d: {"pc_stalls": [(3.0, d)]},
}


@pytest.mark.parametrize("seconds", STALLS)
@pytest.mark.parametrize("side", sorted(SIDES))
def test_square_survives_a_stall_on_a_virtual_clock(tmp_path, side, seconds):
    res, rows = virtual_square(tmp_path, **SIDES[side](seconds))
    s = res.summary
    assert res.reason == "done" and res.completed and len(res.arrivals) == 4, s
    # what happened is recorded, side by side
    kinds = {st["side"] for st in s["stalls"]}
    stalled = round(seconds / T)
    if side == "supervisor":
        assert kinds == {"pc"} and sum(st["periods"] for st in s["stalls"]) >= stalled - 1
    elif side == "robot-lost-ticks":
        behind = [st for st in s["stalls"] if st["side"] == "robot-behind"]
        # its clock lags by (seconds + 0.033) / T periods: counted whole, either side,
        # depending on where its new phase falls in the supervisor's period
        lags = (seconds + 0.033) / T
        assert len(behind) == 1 and behind[0]["periods"] in (math.floor(lags), math.ceil(lags))
    elif seconds > 2 * T:  # silent for more than a lost status or two
        (st,) = s["stalls"]
        assert st["side"] == "robot-silent" and st["periods"] >= stalled - 1
        assert st["motors_held_off"] == (st["periods"] >= 5)  # --link-loss 5
    # the robot, in its own time: motors zeroed within the watchdog when the gap was longer
    last, gap = command_gap(rows, after_tick=round(3.0 / T) - 2)
    kind, ok = watchdog_outcome(rows, last, gap)
    assert ok, (kind, gap, last)
    # ... and driven again by the supervisor's commands after it
    if last is not None:
        again = [r for r in rows[last + 1 + gap:] if r["fresh"] == 1 and r["enabled"] == 1]
        assert again and again[0]["cmd_seq"] > rows[last]["cmd_seq"]
    else:  # a robot that lost its ticks saw a command in every period it ran
        after = [r for r in rows if r["t_start_s"] >= 3.0 - T]  # period 59 ends at 3 s
        if s["held_off_periods"]:  # it read the stop queued while it was stalled ...
            off = next(i for i, r in enumerate(after) if r["enabled"] == 0)
            assert after[off]["fresh"] == 1 and after[off]["watchdog"] == 0
            after = after[off + 1:]
        on = next(i for i, r in enumerate(after) if r["enabled"] == 1)  # ... and drove on
        assert all(r["fresh"] == 1 for r in after[on:on + 20])
    # the guidance went on from the measured pose: odometry = the robot's true pose
    dev = np.nanmax(np.hypot(res["x_m"] - res["x_true_m"], res["y_m"] - res["y_true_m"]))
    assert dev < POSE_TOL


def test_a_robot_silent_longer_than_the_link_timeout_ends_the_run_link_lost(tmp_path):
    res, rows = virtual_square(tmp_path, robot_stalls=[(3.0, 3.0, True)], then=2.0)
    s = res.summary
    assert res.reason == "link-lost" and not res.completed
    assert s["silent_periods"] == round(2.0 / T)  # --link-timeout 2 s, in periods
    # the motors were commanded off after --link-loss periods, every period after
    assert s["held_off_periods"] == s["silent_periods"] - 5
    # when it runs again (at 6 s), the robot reads stops: the motors stay off
    after = [r for r in rows if r["t_start_s"] >= 3.0 - T]  # period 59 ends at 3 s
    assert [r for r in after if r["fresh"] == 1]
    assert all(r["enabled"] == 0 and r["u1"] == r["u2"] == r["u3"] == 0.0 for r in after)


# ---- processes: SIGSTOP / SIGCONT ---------------------------------------------------------
def stall_pair(tmp, side, seconds):
    """The square with ``side`` ("robot": robot-sim, "supervisor": run) stopped for
    ``seconds`` once 3 s of it have been driven (robot time)."""
    pair = Pair(tmp, name=f"{side}-{seconds:g}")
    pair.start_supervisor()
    pair.stall = (side, seconds)
    return pair


def stop_for(pair):
    side, seconds = pair.stall
    proc = pair.emu if side == "robot" else pair.sup
    wait_for(lambda: enabled_periods(pair) >= round(3.0 / T), 120, "3 s of driving")
    t0 = time.monotonic()
    os.kill(proc.pid, signal.SIGSTOP)
    time.sleep(seconds)
    os.kill(proc.pid, signal.SIGCONT)
    pair.stalled_for = time.monotonic() - t0  # reported; the checks are in robot time


@pytest.fixture(scope="module")
def stalled(tmp_path_factory):
    """Six squares, two at a time: each side stopped for 0.1, 0.3 and 1 s."""
    tmp = tmp_path_factory.mktemp("stalls")
    out = {}
    for d in STALLS:
        pairs = [stall_pair(tmp, side, d) for side in ("robot", "supervisor")]
        try:
            for pair in pairs:
                stop_for(pair)
            for pair in pairs:
                pair.rc = pair.wait_supervisor(120)
                pair.stop_emulator()
                out[pair.stall] = pair
        finally:
            for pair in pairs:
                pair.kill_all()
    yield out


def stall_row(pair):
    """(outcome, periods lost, motors zero within the watchdog) from the logs."""
    s = pair.summary()
    rows = pair.emu_rows()
    first = next(i for i, r in enumerate(rows) if r["enabled"] == 1)
    last, gap = command_gap(rows, after_tick=rows[first]["tick"] + round(2.0 / T))
    kind, ok = watchdog_outcome(rows, last, gap)
    return s, rows, last, gap, kind, ok


@pytest.mark.parametrize("seconds", STALLS)
@pytest.mark.parametrize("side", ["robot", "supervisor"])
def test_square_survives_sigstop(stalled, side, seconds):
    pair = stalled[(side, seconds)]
    assert pair.rc == 0, pair.err()
    s, rows, last, gap, kind, ok = stall_row(pair)
    assert s["reason"] == "done" and s["completed"] and len(s["arrivals"]) == 4
    assert ok, (kind, gap, rows[last])
    again = [r for r in rows[last + 1 + gap:] if r["fresh"] == 1 and r["enabled"] == 1]
    assert again and again[0]["cmd_seq"] > rows[last]["cmd_seq"]  # re-enabled, driven on
    # the log says what happened: the stall as the supervisor saw it
    kinds = {st["side"] for st in s["stalls"]}
    if side == "supervisor":  # it saw itself woken late by the stop (its own clock)
        late = max(st["periods"] for st in s["stalls"] if st["side"] == "pc")
        assert late >= round(seconds / T) - 1
    elif seconds > 2 * T:
        assert "robot-silent" in kinds or "robot-behind" in kinds
    emu = json.loads((pair.dir / "emu.json").read_text())
    if side == "robot":
        assert emu["overruns"] >= 1  # the emulator noticed it was late, and made its ticks up
    held = s["held_off_periods"]
    print(f"\n| {seconds:g} s (stopped {pair.stalled_for:.2f} s) | {side} | {s['reason']}, "
          f"4/4 goals, G4 at {s['arrivals'][-1]:.2f} s | {gap} | "
          + ("held (shorter than the watchdog), not zeroed" if kind == "held" else
             f"zeroed {W * 1e3:.0f} ms after the last command: yes")
          + (f"; {held} periods commanded off" if held else "") + " |")
