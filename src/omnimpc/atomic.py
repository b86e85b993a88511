"""One atomic writer for every output: a temporary file beside the target, then a rename.

A failure (a full disk, Ctrl-C, an exception in the producer) never leaves a half-written or
misleading file, and the temporary file is removed.  The result gets the mode a plain
``open(path, "w")`` would give (0666 less the umask; an existing file's mode is kept), not
the 0600 of ``mkstemp``: a report must not be unreadable where its neighbours are not.
Key files are the exception and are written by :mod:`omnimpc.link.keys` (0600 from the start).
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path

__all__ = ["atomic_path", "default_mode"]


def default_mode() -> int:
    """0666 less the process umask (what ``open(path, "w")`` creates)."""
    mask = os.umask(0o022)  # read it: the only portable way is to set and restore
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path in ``path``'s directory; on success rename it onto ``path``.

    The producer writes the temporary path however it likes (``open``, ``savefig``,
    pyarrow).  Raises what the producer or the rename raises, after removing the
    temporary file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        try:
            mode = stat.S_IMODE(path.stat().st_mode)
        except FileNotFoundError:
            mode = default_mode()
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
