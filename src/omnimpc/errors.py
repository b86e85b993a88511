"""Exceptions of omnimpc; each subclasses a builtin so callers can catch either."""

from __future__ import annotations

__all__ = ["ParameterError", "InputError", "CompensationWarning"]


class ParameterError(ValueError):
    """A parameter is out of range; ``field`` and ``value`` say which and what."""

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field} = {value!r}: {reason}")


class InputError(ValueError):
    """Bad data given to a command (a malformed line, a wrong shape)."""


class CompensationWarning(UserWarning):
    """A controller compensates the friction in another form than the parameters give it
    (omnimpc.design.controller_data: per-wheel friction, a per-axis controller)."""
