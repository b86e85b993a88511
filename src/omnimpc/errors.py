"""Exceptions of omnimpc; each subclasses a builtin so callers can catch either."""

from __future__ import annotations

__all__ = ["ParameterError", "InputError", "UsageError", "MissingExtraError", "require_extra",
           "has_extra", "CompensationWarning"]

#: optional extra -> the modules it installs (pyproject.toml [project.optional-dependencies])
EXTRAS = {
    "lmi": ("cvxpy", "clarabel"),
    "mujoco": ("mujoco",),
    "sweep": ("dask", "distributed", "pyarrow"),
}


class ParameterError(ValueError):
    """A parameter is out of range; ``field`` and ``value`` say which and what."""

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field} = {value!r}: {reason}")


class InputError(ValueError):
    """Bad data given to a command (a malformed line, a wrong shape)."""


class UsageError(ValueError):
    """A command line that argparse alone cannot judge (arguments needed together): exit 2."""


class MissingExtraError(ImportError):
    """A feature needs an optional extra that is not installed; the message says which.

    ``extra`` is the extra's name (``"lmi"``, ``"mujoco"``, ``"sweep"``), ``what`` the
    feature that needs it.
    """

    def __init__(self, what: str, extra: str, module: str | None = None) -> None:
        self.what = what
        self.extra = extra
        super().__init__(f"{what} needs the optional extra [{extra}]: "
                         f"pip install 'omnimpc[{extra}]'", name=module)


def has_extra(extra: str) -> bool:
    """Whether every module of optional extra ``extra`` can be imported (without importing)."""
    import sys
    from importlib.util import find_spec

    def importable(m: str) -> bool:
        if m in sys.modules:  # None there means "import fails" (tests patch it so)
            return sys.modules[m] is not None
        try:
            return find_spec(m) is not None
        except (ImportError, ValueError):
            return False

    return all(importable(m) for m in EXTRAS[extra])


def require_extra(extra: str, what: str) -> None:
    """Import the modules of ``extra``, or raise :class:`MissingExtraError` for ``what``."""
    import importlib

    for m in EXTRAS[extra]:
        try:
            importlib.import_module(m)
        except ImportError as exc:
            raise MissingExtraError(what, extra, exc.name or m) from None


class CompensationWarning(UserWarning):
    """A controller compensates the friction in another form than the parameters give it
    (omnimpc.design.controller_data: per-wheel friction, a per-axis controller)."""
