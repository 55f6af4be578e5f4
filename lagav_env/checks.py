"""Argument checks shared by the whole package: each returns the value normalised or raises.

Every check takes the parameter's ``name`` and the ``value`` given, and returns a plain Python
``float``, ``int`` or ``bool``; a value that is not allowed raises :class:`CheckError` (a
``ValueError``) whose message is ``"<name> must <requirement>, got <value!r>"``, e.g.
``"mu must be a finite number > 0, got -1.0"``. An optional ``note`` is appended to the
requirement (a unit, the equation it comes from).

One rule for numbers: a number is a Python ``int`` or ``float`` or a numpy integer or floating
scalar (anything ``numbers.Real`` holds); a bool (``True``, ``numpy.True_``) is never a number, and
a string is never parsed. Flags are the opposite: ``True``/``False`` or numpy bools, nothing else.

This module imports nothing from ``lagav_env``, so the pure-maths layer ``lagav_env.control`` may
use it.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np


class CheckError(ValueError):
    """A value a check refused; ``name``, ``requirement`` (the words after "must") and ``value``
    let a caller re-word it (e.g. an argparse type, which names the option itself)."""

    def __init__(self, name: str, requirement: str, value: Any):
        self.name, self.requirement, self.value = name, requirement, value
        super().__init__(f"{name} must {requirement}, got {value!r}")


def _is_number(value: Any) -> bool:
    """A real number that is not a bool (numpy bools are not ``numbers.Real``; Python's are)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _noted(requirement: str, note: str) -> str:
    return f"{requirement} {note}" if note else requirement


def _number(name: str, value: Any, requirement: str, ok) -> float:
    """``float(value)`` if ``value`` is a finite number with ``ok(float)``, else :class:`CheckError`."""
    if _is_number(value):
        x = float(value)
        if math.isfinite(x) and ok(x):
            return x
    raise CheckError(name, requirement, value)


def finite(name: str, value: Any, *, note: str = "") -> float:
    """A finite number."""
    return _number(name, value, _noted("be a finite number", note), lambda x: True)


def positive(name: str, value: Any, *, note: str = "") -> float:
    """A finite number ``> 0``."""
    return _number(name, value, _noted("be a finite number > 0", note), lambda x: x > 0)


def nonnegative(name: str, value: Any, *, note: str = "") -> float:
    """A finite number ``>= 0``."""
    return _number(name, value, _noted("be a finite number >= 0", note), lambda x: x >= 0)


def _interval(low: float, high: float, low_open: bool = False, high_open: bool = False) -> str:
    """``[low, high]`` with round brackets at the open ends (an infinite end is always open)."""
    left = "(" if low_open or low == -math.inf else "["
    right = ")" if high_open or high == math.inf else "]"
    return f"{left}{low:g}, {high:g}{right}"


def in_range(
    name: str,
    value: Any,
    low: float,
    high: float,
    *,
    low_open: bool = False,
    high_open: bool = False,
    note: str = "",
) -> float:
    """A finite number in the interval from ``low`` to ``high``, each end closed unless flagged open
    (``in_range("p", p, 0, 1, high_open=True)``: a probability in [0, 1))."""

    def inside(x: float) -> bool:
        return (low < x if low_open else low <= x) and (x < high if high_open else x <= high)

    requirement = _noted(f"lie in {_interval(low, high, low_open, high_open)}", note)
    return _number(name, value, requirement, inside)


def integer(name: str, value: Any, minimum: int = 0, maximum: int | None = None, *, note: str = "") -> int:
    """An integer (Python or numpy, not a bool nor a float such as ``2.0``) ``>= minimum`` and, if
    given, ``<= maximum``."""
    bounds = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        if minimum <= value and (maximum is None or value <= maximum):
            return int(value)
    raise CheckError(name, _noted(f"be an integer {bounds}", note), value)


def flag(name: str, value: Any) -> bool:
    """``True`` or ``False`` (numpy bools too); no number, string or None stands for one."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise CheckError(name, "be True or False", value)
