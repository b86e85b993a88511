"""Robot emulator: the simulated plant behind the link protocol, on its own time base.

What a robot's firmware does, in Python, with :class:`omnimpc.plant.Plant`
as the robot:

* every period T_s (absolute deadlines on ``time.monotonic``, 50 ms by
  default) it ends the period: drives the plant over it, reads the encoders,
  and sends STATUS (time stamp, cumulative encoder counts, applied voltages,
  flags) and POSE (the plant's true pose and twist: ground truth, flag
  EMULATED);
* between ticks it decodes what arrives: COMMAND frames are stamped with
  their arrival time, PING frames are answered at once with PONG (which
  also describes the robot: period, watchdog, encoder resolution).  Bytes
  found waiting when a tick is handled late count for the period being
  closed (a UART interrupt would have taken them in time);
* the watchdog: once no valid COMMAND has arrived for ``watchdog`` seconds
  (default 3 periods) the motors are zeroed and STATUS carries WATCHDOG,
  until a valid command arrives again.  At power-up the watchdog is tripped.

When a command takes effect (``apply``):

* ``"tick"`` (default): the newest command that arrived during period k
  drives all of period k, as if it had arrived at its start - the
  zero-latency assumption of the in-process runner (and of the paper's
  zero-order hold), so a supervisor that answers every STATUS before the
  next tick reproduces ``run_closed_loop`` exactly.  A period with no fresh
  command holds the previous voltages (STALE), or zeroes them once the
  watchdog time has passed at the period's start: the motors stop within
  the watchdog time plus one period of the last command.
* ``"arrival"``: a command takes effect when it arrives; the first part of
  the period keeps the previous voltages (a robot that updates its PWM on
  receipt), and the watchdog cuts exactly ``watchdog`` after the last one.

Faults (loss, bit corruption, delay) are injected by
:class:`~omnimpc.link.faults.FaultInjector` on every frame sent.  The
per-period CSV log (``log_path``, :data:`EMULATOR_COLUMNS`) records what was
applied and why, flushed row by row.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..experiments.setup import ROBOT
from ..log import EMULATOR_COLUMNS, EMULATOR_SCHEMA, CsvLog
from ..params import TABLE_I, RobotParams
from ..plant import Plant, PlantConfig
from . import codec
from .codec import CMD_ENABLE, StatusFlag
from .faults import FaultConfig, FaultInjector

__all__ = ["RobotEmulator", "EMULATOR_COLUMNS"]

_ZERO = (0.0, 0.0, 0.0)
# states of the motor drive
_DRIVE, _OFF, _WATCHDOG = "drive", "off", "watchdog"


@dataclass
class _Arrival:
    t: float            # robot time of arrival [s]
    u: tuple            # commanded voltages [V]
    enable: bool
    seq: int
    status_seq: int


class RobotEmulator:
    """The simulated robot speaking the link protocol on ``transport``.

    Parameters
    ----------
    transport : FdTransport or SerialTransport
        The robot's end of the link.
    params : RobotParams
        The plant's parameters; T_s must be a whole number of milliseconds.
    plant_config : PlantConfig
        Default: the experiments' robot (stick-slip, armature dynamics,
        38 912-count encoders).  Encoders are required (``encoder_cpr``).
    watchdog : float or None
        Watchdog time [s]; default 3 T_s.
    apply : "tick" or "arrival"
        When a command takes effect (module docstring).
    faults : FaultConfig or None
        Injected faults; default none.
    log_path, fault_log_path : path or None
        Per-period CSV log; one CSV row per injected fault.
    clock : callable
        Monotonic clock [s].
    key : bytes or None
        The link key (32 bytes, :func:`omnimpc.link.keys.load_key`): then only
        signed, fresh commands of its holder are applied, every frame sent is
        signed, a new session nonce is drawn at start-up and a SESSION follows
        each PONG (docs/protocol.md section 8).  None: unauthenticated.
    """

    def __init__(self, transport, params: RobotParams = TABLE_I,
                 plant_config: PlantConfig = ROBOT, *, watchdog: float | None = None,
                 apply: str = "tick", faults: FaultConfig | None = None, log_path=None,
                 fault_log_path=None, clock=time.monotonic, key: bytes | None = None,
                 plant=None) -> None:
        self.T = params.T_s
        self.period_ms = round(self.T * 1000.0)
        if self.period_ms < 1 or abs(self.period_ms / 1000.0 - self.T) > 1e-12:
            raise ParameterError("T_s", self.T, "the robot's time base needs whole milliseconds")
        sensor = plant.config if plant is not None else plant_config
        if sensor.encoder_cpr is None:
            raise ParameterError("encoder_cpr", None, "the emulator reports encoder counts")
        if sensor.noise_std != 0.0:
            raise ParameterError("noise_std", sensor.noise_std,
                                 "encoder counts carry no wheel-speed noise; use 0")
        self.watchdog = 3.0 * self.T if watchdog is None else float(watchdog)
        if not (math.isfinite(self.watchdog) and 0.0 < self.watchdog <= 60.0):
            raise ParameterError("watchdog", watchdog, "must be in (0, 60] s")
        if apply not in ("tick", "arrival"):
            raise ParameterError("apply", apply, "must be 'tick' or 'arrival'")
        self.apply = apply
        self.transport = transport
        self.params = params
        # a given plant (the MuJoCo robot, --plant mujoco) or omnimpc's own
        self.plant = plant if plant is not None else Plant(params, plant_config)
        self.plant.reset()
        self.cpr = sensor.encoder_cpr
        self.clock = clock
        self.faults = FaultInjector(faults or FaultConfig(), fault_log_path)
        self.auth = None
        if key is not None:
            self.auth = codec.Auth(key, link_id=1)
            self.auth.new_session()  # a robot (re)start is a new session
        self.decoder = codec.Decoder(self.auth)
        self._seq = codec.SeqCounter()
        self._outq: deque[tuple[float, bytes]] = deque()
        self._arrivals: list[_Arrival] = []
        self._u = _ZERO             # voltages at the end of the last period [V], unclipped
        self._state = _WATCHDOG     # power-up: no command yet
        self._cmd: _Arrival | None = None
        self._last_cmd: float | None = None
        self._status_seq = 0        # seq of the last STATUS sent
        self._period_info = {"fresh": False, "saturated": False}
        self.T0 = None
        self.stats = {"ticks": 0, "overruns": 0, "unexpected": 0, "pings": 0, "on_time": 0,
                      "stale": 0, "watchdog_periods": 0}
        self._log = CsvLog(log_path, columns=EMULATOR_SCHEMA, keep=False) \
            if log_path is not None else None

    # -- main loop -----------------------------------------------------
    def run(self, duration: float | None = None, should_stop=None) -> dict:
        """Run until ``should_stop()`` is true or ``duration`` [s] of robot time has passed."""
        T = self.T
        self.T0 = self.clock()
        tick = 0
        self._send_tick(0)
        self._flush(self.clock())
        try:
            while not (should_stop and should_stop()):
                now = self.clock()
                next_tick = self.T0 + (tick + 1) * T
                if now >= next_tick:
                    if now - next_tick > T:
                        self.stats["overruns"] += 1
                    # Bytes waiting now may have come before the tick while this process
                    # was not scheduled (a UART interrupt would have taken them in time):
                    # they count for the period being closed.
                    data = self.transport.read(0.0)
                    while data:
                        self._receive(data, now, t_max=(tick + 1) * T)
                        data = self.transport.read(0.0)
                    self._end_period(tick)
                    tick += 1
                    self._send_tick(tick)
                    self._flush(self.clock())
                    if duration is not None and tick * T >= duration - 1e-9:
                        break
                    continue
                wake = min(next_tick, self._outq[0][0]) if self._outq else next_tick
                data = self.transport.read(max(0.0, wake - now))
                if data:  # came before the tick (not yet handled) even if read after it
                    self._receive(data, self.clock(), t_max=(tick + 1) * T)
                self._flush(self.clock())
        finally:
            self.close()
        return self.summary()

    def summary(self) -> dict:
        """Counters: ticks, injected faults, the decoder's counters, late/stale periods."""
        out = dict(self.stats)
        out.update(self.faults.counts)
        out.update({f"rx_{k}": v for k, v in self.decoder.counters().items()})
        out["tx_overflow"] = getattr(self.transport, "tx_overflow", 0)
        return out

    def close(self) -> None:
        self.faults.close()
        if self._log is not None:
            self._log.close()
            self._log = None

    # -- receiving -----------------------------------------------------
    def _receive(self, data: bytes, now: float, t_max: float = math.inf) -> None:
        t = min(now - self.T0, t_max)  # robot time of arrival [s]
        for msg in self.decoder.feed(data):
            if isinstance(msg, codec.Command):
                if self.faults.drop_incoming(now, msg.seq, codec.MsgType.COMMAND):
                    continue
                self._arrivals.append(_Arrival(t, msg.u, bool(msg.flags & CMD_ENABLE), msg.seq,
                                               msg.status_seq))
            elif isinstance(msg, codec.Ping):
                self.stats["pings"] += 1
                self._send(codec.encode_pong(
                    self._seq.next(), msg.token, round(t * 1000.0) & 0xFFFFFFFF, self.period_ms,
                    min(round(self.watchdog * 1000.0), 0xFFFF), self.cpr,
                    self.decoder.counters(), auth=self.auth), now)
                if self.auth is not None:
                    self._send(codec.encode_session(self._seq.next(), msg.token,
                                                    self.auth.nonce, self.decoder.counters(),
                                                    auth=self.auth), now)
            else:  # robot -> PC frames coming back: an echoing or crossed link
                self.stats["unexpected"] += 1

    # -- the period ----------------------------------------------------
    def _hold(self, ta: float, tb: float, u, state, granular: bool):
        """Segments [(t_from, t_to, u, state)] holding ``u`` over [ta, tb] under the watchdog."""
        cut = -math.inf if self._last_cmd is None else self._last_cmd + self.watchdog
        if state == _WATCHDOG or cut >= tb or (granular and cut > ta):
            return [(ta, tb, u if state != _WATCHDOG else _ZERO, state)]
        if cut > ta:
            return [(ta, cut, u, state), (cut, tb, _ZERO, _WATCHDOG)]
        return [(ta, tb, _ZERO, _WATCHDOG)]

    def _end_period(self, k: int) -> None:
        """Drive the plant over period k, [k T, (k+1) T], with what arrived in it; log it."""
        t0, t1 = k * self.T, (k + 1) * self.T
        fresh = [a for a in self._arrivals if a.t <= t1]
        self._arrivals = [a for a in self._arrivals if a.t > t1]
        u, state = self._u, self._state
        if self.apply == "tick":
            if fresh:
                a = fresh[-1]
                self._cmd, self._last_cmd = a, a.t
                u, state = (a.u, _DRIVE) if a.enable else (_ZERO, _OFF)
                segments = [(t0, t1, u, state)]
            else:
                segments = self._hold(t0, t1, u, state, granular=True)
        else:
            segments, t = [], t0
            for a in fresh:
                segments += self._hold(t, max(t, a.t), u, state, granular=False)
                self._cmd, self._last_cmd = a, a.t
                u, state = (a.u, _DRIVE) if a.enable else (_ZERO, _OFF)
                t = max(t, a.t)
            segments += self._hold(t, t1, u, state, granular=False)
        zero_from = math.nan
        if self._state != _WATCHDOG:
            for ta, _, _, st in segments:
                if st == _WATCHDOG:
                    zero_from = ta
                    break
        u_max = self.params.u_max
        saturated = any(abs(v) > u_max for seg in segments for v in seg[2])
        if self.apply == "tick":
            self.plant.step(segments[0][2], self.T)  # exactly T_s, as run_closed_loop does
        else:
            for ta, tb, uu, _ in segments:
                if tb - ta > 1e-9:
                    self.plant.step(uu, tb - ta)
        self._u, self._state = segments[-1][2], segments[-1][3]
        self._period_info = {"fresh": bool(fresh), "saturated": saturated}
        on_time = bool(fresh) and fresh[-1].status_seq == self._status_seq
        self.stats["ticks"] += 1
        self.stats["on_time"] += on_time
        self.stats["stale"] += not fresh
        self.stats["watchdog_periods"] += self._state == _WATCHDOG
        self._log_period(k, t0, fresh, on_time, zero_from, saturated)

    def _applied(self) -> tuple:
        u_max = self.params.u_max
        return tuple(min(max(v, -u_max), u_max) for v in self._u)

    def _send_tick(self, k: int) -> None:
        """STATUS and POSE at the tick t = k T (end of period k-1)."""
        flags = StatusFlag.EMULATED
        if self._state == _DRIVE:
            flags |= StatusFlag.ENABLED
        if self._state == _WATCHDOG:
            flags |= StatusFlag.WATCHDOG
        if k == 0 or not self._period_info["fresh"]:
            flags |= StatusFlag.STALE
        if self._period_info["saturated"]:
            flags |= StatusFlag.SATURATED
        enc = getattr(self.plant, "encoders", None)  # the plant's own encoders
        if enc is not None:
            counts = enc.counts(self.plant.wheel_angle)
        else:  # the MuJoCo robot: count edges half a count from rest, as its _measure
            q = 2.0 * math.pi / self.cpr
            counts = [math.floor(a / q + float(getattr(self.plant, "COUNT_OFFSET", 0.0)))
                      for a in self.plant.wheel_angle]
        now = self.clock()
        self._status_seq = self._seq.next()
        cmd_seq = self._cmd.seq if self._cmd else 0
        self._send(codec.encode_status(self._status_seq, (k * self.period_ms) & 0xFFFFFFFF,
                                       [((c + 2**31) % 2**32) - 2**31 for c in counts],
                                       self._applied(), cmd_seq, int(flags), auth=self.auth),
                   now)
        self._send(codec.encode_pose(self._seq.next(), self.plant.pose, self.plant.state, k,
                                     auth=self.auth), now)

    # -- sending -------------------------------------------------------
    def _send(self, frame: bytes, now: float) -> None:
        out, release = self.faults.outgoing(frame, now)
        if out is not None:
            self._outq.append((release, out))

    def _flush(self, now: float) -> None:
        chunk = bytearray()
        while self._outq and self._outq[0][0] <= now:
            chunk += self._outq.popleft()[1]
        if chunk:
            self.transport.write(bytes(chunk))

    # -- log -----------------------------------------------------------
    def _log_period(self, k, t0, fresh, on_time, zero_from, saturated) -> None:
        if self._log is None:
            return
        u = self._applied()
        pose, twist = self.plant.pose, self.plant.state
        cmd = fresh[-1] if fresh else None
        f, rx = self.faults.counts, self.decoder.counters()
        row = (k, t0, self.clock(), *u, int(bool(fresh)),
               cmd.seq if cmd else -1, cmd.status_seq if cmd else -1, self._status_seq,
               int(on_time), self._last_cmd if self._last_cmd is not None else math.nan,
               zero_from, int(self._state == _WATCHDOG), int(self._state == _DRIVE),
               int(saturated), *map(float, pose), *map(float, np.asarray(twist)),
               f["tx_frames"], f["dropped"], f["corrupted"], f["delayed"], rx["frames"],
               rx["crc_errors"], rx["framing_errors"], rx["seq_lost"], f["rx_dropped"])
        self._log.write(row)
