"""Supervisor: the cascade (guidance -> controller) driving a robot over the link at T_s.

Each period is the simulator's (:class:`omnimpc.cascade.Cascade`: same
references, same controller call, same command checks, same stopping rule,
same log row), with the plant replaced by the link:

1. Start: discard stale input, PING until PONG (protocol version, period,
   encoder resolution), take the next STATUS as the odometry origin.
2. Period k has the absolute deadline D_k = t_0 + k T_s on
   ``time.monotonic``: sleep until D_k, then wait until D_k + ``window`` T_s
   for the STATUS that ends robot period k (statuses are expected just
   after D_k; t_0 follows their arrival with a bounded slew, so drift
   between the robot's clock and the PC's is absorbed).  Woken late, it
   still waits a little (the robot may have been delayed by the same
   hiccup), never past 0.9 T_s into the period.  Every STATUS received
   updates the encoder odometry (lost ones cost no motion).
3. References from the pose (odometry, or the robot's POSE with
   ``pose_source="robot"``), one controller step, the voltages checked
   finite (else zero, counted), clipped to +-u_max and sent (1 mV
   quantisation of the frame; the log shows what was sent).  If the
   STATUS did not come (a timeout), the last measurement is held and the
   pose dead-reckoned.  After ``link_loss`` such periods in a row the robot
   is no longer driven: a motor-off command each period, so that a robot
   that was only stalled reads a stop first when it runs again; after
   ``link_timeout`` seconds without a STATUS the run stops ("link-lost").
   Stalls on either side (docs/protocol.md section 6) re-synchronise the
   schedule: a robot ahead (statuses queued while this process stalled, or
   an emulator making up its ticks) is caught up with, from its newest
   STATUS (the periods skipped are counted, never made up in a burst); a
   robot behind (its clock lost ticks: statuses come regularly but older
   than expected, four periods in a row) is followed from its next tick.
   When statuses come back, the next command enables the motors again (the
   robot's watchdog may have zeroed them) and the guidance goes on from the
   measured pose.
   Each stall is recorded in the summary (``stalls``).
4. Every command answers the STATUS it was computed from (its seq and time
   stamp: the robot drives only with one answering one of its last STATUS
   frames, docs/protocol.md sec. 6 "Freshness"); when ``not_applied``
   commands in a row were not applied within their freshness window (the
   STATUS frames say STALE: held back, jammed or rejected on the way), the run
   stops ("not-applied").  Every STATUS of a driven period must report a command this supervisor
   sent, with its voltages: else another transmitter is commanding the robot
   (signed or not) and the run stops ("foreign-commands").  The log records
   the voltages the robot reports it applied next to those sent.
Onboard mode (``onboard=True``, README "Onboard mode"): the robot runs the
controller itself (firmware built with an exported controller); each period
sends a REFERENCE with the guidance's rows x(k+1..k+4) instead of a
COMMAND, and the log's u is what the robot reports it applied in the period
that ended.  Watchdog, signing and the foreign-command check apply
unchanged (a STATUS must report a REFERENCE this supervisor sent).
5. Stop - trajectory done (+ settle time), duration, ``should_stop()`` (Ctrl-C,
   SIGTERM), link loss, a link error or foreign commands: motor-off commands are sent three
   times, one period apart (the robot's watchdog is the backstop).

Per-period statistics, logged (extra columns :data:`SUPERVISOR_COLUMNS`) and
passed to ``on_period``: period [s] between wake-ups, jitter [s] (wake-up
minus deadline), compute [s] (status available -> command written),
deadline misses (command written after D_k + T_s, or robot periods
skipped), timeouts, and the link counters.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..cascade import NAN3, Cascade
from ..contracts import RunResult
from ..errors import ParameterError
from ..log import SUPERVISOR_COLUMNS, CsvLog
from ..params import RobotParams, check_sample_time
from . import codec
from .codec import StatusFlag
from .odometry import EncoderOdometry, wrap32
from .session import HandshakeError, LinkSession
from .transport import LinkError

__all__ = ["Supervisor", "SupervisorResult", "SUPERVISOR_COLUMNS", "HandshakeError"]



class OnboardReference:
    """The controller's place in the cascade in onboard mode: takes the guidance's
    references (``H_p`` = the REFERENCE frame's rows) and answers with the voltages the
    robot reported (its own controller's), for the log."""

    T_s = None

    def __init__(self, name: str) -> None:
        self.name = f"{name} (onboard)"
        self.H_p = codec.REF_ROWS
        self.xbar = None
        self.applied = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.xbar = None

    def step(self, x, xbar):
        from ..contracts import ControlResult

        self.xbar = [tuple(float(v) for v in row) for row in xbar]
        return ControlResult(u=tuple(self.applied), u_c=tuple(self.applied))


def _applied_matches(applied: int, sent: int, saturated: bool) -> bool:
    """Can the robot have applied ``applied`` [mV] for a command of ``sent`` [mV]?  Equal
    (to the mV), or, when it reports SATURATED, clipped towards zero: the same sign and
    smaller.  Never "anything goes while saturated": an attacker's over-range voltages
    with this supervisor's seq are clipped by the robot, not excused (issue 23)."""
    if abs(applied - sent) <= 1:
        return True
    return saturated and applied * sent > 0 and abs(applied) < abs(sent)


def _spread(values) -> dict:
    """Median, 99th percentile and maximum of a list of times [s]."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"median": math.nan, "p99": math.nan, "max": math.nan}
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "max": float(np.max(a))}


#: The supervisor's result is the simulator's (omnimpc.contracts.RunResult), with the
#: reason and the summary filled in.
SupervisorResult = RunResult


class Supervisor:
    """Run ``controller`` with ``guidance`` against the robot behind ``session``.

    Parameters
    ----------
    session : LinkSession
    controller : object with ``H_p`` and ``step(x, xbar)`` (see omnimpc.loop)
    guidance : GoalGuidance or PathGuidance
    params : RobotParams
        The controller's robot model: geometry for odometry, T_s [s].
    duration : float
        Longest run [s].
    stop_when_done, settle_time
        As in run_closed_loop: stop ``settle_time`` [s] after the guidance is done.
    pose_source : "odometry" or "robot"
        Pose given to the guidance: integrated encoder odometry, or the
        robot's POSE frames (falling back to odometry when one is missing).
    link_loss : int
        Consecutive periods without a STATUS after which the robot is no longer driven:
        motor-off commands, one a period, until a STATUS comes again (then the run goes
        on from the measured pose).
    link_timeout : float
        Time without a STATUS [s] that ends the run ("link-lost").
    not_applied : int
        Consecutive commands the robot did not apply within their freshness window (its
        STATUS frames report STALE) that end the run.
    window : float
        How long after its deadline a period waits for its STATUS, in T_s.
    log_path : path or None
        CSV log (flushed row by row).
    on_period : callable(dict) or None
        Called after each period with its statistics (the CLI's live line).
    should_stop : callable() -> bool, or None
        Polled once per period; true stops the run cleanly.
    for_robot : callable(Pong) -> controller, or None
        Called once after the handshake: the controller to run, built from the robot's
        description (e.g. the robust sign for the encoder's ``counts_per_rev``); it
        replaces ``controller``.
    """

    LEAD = 0.002        # wake this long before a status is expected [s]
    SLEW_GAIN = 0.1     # fraction of the arrival-phase error corrected per period
    MAX_SLEW = 0.0005   # largest schedule shift per period [s] (1 % of 50 ms)
    MIN_WAIT = 0.2      # after a late wake-up, wait at least this long for the status [T_s]
    LAST_CALL = 0.9     # ... but never past this point of the period [T_s]
    NOT_ONBOARD = 5     # onboard: periods of REFERENCEs no STATUS acknowledges -> stop
    BEHIND = 4          # periods in a row with only older statuses: the robot's clock is behind
                        # (fewer: a robot running late, that will make its ticks up)
    MAX_STALLS = 100    # stall records kept in the summary (stall_counts counts them all)

    def __init__(self, session: LinkSession, controller, guidance, params: RobotParams, *,
                 duration: float, stop_when_done: bool = True, settle_time: float = 1.0,
                 pose_source: str = "odometry", link_loss: int = 5,
                 link_timeout: float = 2.0, window: float = 0.5,
                 not_applied: int = 5,
                 log_path=None, on_period=None, should_stop=None,
                 connect_timeout: float = 3.0, start_pose=(0.0, 0.0, 0.0),
                 sleep=time.sleep, onboard: bool = False, for_robot=None) -> None:
        if not (math.isfinite(duration) and duration > 0):
            raise ParameterError("duration", duration, "must be > 0 s")
        if pose_source not in ("odometry", "robot"):
            raise ParameterError("pose_source", pose_source, "must be 'odometry' or 'robot'")
        if not (isinstance(link_loss, int) and link_loss >= 1):
            raise ParameterError("link_loss", link_loss, "must be an integer >= 1 (periods)")
        if not (math.isfinite(link_timeout) and link_timeout > 0):
            raise ParameterError("link_timeout", link_timeout, "must be > 0 s")
        if not (isinstance(not_applied, int) and not_applied >= 1):
            raise ParameterError("not_applied", not_applied, "must be an integer >= 1 (periods)")
        if not (0.0 < window < 1.0):
            raise ParameterError("window", window, "must be in (0, 1) periods")
        for what, part in (("controller T_s", controller), ("guidance T_s", guidance)):
            if getattr(part, "T_s", None) is not None:  # params own T_s
                check_sample_time(what, part.T_s, params)
        self.onboard = bool(onboard)
        if self.onboard and not isinstance(controller, OnboardReference):
            # the robot's own controller: the cascade only makes references
            controller = OnboardReference(getattr(controller, "name", str(controller)))
        self.session, self.controller, self.guidance = session, controller, guidance
        self.params, self.T = params, params.T_s
        self.duration, self.stop_when_done, self.settle_time = duration, stop_when_done, settle_time
        self.pose_source, self.link_loss, self.window = pose_source, link_loss, window
        self.link_timeout = float(link_timeout)
        self.not_applied = not_applied
        self.log_path, self.on_period, self.should_stop = log_path, on_period, should_stop
        self.connect_timeout, self.start_pose, self.sleep = connect_timeout, start_pose, sleep
        self.robot = None  # the PONG: the robot's description
        # for_robot(pong) -> controller: a controller built from what the robot reports
        # (its encoder's counts_per_rev), after the handshake and before the first period
        self.for_robot = for_robot
        self.link_error = None  # what the link said when it failed
        self._origin = None  # the robot's own pose at the origin status

    # -- start ---------------------------------------------------------
    def _connect(self):
        s = self.session
        s.transport.discard_input()
        pong, early = s.handshake(self.connect_timeout)
        period_ms = round(self.T * 1000.0)
        if pong.period_ms != period_ms:
            raise ParameterError("T_s", self.T, f"the robot's period is {pong.period_ms} ms")
        if pong.counts_per_rev < 1:
            raise HandshakeError("the robot reports no encoder resolution (counts_per_rev 0)")
        self.robot = pong
        deadline = s.clock() + max(1.0, 10 * self.T)

        def fresh(m) -> bool:
            # the origin is a STATUS of the robot's present: not older than its PONG's clock
            # (a restarted PC must not anchor odometry on an old STATUS replayed to it)
            return isinstance(m, codec.Status) and \
                wrap32(m.t_ms - pong.t_ms) > -pong.period_ms

        msgs = s.receive_until(deadline, fresh)
        statuses = [(t, m) for t, m in msgs if fresh(m)]
        if not statuses:
            raise HandshakeError("the robot answers PING but sends no STATUS newer than its "
                                 "PONG")
        base = statuses[-1][1]
        tick = (base.t_ms // pong.period_ms) & 0xFF
        # the robot's pose at the origin status: POSE frames are reported in the run's frame
        after = msgs[next(i for i, (_, m) in enumerate(msgs) if m is base):]
        self._origin = next((np.array(m.pose) for _, m in after[1:2]
                             if isinstance(m, codec.Pose) and m.tick == tick), None)
        return statuses[-1]

    def _in_run_frame(self, pose) -> np.ndarray:
        """A pose reported by the robot [m, m, rad], relative to its pose at the origin status
        and placed at ``start_pose``: the run's frame, the one odometry works in."""
        if self._origin is None:  # the origin's POSE was lost: the robot is still at rest
            self._origin = np.array(pose)
        x0, y0, th0 = self._origin
        dx, dy = pose[0] - x0, pose[1] - y0
        c, s = math.cos(th0), math.sin(th0)
        rel = (c * dx + s * dy, -s * dx + c * dy, pose[2] - th0)
        xs, ys, ths = (float(v) for v in self.start_pose)
        cs, ss = math.cos(ths), math.sin(ths)
        return np.array([xs + cs * rel[0] - ss * rel[1], ys + ss * rel[0] + cs * rel[1],
                         ths + rel[2]])

    # -- run -----------------------------------------------------------
    def run(self) -> SupervisorResult:
        """Connect, run the cascade, stop the motors; see the module docstring."""
        arrival, base = self._connect()
        if self.for_robot is not None and not self.onboard:
            self.controller = self.for_robot(self.robot)
        try:
            with CsvLog(self.log_path, extra=SUPERVISOR_COLUMNS) as log:
                reason = self._loop(arrival, base, log)
                data = log.array()
        finally:
            self._stop_motors()
        g = self.guidance
        completed = bool(g.done) if hasattr(g, "goals") else reason in ("duration", "done")
        self.summary["reason"], self.summary["completed"] = reason, completed
        return SupervisorResult(reason=reason, completed=completed, log=data,
                                controller=getattr(self.controller, "name", "controller"),
                                arrivals=list(getattr(g, "arrivals", [])),
                                summary=self.summary)

    def _awaited(self, m, want: int) -> bool:
        """Is ``m`` what period ``want`` waits for: the STATUS ending robot period ``want - 1``,
        and with ``pose_source="robot"`` the POSE that follows it (or a later STATUS)?"""
        if isinstance(m, codec.Status):
            n = self._periods_of(m)
            return n >= want + 1 if self.pose_source == "robot" else n >= want
        if isinstance(m, codec.Pose) and self.pose_source == "robot":
            return m.tick == ((self._base_ms // self.robot.period_ms) + want) & 0xFF
        return False

    def _periods_of(self, status) -> int:
        return round(wrap32(status.t_ms - self._base_ms) / self.robot.period_ms)

    def _absorb(self, msgs) -> None:
        """Fold received messages into odometry, poses and robot-side counters."""
        for t, m in msgs:
            if isinstance(m, codec.Status):
                self._rx_status = m  # the STATUS a POSE right after it belongs to
                self._check_applied(m)
                if self.odo.update(m.t_ms, m.counts):
                    self._status, self._arrival = m, t
                    self._count_unapplied(m)
                    if self.odo.periods >= 2:  # periods we commanded
                        self._robot_stale += bool(m.flags & StatusFlag.STALE)
                        self._robot_watchdog += bool(m.flags & StatusFlag.WATCHDOG)
            elif isinstance(m, codec.Pose):
                # the POSE of the STATUS just received (its tick says so), never one 256
                # periods old found by tick mod 256 (issue 23, item 4)
                st = self._rx_status
                if st is not None and m.tick == (st.t_ms // self.robot.period_ms) & 0xFF:
                    self._poses[st.t_ms] = m
                    while len(self._poses) > 8:
                        self._poses.pop(next(iter(self._poses)))

    def _check_applied(self, m) -> None:
        """A driven period's STATUS must report a command this supervisor sent, with the
        voltages it sent (to the mV, or clipped towards zero where the robot says
        SATURATED: :func:`_applied_matches`): anything else means another transmitter is
        commanding the robot.  A REFERENCE (onboard mode) is checked by its seq only: the
        voltages are the robot's own controller's."""
        if m.cmd_seq in self._sent:
            self._acked = True  # the robot acts on this supervisor's frames
        if not m.flags & StatusFlag.ENABLED:
            return  # motors off / zeroed by the watchdog
        if not self._sent and m.flags & StatusFlag.STALE:
            return  # nothing sent yet: an earlier run's last command, held (watchdog ahead)
        mine = self._sent.get(m.cmd_seq, ())  # None: a REFERENCE (onboard mode)
        last, self._last_applied = self._last_applied, m.cmd_seq
        if last is not None and ((m.cmd_seq - last) & 0xFFFF) > 0x8000:
            why = f"STATUS {m.seq} reports command seq {m.cmd_seq} applied after seq {last}: " \
                  "an old command of this run, replayed"
        elif mine == ():
            why = f"STATUS {m.seq} reports command seq {m.cmd_seq}, which this supervisor " \
                  f"did not send (applied {tuple(round(v, 3) for v in m.u)} V)"
        elif mine is not None and not all(
                _applied_matches(a, c, bool(m.flags & StatusFlag.SATURATED))
                for a, c in zip(m.u_mV, mine, strict=True)):
            why = f"STATUS {m.seq} reports {tuple(round(v, 3) for v in m.u)} V applied for " \
                  f"command seq {m.cmd_seq}, which carried {tuple(v / 1e3 for v in mine)} V"
        else:
            return
        self._foreign += 1
        if self._foreign_why is None:
            self._foreign_why, self._foreign_t_ms = why, m.t_ms

    def _count_unapplied(self, m) -> None:
        """Judge the commands sent, in robot time: one is applied when a STATUS reports it
        (or a later one of this supervisor's) in effect over a period it arrived in; it is
        dead once a STATUS ends the last period the robot would have taken it in (its
        freshness window, docs/protocol.md sec. 6).  ``self._unapplied`` counts the dead
        ones in a row."""
        if not m.flags & StatusFlag.STALE and m.cmd_seq in self._sent:
            for seq in list(self._pending):  # that one and those sent before it
                if ((m.cmd_seq - seq) & 0xFFFF) < 0x8000:
                    del self._pending[seq]
                    self._unapplied = 0
        window = codec.FRESH_STATUSES * self.robot.period_ms
        for seq, answered in list(self._pending.items()):
            if ((m.t_ms - answered - window) & 0xFFFFFFFF) < 0x80000000:  # t >= answered + window
                del self._pending[seq]
                self._unapplied += 1
                self._unapplied_total += 1

    def _remember(self, seq: int, u) -> None:
        """A frame sent: its voltages in mV, or None for a REFERENCE (the robot's own)."""
        self._sent[seq] = None if u is None else tuple(codec.volts_to_mV(v) for v in u)
        if len(self._sent) > 512:  # seq wraps at 2^16; keep the recent ones
            self._sent.pop(next(iter(self._sent)))
        self._pending[seq] = self._status.t_ms  # awaiting the robot's verdict
        if len(self._pending) > 64:
            self._pending.pop(next(iter(self._pending)))

    def _loop(self, arrival: float, base, log: CsvLog) -> str:
        s, T, clock = self.session, self.T, self.session.clock
        ctrl, guidance = self.controller, self.guidance
        self.odo = EncoderOdometry(self.params, self.robot.counts_per_rev, self.start_pose)
        self.odo.start(base.t_ms, base.counts)
        self._base_ms = base.t_ms
        self._status, self._arrival, self._poses = base, arrival, {}
        self._rx_status = base
        self._robot_stale = self._robot_watchdog = 0
        self._sent, self._foreign, self._foreign_why, self.foreign_at = {}, 0, None, None
        self._acked = False
        self._foreign_t_ms = None
        self._pending, self._unapplied, self._unapplied_total = {}, 0, 0
        self._clock_jump = 0.0
        self._last_applied = None  # cmd_seq of the last driven STATUS
        self.stalls, self._stall_counts, self._held = [], {}, 0  # see _stall
        self.silent_periods = 0
        s.clear_counters()  # count exactly the frames after the last one received
        first_seq = (s.decoder.next_seq - 1) & 0xFFFF
        t0 = arrival + T - self.LEAD
        n = int(round(self.duration / T))
        # the robot clips too; clipping here keeps the frame in range, and the log shows
        # what was sent (1 mV quantisation of the frame)
        cascade = Cascade(ctrl, guidance, u_max=self.params.u_max,
                          shape=codec.quantize_voltages, stop_when_done=self.stop_when_done,
                          settle_time=self.settle_time)
        k, misses, timeouts, consecutive, behind_run = 0, 0, 0, 0, 0
        # Robot periods the robot's clock is behind this schedule: period k is answered by
        # the STATUS that ends robot period k - lag.  A robot that lost ticks (a stalled
        # board or emulator that does not make them up) is followed, not declared lost.
        lag = 0
        prev_wake, reason = None, "duration"
        x = self.odo.x.copy()
        jitters, computes, periods = [], [], []
        while True:
            deadline = t0 + k * T
            now = clock()
            if deadline > now:
                self.sleep(deadline - now)
            wake = clock()
            jump = getattr(s, "clock_jump", lambda: 0.0)()
            if abs(jump) > abs(self._clock_jump):  # reported; the signing clock ignores it
                self._clock_jump = jump
            late = math.floor((wake - deadline) / T)  # this process did not run (the record)
            want = k + 1 - lag  # the status that ends robot period k - lag
            had = self.odo.periods
            # Woken late, the robot may have been held up by the same hiccup: give its status
            # a moment, but leave the command time to reach the robot before its next tick.
            listen = max(deadline + self.window * T, min(wake + self.MIN_WAIT * T,
                                                         deadline + self.LAST_CALL * T))
            # Following a robot behind (lag), listen for its next status too: when it has
            # caught up that one comes in the window, and taking the older one waiting
            # would answer every status a period late from then on.
            wait_for = want + (lag > 0)
            try:
                self._absorb(s.receive_until(listen, lambda m, w=wait_for: self._awaited(m, w)))
            except LinkError as exc:
                reason, self.link_error = "link-error", exc.strerror or str(exc)
                break
            heard = self.odo.periods > had  # a newer STATUS came in this period
            if late >= 1:
                self._stall("pc", k, late)
            if heard and consecutive >= 2:  # the robot speaks again after a silence
                self._stall("robot-silent", k, consecutive,
                            motors_held_off=consecutive >= self.link_loss)
            if heard:
                consecutive = 0
            fresh = self.odo.periods >= want
            if fresh:
                behind_run = 0
                if self.odo.periods > want:  # the robot is ahead of us: catch up
                    ahead = self.odo.periods - want
                    back = min(lag, ahead)  # first undo what it fell behind before
                    lag, ahead = lag - back, ahead - back
                    misses += ahead
                    k += ahead
                    deadline = t0 + k * T
            elif heard:
                # Statuses come, but older than the schedule expects.  Once or twice, it is
                # a late status or a robot running late (it makes its ticks up); BEHIND
                # periods in a row, the robot's clock is behind ours (it lost ticks in a
                # stall): follow it from here.
                behind_run += 1
                if behind_run >= self.BEHIND:
                    behind = want - self.odo.periods
                    lag, behind_run, fresh = lag + behind, 0, True
                    self._stall("robot-behind", k, behind)
                    # (its ticks may have a new phase too: the slew follows it; a status
                    # that comes after the window is taken at the next wake-up meanwhile)
            want = k + 1 - lag
            if fresh:
                err = (self._arrival - deadline - self.LEAD) if self._arrival > wake \
                    else -self.LEAD
                t0 += min(max(self.SLEW_GAIN * err, -self.MAX_SLEW), self.MAX_SLEW)
                x, pose = self.odo.x.copy(), self.odo.pose.copy()
            else:
                timeouts += 1
                if not heard:
                    consecutive += 1
                    behind_run = 0
                if not heard and clock() - self._arrival >= self.link_timeout:
                    self.silent_periods = consecutive
                    reason = "link-lost"
                    break
                if consecutive >= self.link_loss:
                    # Silent this long, the robot is stalled or out of reach: stop driving it
                    # on dead reckoning.  Motors off, so that what it reads when it comes back
                    # is a stop; its next STATUS resumes the run from the measured pose.
                    try:
                        s.send_stop(self._status.seq, self._status.t_ms)
                    except LinkError as exc:
                        reason, self.link_error = "link-error", exc.strerror or str(exc)
                        break
                    self._held += 1
                    prev_wake = wake
                    if self.should_stop is not None and self.should_stop():
                        reason = "interrupted"
                        break
                    k += 1
                    if k >= n:
                        reason = "duration"
                        break
                    continue
                gap = want - self.odo.periods  # dead reckoning; a late status is one behind
                pose = self.odo.predict(min(gap, 1) if heard else gap)
            robot_pose = self._poses.get(self._status.t_ms) if fresh else None
            reported = self._in_run_frame(robot_pose.pose) if robot_pose is not None else None
            if self.pose_source == "robot" and reported is not None:
                pose = reported
            t = k * T
            ready = clock()
            # the robot's own pose and twist (the emulator's ground truth), if they came
            truth_twist = robot_pose.twist if robot_pose is not None else NAN3
            if self.onboard:
                ctrl.applied = self._status.u
            p = cascade.step(t, pose, x, truth_twist)
            if self._foreign:
                reason, self.foreign_at = "foreign-commands", k
                break
            if self.onboard and not self._acked and k >= self.NOT_ONBOARD:
                reason = "not-onboard"  # REFERENCEs ignored: no controller on the robot
                break
            if self._unapplied >= self.not_applied:
                reason = "not-applied"  # held back, jammed, or rejected as stale
                break
            st = self._status
            try:
                if self.onboard:
                    self._remember(s.send_reference(ctrl.xbar, st.seq, st.t_ms), None)
                else:
                    self._remember(s.send_command(p.u, st.seq, st.t_ms), p.u)
            except LinkError as exc:
                reason, self.link_error = "link-error", exc.strerror or str(exc)
                break
            sent = clock()
            compute = sent - ready
            if sent > deadline + T:
                misses += 1
            period = wake - prev_wake if prev_wake is not None else math.nan
            jitter = wake - deadline
            prev_wake = wake
            jitters.append(jitter)
            computes.append(compute)
            if not math.isnan(period):
                periods.append(period)
            c = s.decoder.counters()
            log.write((
                *p.row, *self._status.u,
                *(reported if reported is not None else NAN3), self._status.t_ms / 1000.0,
                self._status.seq, int(fresh), period, jitter, compute, misses, timeouts,
                c["frames"], c["seq_lost"], c["crc_errors"], c["framing_errors"],
                self._robot_stale, self._robot_watchdog,
            ))
            if self.on_period is not None:
                self.on_period({
                    "k": k, "t": t, "period": period, "jitter": jitter, "compute": compute,
                    "deadline_misses": misses, "timeouts": timeouts, "fresh": fresh,
                    "lost": c["seq_lost"], "crc": c["crc_errors"],
                    "framing": c["framing_errors"], "robot_stale": self._robot_stale,
                    "goal": getattr(guidance, "index", None),
                    "goals": len(getattr(guidance, "goals", ())) or None,
                })
            if cascade.finished(t):
                reason = "done"
                break
            if self.should_stop is not None and self.should_stop():
                reason = "interrupted"
                break
            k += 1
            if k >= n:
                reason = "duration"
                break
        self.summary = self._summarise(k, misses, timeouts, cascade.nonfinite, jitters, computes,
                                       periods, first_seq)
        return reason

    def _stall(self, side: str, k: int, periods: int, **more) -> None:
        """Record an interruption of the periods and how the run went on: ``side`` "pc"
        (this process woke ``periods`` late), "robot-silent" (no STATUS for ``periods``
        periods, then statuses again) or "robot-behind" (the robot's clock fell
        ``periods`` behind this schedule); ``k`` the period the run went on with, and
        whether the robot's watchdog had cut the motors (the next command enables them
        again)."""
        self._stall_counts[side] = self._stall_counts.get(side, 0) + 1
        # Commands sent across a stall answered statuses the robot had left behind (or none
        # came): they die by freshness, which is the stall, reported here, not a takeover or
        # a jammed stream; the not-applied count starts again from the next fresh command.
        self._pending.clear()
        self._unapplied = 0
        if len(self.stalls) < self.MAX_STALLS:
            self.stalls.append({"side": side, "period": k, "periods": periods,
                                "robot_t_s": self._status.t_ms / 1000.0,
                                "robot_watchdog": bool(self._status.flags & StatusFlag.WATCHDOG),
                                **more})

    def _summarise(self, k, misses, timeouts, nonfinite, jitters, computes, periods,
                   first_seq) -> dict:
        c = self.session.counters()
        nxt = self.session.decoder.next_seq
        return {
            "periods": k + 1, "deadline_misses": misses, "timeouts": timeouts,
            "nonfinite_commands": nonfinite, "robot_stale": self._robot_stale,
            "link_error": self.link_error,
            "foreign_statuses": self._foreign, "foreign": self._foreign_why,
            "foreign_detected_period": self.foreign_at,
            "foreign_status_t_ms": self._foreign_t_ms,
            "robot_watchdog": self._robot_watchdog, "link": c,
            "stalls": self.stalls, "stall_counts": self._stall_counts,
            "held_off_periods": self._held, "silent_periods": self.silent_periods,
            "unapplied_commands": self._unapplied_total,
            "pc_clock_jump_s": self._clock_jump,
            # errors between the origin status and the last valid frame, for exact accounting
            "link_at_last_frame": self.session.decoder.counters(at_last_frame=True),
            "first_seq": first_seq, "last_seq": (nxt - 1) & 0xFFFF if nxt is not None else None,
            "jitter_s": _spread(jitters), "compute_s": _spread(computes),
            "period_s": _spread(periods),
            "robot": {"period_ms": self.robot.period_ms, "watchdog_ms": self.robot.watchdog_ms,
                      "counts_per_rev": self.robot.counts_per_rev},
        }

    # -- stop ----------------------------------------------------------
    def _stop_motors(self, repeats: int = 3) -> None:
        """Motors off: the command goes out ``repeats`` times, one period apart."""
        st = getattr(self, "_status", None)
        seq, t_ms = (st.seq, st.t_ms) if st is not None else (0, 0)
        for i in range(repeats):
            try:
                self.session.send_stop(seq, t_ms)
            except LinkError:
                return
            if i + 1 < repeats:
                self.sleep(self.T)
