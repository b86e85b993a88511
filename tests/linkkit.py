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
