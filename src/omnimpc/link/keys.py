"""Link keys (docs/protocol.md, "Threat model"): 32 random bytes in a file only its owner reads.

:func:`generate_key_file` creates a new key with mode 0600 from the start
(``O_EXCL``: an existing file, or one created meanwhile, is never replaced
unless asked); :func:`load_key` reads one back and refuses, with a one-line
:class:`KeyFileError`, anything but a regular file (a FIFO, a device, a
symbolic link: opened without following it and without waiting), a file of
another owner, one that group or others may read or write, one in a directory
that group or others may write (they could swap it), and a file of the wrong
size.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from ..errors import InputError
from .codec import KEY_SIZE

__all__ = ["KeyFileError", "generate_key_file", "load_key"]


class KeyFileError(InputError):
    """A key file that cannot be used (missing, too open, wrong size)."""


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def generate_key_file(path, overwrite: bool = False) -> Path:
    """Write a new key (``os.urandom``) to ``path`` with mode 0600 from the start.

    Without ``overwrite`` the file is created with ``O_EXCL | O_NOFOLLOW``: an
    existing ``path`` (or one created between a check and the write, or a symbolic
    link) is kept and :class:`KeyFileError` raised.  With ``overwrite`` the key goes to
    a temporary file (``O_EXCL``, 0600) in the same directory, flushed, then renamed
    over ``path``.
    """
    path = Path(path)
    data = os.urandom(KEY_SIZE)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    target = path if not overwrite else path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        fd = os.open(target, flags, 0o600)
    except FileExistsError:
        raise KeyFileError(f"{path}: exists; not replacing a key (overwrite=True to do "
                           "so)") from None
    except OSError as exc:
        raise KeyFileError(f"{path}: cannot create key file: {exc.strerror}") from None
    try:
        os.fchmod(fd, 0o600)  # whatever the umask
        _write_all(fd, data)
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        target.unlink(missing_ok=True)
        raise
    os.close(fd)
    if overwrite:
        try:
            os.replace(target, path)
        except BaseException:
            target.unlink(missing_ok=True)
            raise
    return path


def load_key(path) -> bytes:
    """The 32-byte key in ``path``; :class:`KeyFileError` (module docstring) otherwise."""
    path = Path(path)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)  # a FIFO opens at once (no writer needed), never hangs
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise KeyFileError(f"{path}: a symbolic link; give the key file itself") from None
        raise KeyFileError(f"{path}: cannot open key file: {exc.strerror}") from None
    try:
        st = os.fstat(fd)  # the file opened, not a name that may change under us
        if not stat.S_ISREG(st.st_mode):
            raise KeyFileError(f"{path}: not a regular file (a key file is 32 bytes on disk)")
        if st.st_uid != os.geteuid():
            raise KeyFileError(f"{path}: owned by uid {st.st_uid}, not by this user "
                               f"({os.geteuid()})")
        if st.st_mode & 0o077:
            raise KeyFileError(f"{path}: mode {stat.S_IMODE(st.st_mode):04o}, group/others "
                               f"may access the key; chmod 600 {path}")
        parent = os.stat(path.parent if str(path.parent) else ".")
        if parent.st_mode & 0o022:
            raise KeyFileError(f"{path}: its directory {path.parent} is writable by group or "
                               f"others (mode {stat.S_IMODE(parent.st_mode):04o}), who could "
                               "replace the key; keep it in a directory only you may write")
        data = os.read(fd, KEY_SIZE + 1)
    finally:
        os.close(fd)
    if len(data) != KEY_SIZE:
        raise KeyFileError(f"{path}: {len(data) if len(data) <= KEY_SIZE else 'more than 32'} "
                           f"bytes, a link key has exactly {KEY_SIZE}")
    return data
