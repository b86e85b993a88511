"""The one converter for array arguments of the API, and strict JSON numbers.

:func:`as_float64` is the rule every array argument follows: a numpy array
of a real numeric dtype (integer or floating, any byte order and layout), or
nested lists/tuples of real numbers, become a C-ordered native float64 array;
anything else -- text, bytes, a mapping, a set, a generator, complex,
datetime, object arrays (whose ``__float__`` is never called) -- is a
``TypeError`` naming the argument, a wrong count a ``ValueError``.  The C
binding (``src/omnimpc/_core.c``) reads native float64 arrays and lists of
floats itself and hands everything else to this function, so both paths obey
one rule.
"""

from __future__ import annotations

import json
from collections.abc import Mapping

import numpy as np

from .errors import InputError

__all__ = ["as_float64", "loads_strict"]

# bool (0/1), signed and unsigned integer, floating; not c(omplex), M, m (dates, times),
# O(bject), U, S (text), V (records)
_REAL_KINDS = "biuf"


def as_float64(name: str, value, shape: tuple | None = None) -> np.ndarray:
    """``value`` as a C-contiguous native float64 array (a copy only when needed).

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : array_like
        A numpy array of an integer or floating dtype, or (nested) lists or
        tuples of real numbers; a 0-d value only when ``shape`` is ``()``.
    shape : tuple of int or None
        Required shape; None accepts any.

    Raises
    ------
    TypeError
        ``value`` is not real numbers (naming ``name`` and what it is).
    ValueError
        Its shape is not ``shape``.
    """
    if isinstance(value, (str, bytes, bytearray, Mapping, set, frozenset)) or value is None:
        raise TypeError(f"{name}: expected real numbers, got {type(value).__name__}")
    if not isinstance(value, (np.ndarray, list, tuple, memoryview, int, float, np.generic)) \
            and not hasattr(value, "__array__") and not hasattr(value, "__array_interface__"):
        # generators, iterators and other objects are not arrays (their items are never read)
        raise TypeError(f"{name}: expected an array or a list of numbers, "
                        f"got {type(value).__name__}")
    try:
        a = np.asarray(value)
    except (TypeError, ValueError, OverflowError, RecursionError) as exc:  # ragged, odd
        raise TypeError(f"{name}: expected real numbers ({str(exc)[:80]})") from None
    if a.dtype.kind not in _REAL_KINDS:
        raise TypeError(f"{name}: expected real numbers, got dtype {a.dtype}")
    if shape is not None and a.shape != tuple(shape):
        raise ValueError(f"{name}: shape {a.shape}, expected {tuple(shape)}")
    return np.ascontiguousarray(a, dtype=np.float64)


def _no_constant(c: str):
    raise ValueError(f"{c} is not a JSON number")


def loads_strict(text: str):
    """``json.loads`` without NaN/Infinity; :class:`InputError` (naming the column) if not
    JSON.  Strings stay strings: a consumer that wants numbers checks with
    :func:`as_float64`, which refuses them."""
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise InputError(f"not JSON: {exc.msg} at column {exc.colno}") from None
    except ValueError as exc:  # NaN, or an integer literal of more than 4300 digits
        raise InputError(f"not JSON: {str(exc)[:120]}") from None
    except RecursionError:
        raise InputError("not JSON: nested too deeply") from None
