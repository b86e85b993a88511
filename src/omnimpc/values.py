"""Value types with their ranges, declared once for every boundary.

A :class:`Spec` (:class:`Real`, :class:`Integer`, :class:`Choice`) is the one
declaration of what a value may be.  The same object

* checks a value that arrived parsed (a TOML key, a sweep axis, an API
  argument): :meth:`Spec.check` returns the rule it breaks, or None;
* parses an option's text for argparse: :meth:`Spec.argtype` is the ``type=``
  of ``add_argument`` (a refusal is a usage error naming the option and the
  value).

:data:`TUNING` holds the controller's tuning values (the CLI's ``--q``,
``--hp``, ..., the sweep axes and :class:`omnimpc.mpc.MPCTuning` read it) and
:data:`ENCODER_CPR` the encoder resolution every plant and controller accepts.
Limits that depend on the robot (``u_max`` against the robot's supply) are in
:func:`check_u_max`.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from . import _core
from .errors import ParameterError

__all__ = ["Spec", "Real", "Integer", "Choice", "Text", "PathArg", "RealList", "TUNING",
           "ENCODER_CPR", "SEED", "check_u_max", "check_weight_ratio", "require"]

_SHOWN = 120  # characters of a value echoed back


def _show(text) -> str:
    text = str(text)
    return text if len(text) <= _SHOWN else f"{text[:_SHOWN]}... ({len(text)} characters)"


def _is_number(v) -> bool:
    # a bool is an int to Python but not a quantity; numpy scalars are numbers
    import numpy as np

    return (not isinstance(v, (bool, np.bool_))
            and isinstance(v, (int, float, np.integer, np.floating)))


class Spec:
    """What one value may be; subclasses define :meth:`rule_for` and :meth:`from_text`."""

    #: human-readable rule, e.g. "a number in (0, 1e9]"
    rule: str = ""

    def rule_for(self, value) -> str | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def from_text(self, text: str):  # pragma: no cover - abstract
        raise NotImplementedError

    def check(self, value) -> str | None:
        """The rule ``value`` breaks (text), or None if it is valid."""
        return self.rule_for(value)

    def validate(self, name: str, value):
        """``value`` (converted to its Python type) or :class:`ParameterError` naming ``name``."""
        rule = self.check(value)
        if rule:
            raise ParameterError(name, value, rule)
        return self.convert(value)

    def convert(self, value):
        return value

    def parse(self, text: str):
        """The value an option's ``text`` stands for, or ``argparse.ArgumentTypeError``."""
        value = self.from_text(text)
        rule = self.check(value)
        if rule:
            raise argparse.ArgumentTypeError(f"{_show(text)}: {rule}")
        return value

    @property
    def argtype(self):
        """A ``type=`` for ``argparse.add_argument`` (carries the spec as ``.spec``)."""
        def parse(text: str):
            return self.parse(text)
        parse.__name__ = type(self).__name__.lower()
        parse.spec = self
        return parse


@dataclass(frozen=True)
class Real(Spec):
    """A finite real number in [lo, hi] (``lo_open``: (lo, hi])."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    unit: str = ""

    @property
    def rule(self) -> str:
        lo = f"{'(' if self.lo_open else '['}{self.lo:g}"
        unit = f" {self.unit}" if self.unit else ""
        return f"must be a finite number in {lo}, {self.hi:g}]{unit}"

    def rule_for(self, value):
        if not _is_number(value):
            return self.rule
        try:
            v = float(value)
        except OverflowError:  # an integer beyond any float
            return self.rule
        if not math.isfinite(v) or (v <= self.lo if self.lo_open else v < self.lo) \
                or v > self.hi:
            return self.rule
        return None

    def convert(self, value):
        return float(value)

    def from_text(self, text: str):
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{_show(text)!r}: not a number") from None


@dataclass(frozen=True)
class Integer(Spec):
    """An integer in lo..hi."""

    lo: int = 0
    hi: int = 2**31 - 1

    @property
    def rule(self) -> str:
        return f"must be an integer in {self.lo}..{self.hi}"

    def rule_for(self, value):
        import numpy as np

        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            return self.rule
        return None if self.lo <= int(value) <= self.hi else self.rule

    def convert(self, value):
        return int(value)

    def from_text(self, text: str):
        try:
            return int(text)
        except ValueError:  # also more than 4300 digits
            raise argparse.ArgumentTypeError(f"{_show(text)!r}: not an integer") from None


@dataclass(frozen=True)
class Choice(Spec):
    """One of a fixed set of texts."""

    options: tuple = ()

    @property
    def rule(self) -> str:
        return f"must be one of {', '.join(map(str, self.options))}"

    def rule_for(self, value):
        return None if isinstance(value, str) and value in self.options else self.rule

    def from_text(self, text: str):
        return text


@dataclass(frozen=True)
class Text(Spec):
    """A non-empty text (a name, an address) of at most ``max_len`` characters, matching
    ``pattern`` (a regular expression for the whole text) when given."""

    pattern: str | None = None
    what: str = "a non-empty text"
    max_len: int = 1000

    @property
    def rule(self) -> str:
        return f"must be {self.what}"

    def rule_for(self, value):
        import re

        if not isinstance(value, str) or not value.strip() or len(value) > self.max_len \
                or "\0" in value:
            return self.rule
        if self.pattern is not None and not re.fullmatch(self.pattern, value):
            return self.rule
        return None

    def from_text(self, text: str):
        return text


@dataclass(frozen=True)
class PathArg(Spec):
    """A file system path: ``kind`` says what the command does with it ("input": reads a
    regular file, "output-file", "output-dir": writes, "device": a serial port).  The
    text is checked here (non-empty, no NUL byte, a length the OS takes); the file itself
    is checked by the command before any work (omnimpc.cli._common)."""

    kind: str = "input"
    allow_dash: bool = False  # "-" for stdin / stdout

    @property
    def rule(self) -> str:
        return "must be a path (non-empty, no NUL byte, at most 4096 characters)"

    def rule_for(self, value):
        if not isinstance(value, str) or not value or "\0" in value or len(value) > 4096:
            return self.rule
        return None

    def from_text(self, text: str):
        return text


@dataclass(frozen=True)
class RealList(Spec):
    """Comma-separated real numbers, as many as one of ``counts``, each following
    ``each``; one value is returned as a float, several as a tuple."""

    each: Real = Real()
    counts: tuple = (1,)

    @property
    def rule(self) -> str:
        n = " or ".join(map(str, self.counts))
        return f"{n} comma-separated values, each {self.each.rule.removeprefix('must be ')}"

    def rule_for(self, value):
        vals = value if isinstance(value, tuple) else (value,)
        if len(vals) not in self.counts or any(self.each.check(v) for v in vals):
            return self.rule
        return None

    def from_text(self, text: str):
        try:
            vals = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{_show(text)!r}: not a number") from None
        return vals[0] if len(vals) == 1 else vals


#: encoder counts per wheel revolution: what the C loop and the link carry (uint32) and
#: more than any encoder has (a 10-million count encoder is a 24-bit optical one after a
#: gear); 0, "exact speeds", is spelled None in the API and 0 only on the command line
ENCODER_CPR = Integer(1, 10_000_000)

#: seeds of the random generators (numpy accepts any integer >= 0; 2^31 keeps them in
#: the C int of the fast loop and in TOML)
SEED = Integer(0, 2**31 - 1)

#: the controller's tuning values (omnimpc.mpc.MPCTuning): the one declaration the
#: CLI's options, the sweep's axes and the API check against.  Q and R are weights of
#: the cost (18) relative to each other: beyond 1e9 apart the Hessian's condition number
#: exceeds 1e15 and the QP is rounding, not control.
TUNING: dict[str, Spec] = {
    "Q": Real(0.0, 1e9, lo_open=True),
    "R": Real(0.0, 1e9, lo_open=True),
    "H_p": Integer(1, _core.HP_MAX),
    "H_u": Integer(1, _core.HU_MAX),
    "u_max": Real(0.0, _core.INPUT_LIMIT, lo_open=True, unit="V"),
    "bound": Choice(("first", "horizon")),
    "solver": Choice(("ipm", "active_set")),
    "sign_at_rest": Choice(("zero", "reference", "robust")),
}

# The weights' ratio: the QP's Hessian is 2 (Theta' Q Theta + R) (eq. 20); with Q/R or R/Q
# beyond this its condition number passes 1e15 and the solve is rounding.
_MAX_WEIGHT_RATIO = 1e12


def require(name: str, value, spec: Spec):
    """``spec.validate(name, value)``: the value, or ParameterError naming it."""
    return spec.validate(name, value)


def check_u_max(u_max, supply: float, what: str = "u_max") -> float:
    """``u_max`` [V] if it is a voltage the robot's motors get (0 < u_max <= supply).

    The robot's ``RobotParams.u_max`` is its supply; a controller bound above it would
    plan voltages the amplifier cannot give (and the exported C would promise them)."""
    v = TUNING["u_max"].validate(what, u_max)
    if v > supply:
        raise ParameterError(what, u_max, f"exceeds the robot's supply u_max = {supply:g} V "
                                          "(RobotParams.u_max)")
    return v


def check_weight_ratio(Q: float, R: float) -> None:
    """Q and R (scalars, > 0) within :data:`_MAX_WEIGHT_RATIO` of each other."""
    if max(Q / R, R / Q) > _MAX_WEIGHT_RATIO:
        raise ParameterError("Q", Q, f"Q/R = {Q / R:.3g}: the weights must be within "
                                     f"{_MAX_WEIGHT_RATIO:g} of each other (R = {R:g}); "
                                     "beyond, the QP is ill-conditioned")
