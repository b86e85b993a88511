"""Byte transports for the robot link: a serial device (pyserial) or a pseudo-terminal.

Both offer the same small interface, built for a loop that waits on its own
deadlines: ``read(timeout)`` returns whatever bytes arrive within ``timeout``
[s] (possibly none), ``write(data)`` sends a whole frame or raises
:class:`LinkError`, ``close()``.  Waiting uses ``select`` on the descriptor
(POSIX).

``open_transport("pty")`` creates a pseudo-terminal pair for the robot
emulator: the emulator keeps the master side, and any program opens the
slave path as if it were the radio's serial device.
"""

from __future__ import annotations

import errno
import os
import select
import tty

import serial

__all__ = ["LinkError", "SerialTransport", "FdTransport", "open_pty", "open_transport"]

DEFAULT_BAUD = 57600  # the paper's XBee link


class LinkError(OSError):
    """The link device failed or went away."""


class SerialTransport:
    """A serial device (or pty slave) through pyserial, 8N1, no flow control.

    Parameters
    ----------
    port : str
        Device path, e.g. ``/dev/ttyUSB0`` or a pty slave ``/dev/pts/3``.
    baud : int
        Bit rate [bit/s] (ignored by ptys).
    write_timeout : float
        Longest wait for a frame to leave [s]; past it the write fails.
    """

    def __init__(self, port: str, baud: int = DEFAULT_BAUD, write_timeout: float = 0.1) -> None:
        try:
            self._ser = serial.Serial(port, baudrate=baud, timeout=0, write_timeout=write_timeout)
        except (serial.SerialException, ValueError) as exc:
            # pyserial nests the OS error's text in its own; say it once
            cause = exc.__context__ if isinstance(exc.__context__, OSError) else None
            reason = cause.strerror if cause is not None and cause.strerror else str(exc)
            raise LinkError(errno.ENODEV, f"cannot open {port}: {reason}") from exc
        self.port, self.write_timeout = port, float(write_timeout)

    def fileno(self) -> int:
        return self._ser.fileno()

    def read(self, timeout: float) -> bytes:
        """Bytes that arrive within ``timeout`` [s] (returns as soon as any are there)."""
        try:
            ready, _, _ = select.select([self._ser.fileno()], [], [], max(0.0, timeout))
            if not ready:
                return b""
            return bytes(self._ser.read(max(1, self._ser.in_waiting)))
        except (serial.SerialException, OSError) as exc:
            raise LinkError(errno.EIO, f"{self.port}: read failed: {exc.strerror or exc}") from exc

    def write(self, data: bytes) -> None:
        """Send all of ``data``; fail only when the device takes none of it for
        ``write_timeout`` [s].  (pyserial's own timeout runs on the wall clock from the start
        of the call: a process stopped or descheduled in the middle of a write that went
        through would report a timeout for a link that works.)"""
        fd, view = self._ser.fileno(), memoryview(bytes(data))
        while view:
            try:
                view = view[os.write(fd, view):]
            except (BlockingIOError, InterruptedError):
                pass
            except OSError as exc:
                raise LinkError(exc.errno or errno.EIO,
                                f"{self.port}: write failed: {exc.strerror or exc}") from exc
            if view and not select.select([], [fd], [], self.write_timeout)[1]:
                raise LinkError(errno.ETIMEDOUT, f"{self.port}: write failed: the device took "
                                f"no data for {self.write_timeout:g} s")

    def discard_input(self) -> None:
        """Drop bytes received but not read (stale frames from before we started)."""
        self._ser.reset_input_buffer()

    def close(self) -> None:
        self._ser.close()


class FdTransport:
    """A raw file descriptor (the master side of a pty), non-blocking.

    ``write`` never blocks: when nobody drains the other side and the kernel
    buffer is full, the frame is dropped and counted in ``tx_overflow`` (a
    radio with nobody listening loses frames too).
    """

    def __init__(self, fd: int, keep_open: tuple[int, ...] = (), name: str = "fd") -> None:
        self._fd = fd
        self._keep = keep_open
        self.port = name
        self.tx_overflow = 0
        os.set_blocking(fd, False)

    def fileno(self) -> int:
        return self._fd

    def read(self, timeout: float) -> bytes:
        ready, _, _ = select.select([self._fd], [], [], max(0.0, timeout))
        if not ready:
            return b""
        try:
            return os.read(self._fd, 4096)
        except BlockingIOError:
            return b""
        except OSError as exc:
            raise LinkError(exc.errno or errno.EIO,
                            f"{self.port}: read failed: {exc.strerror or exc}") from exc

    def write(self, data: bytes) -> None:
        try:
            n = os.write(self._fd, data)
        except BlockingIOError:
            self.tx_overflow += 1
            return
        except OSError as exc:
            raise LinkError(exc.errno or errno.EIO,
                            f"{self.port}: write failed: {exc.strerror or exc}") from exc
        if n < len(data):  # the rest would be a torn frame; the far decoder resynchronises
            self.tx_overflow += 1

    def discard_input(self) -> None:
        while self.read(0.0):
            pass

    def close(self) -> None:
        for fd in (self._fd, *self._keep):
            try:
                os.close(fd)
            except OSError:
                pass


def open_pty() -> tuple[FdTransport, str]:
    """A new pseudo-terminal: (transport on the master side, path of the slave side).

    The slave is put in raw mode (no echo, no line editing, no CR/LF
    translation: every byte value passes) and held open here, so that the
    other program may open and close it at will without hanging the master up.
    """
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    return FdTransport(master, keep_open=(slave,), name=path), path


def open_transport(port: str, baud: int = DEFAULT_BAUD):
    """``"pty"``: a new pty pair (returns the master side); else a serial device."""
    if port == "pty":
        return open_pty()[0]
    return SerialTransport(port, baud)
