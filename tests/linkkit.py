"""What the link tests share: a scripted transport, the CRC from its definition, process
clean-up."""


class ScriptedLink:
    """A transport whose clock moves only while the emulator waits; bytes arrive on schedule."""

    def __init__(self, inbox):
        self.now = 0.0
        self.inbox = sorted(inbox)
        self.sent = []

    def clock(self):
        return self.now

    def read(self, timeout):
        end = self.now + timeout
        if self.inbox and self.inbox[0][0] <= end:
            t, data = self.inbox.pop(0)
            self.now = max(self.now, t)
            return data
        self.now = end
        return b""

    def write(self, data):
        self.sent.append((self.now, data))


def crc_bitwise(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX from its definition: reflected 0x1021 (0x8408), init 0xFFFF."""
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc


def stop_process(p, err=None, timeout: float = 20) -> None:
    """Terminate ``p`` if it still runs; close its stdout and the stderr file ``err``."""
    if p.poll() is None:
        p.terminate()
        p.wait(timeout)
    if p.stdout is not None:
        p.stdout.close()
    if err is not None:
        err.close()


class _End:
    """One end of :class:`VirtualLink`: bytes written arrive at the other end after the
    link's latency."""

    def __init__(self, link, peer_inbox):
        self.link, self._peer, self.inbox, self.port = link, peer_inbox, [], "virtual"

    def write(self, data):
        self._peer.append((self.link.now + self.link.latency, bytes(data)))

    def take(self, until):
        """The bytes that have arrived by ``until`` [s], in order."""
        got = b"".join(d for t, d in self.inbox if t <= until)
        self.inbox[:] = [(t, d) for t, d in self.inbox if t > until]
        return got


class VirtualLink:
    """A supervisor and a :class:`~omnimpc.link.emulator.RobotEmulator` on one virtual clock.

    The supervisor's transport (``pc``), clock (``clock``) and sleep (``sleep``) move the
    clock; the emulator runs its periods as its ``run`` loop does (absolute deadlines,
    bytes found waiting at a late tick count for the period being closed).  Stalls are
    scheduled in advance, so a test is the same on every machine:

    * ``robot_stalls``: (start, seconds, makes_up) - the robot does nothing for
      ``seconds``; then it makes up the missed ticks in a burst (``makes_up``, the
      emulator's own behaviour) or has lost them (its clock is behind by the stall, as a
      board whose tick interrupts coalesced);
    * ``pc_stalls``: (start, seconds) - a sleep of the supervisor that covers ``start``
      lasts ``seconds`` longer (the process was stopped).
    """

    def __init__(self, emulator_factory, robot_stalls=(), pc_stalls=(), latency=0.001):
        self.now, self.latency = 0.0, latency
        self.pc = _End(self, [])
        self._robot_in = []
        self.pc._peer = self._robot_in
        robot_end = _End(self, self.pc.inbox)
        robot_end.read = lambda timeout: b""  # the robot is driven from here, not by run()
        self.emu = emulator_factory(robot_end, self.clock)
        self.emu.T0, self.tick = 0.0, 0
        self.robot_stalls = sorted(robot_stalls)
        self.pc_stalls = sorted(pc_stalls)
        self.emu._send_tick(0)
        self.emu._flush(0.0)
        self.pc.read = self._pc_read
        self.pc.discard_input = lambda: self.pc.take(self.now)
        self.pc.close = lambda: None

    def clock(self):
        return self.now

    def _stall_at(self, t):
        for a, d, makes_up in self.robot_stalls:
            if a <= t < a + d:
                return a, d, makes_up
        return None

    def _robot_until(self, until):
        """Run the robot's events (arrivals, ticks) up to ``until`` [s]."""
        emu, T = self.emu, self.emu.T
        while True:
            next_tick = emu.T0 + (self.tick + 1) * T
            nxt = min([next_tick] + [t for t, _ in self._robot_in])
            if nxt > until:
                return
            stall = self._stall_at(nxt)
            if stall is not None:  # nothing happens on the robot until the stall ends
                a, d, makes_up = stall
                resume = a + d
                if resume > until:
                    return
                self.robot_stalls.remove(stall)
                if not makes_up:  # the ticks of the stall are lost: its clock lags
                    emu.T0 += d
                self.now = max(self.now, resume)
                self._robot_catch_up(resume)
                continue
            self.now = max(self.now, nxt)
            if nxt == next_tick:
                self._robot_catch_up(nxt)
            else:
                data = b"".join(d for t, d in self._robot_in if t <= nxt)
                self._robot_in[:] = [(t, d) for t, d in self._robot_in if t > nxt]
                emu._receive(data, nxt)
                emu._flush(nxt)

    def _robot_catch_up(self, now):
        """The emulator's run loop at ``now``: every tick that is due, in turn."""
        emu, T = self.emu, self.emu.T
        while now >= emu.T0 + (self.tick + 1) * T:
            data = b"".join(d for t, d in self._robot_in if t <= now)
            self._robot_in[:] = [(t, d) for t, d in self._robot_in if t > now]
            if data:
                emu._receive(data, now, t_max=(self.tick + 1) * T)
            emu._end_period(self.tick)
            self.tick += 1
            emu._send_tick(self.tick)
            emu._flush(now)
        data = b"".join(d for t, d in self._robot_in if t <= now)
        self._robot_in[:] = [(t, d) for t, d in self._robot_in if t > now]
        if data:
            emu._receive(data, now)
            emu._flush(now)

    def _pc_read(self, timeout):
        end = self.now + max(0.0, timeout)
        while True:
            first = min((t for t, _ in self.pc.inbox), default=None)
            if first is not None and first <= self.now:
                return self.pc.take(self.now)
            step = end if first is None else min(end, first)
            self._robot_until(step)
            first = min((t for t, _ in self.pc.inbox), default=None)
            if first is not None and first <= step:
                self.now = max(self.now, first)
                return self.pc.take(self.now)
            self.now = max(self.now, step)
            if self.now >= end:
                return b""

    def run_robot(self, seconds):
        """The robot alone for ``seconds`` more (after the supervisor is gone)."""
        end = self.now + seconds
        self._robot_until(end)
        self.now = max(self.now, end)

    def sleep(self, seconds):
        end = self.now + seconds
        for a, d in list(self.pc_stalls):
            if self.now <= a < end:  # stopped in its sleep: it wakes that much later
                self.pc_stalls.remove((a, d))
                end += d
        self._robot_until(end)
        self.now = max(self.now, end)
