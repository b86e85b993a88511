"""Link keys (docs/protocol.md, "Threat model"): 32 random bytes in a file only its owner reads.

:func:`generate_key_file` writes a new key atomically with mode 0600;
:func:`load_key` reads one back and refuses, with a one-line
:class:`KeyFileError`, a file that group or others may read or write and a
file of the wrong size.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from ..errors import InputError
from .codec import KEY_SIZE

__all__ = ["KeyFileError", "generate_key_file", "load_key"]


class KeyFileError(InputError):
    """A key file that cannot be used (missing, too open, wrong size)."""


def generate_key_file(path, overwrite: bool = False) -> Path:
    """Write a new key (``os.urandom``) to ``path`` with mode 0600, atomically.

    The key is written to a temporary file created 0600 in the same directory,
    flushed to disk, then renamed over ``path``; an existing ``path`` is kept
    (:class:`KeyFileError`) unless ``overwrite``.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise KeyFileError(f"{path}: exists; not replacing a key (overwrite=True to do so)")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.fchmod(fd, 0o600)  # whatever the umask
        data = os.urandom(KEY_SIZE)
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        tmp.unlink(missing_ok=True)
        raise
    os.close(fd)
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def load_key(path) -> bytes:
    """The 32-byte key in ``path``; :class:`KeyFileError` if missing, readable or writable
    by group or others, or not exactly 32 bytes."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError as exc:
        raise KeyFileError(f"{path}: cannot open key file: {exc.strerror}") from None
    try:
        st = os.fstat(fd)  # the file opened, not a name that may change under us
        if not stat.S_ISREG(st.st_mode):
            raise KeyFileError(f"{path}: not a regular file")
        if st.st_mode & 0o077:
            raise KeyFileError(f"{path}: mode {stat.S_IMODE(st.st_mode):04o}, group/others "
                               f"may access the key; chmod 600 {path}")
        data = os.read(fd, KEY_SIZE + 1)
    finally:
        os.close(fd)
    if len(data) != KEY_SIZE:
        raise KeyFileError(f"{path}: {len(data) if len(data) <= KEY_SIZE else 'more than 32'} "
                           f"bytes, a link key has exactly {KEY_SIZE}")
    return data
