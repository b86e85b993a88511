"""The ``omnimpc`` command line: one module per group of verbs, one error rule for all.

=============  ==========================================
module         verbs
=============  ==========================================
``model``      ``params``, ``model``, ``solve``
``reproduce``  ``reproduce``, ``compare``
``link``       ``robot-sim``, ``run``, ``link-test``
``identify``   ``identify plan|simulate|fit``
``export``     ``export``
``sweep``      ``sweep``
``logs``       ``log convert`` (and ``--mcap``/``--live`` of the verbs above)
=============  ==========================================

Every user error -- a bad value, file, line or option, an unreadable or
unwritable path -- is one ``omnimpc: error: ...`` line on stderr and the exit
status of :mod:`omnimpc.cli._common` (0 ok, 1 bad input or failed run,
2 usage, 3 link failure, 130 interrupted); never a traceback.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from ..errors import CompensationWarning, InputError, MissingExtraError, ParameterError, UsageError
from . import export, identify, link, logs, model, reproduce, sweep
from ._common import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_LINK, EXIT_USAGE, error, shorten, warn

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as one ``omnimpc: error: ...`` line (exit status 2)."""

    def error(self, message: str):
        where = self.prog.removeprefix("omnimpc").strip()  # error() adds "omnimpc: "
        error(f"{where + ': ' if where else ''}{shorten(message, 300)} (see {self.prog} --help)")
        raise SystemExit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="omnimpc",
        description="Friction-compensated MPC for three-wheeled omnidirectional robots.",
        epilog="exit status: 0 ok, 1 bad input or failed run, 2 usage, 3 link failure, "
               "130 interrupted",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for group in (model, reproduce, link, identify, export, sweep, logs):
        group.add_parsers(sub)
    return parser


def _describe_os_error(exc: OSError) -> str:
    where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
    return f"{where}{exc.strerror or exc}"


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    if issubclass(category, CompensationWarning):
        warn(str(message))
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``omnimpc`` console script; returns the exit status."""
    from ..link.transport import LinkError

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already reported
        return int(exc.code or 0)
    try:
        with warnings.catch_warnings():  # the library's warnings as one line each, once
            warnings.simplefilter("once", CompensationWarning)
            warnings.showwarning = _show_warning
            return args.func(args)
    except UsageError as exc:
        error(f"{args.command}: {shorten(str(exc), 300)} (see omnimpc {args.command} --help)")
        return EXIT_USAGE
    except (ParameterError, InputError) as exc:
        error(shorten(str(exc), 400))
        return EXIT_FAILED
    except MissingExtraError as exc:  # before OSError/ImportError handling: one line
        error(str(exc))
        return EXIT_FAILED
    except LinkError as exc:  # an OSError too: the link's own status first
        error(shorten(exc.strerror or str(exc), 400))
        return EXIT_LINK
    except UnicodeDecodeError as exc:
        error(f"not UTF-8 text: byte 0x{exc.object[exc.start]:02x} at offset {exc.start}")
        return EXIT_FAILED
    except OSError as exc:
        error(_describe_os_error(exc))
        return EXIT_FAILED
    except KeyboardInterrupt:
        error("interrupted")
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
