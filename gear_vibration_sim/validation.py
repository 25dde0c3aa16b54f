"""Validators of user-supplied values: each returns the value normalised or raises
:class:`~gear_vibration_sim.errors.ParameterError` naming the parameter, the value and the allowed
range. Pure Python, so that every layer (and a command line's ``--help``) can use them cheaply.
"""

from __future__ import annotations

import math
from typing import Any

from .errors import ParameterError


def require_finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise :class:`ParameterError` if it is not a finite number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, "a finite number")
    number = float(value)
    if not math.isfinite(number):
        raise ParameterError(name, value, "a finite number")
    return number


def require_range(name: str, value: float, low: float | None = None, high: float | None = None,
                  *, low_open: bool = False, high_open: bool = False, unit: str = "") -> float:
    """Check ``low <= value <= high`` (open ends on request) and return ``value`` as float."""
    number = require_finite(name, value)
    too_low = low is not None and (number <= low if low_open else number < low)
    too_high = high is not None and (number >= high if high_open else number > high)
    if too_low or too_high:
        left = "(" if low_open else "["
        right = ")" if high_open else "]"
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        raise ParameterError(name, value, f"{left}{lo}, {hi}{right}{' ' + unit if unit else ''}")
    return number


def require_int(name: str, value: Any, low: int, high: int | None = None) -> int:
    """Check that ``value`` is an integer in ``[low, high]`` and return it."""
    if isinstance(value, bool) or not isinstance(value, (int,)) and not (
            isinstance(value, float) and value.is_integer()):
        raise ParameterError(name, value, f"an integer >= {low}")
    number = int(value)
    if number < low or (high is not None and number > high):
        raise ParameterError(name, value, f"an integer in [{low}, {'inf' if high is None else high}]")
    return number


def require_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    """Check that ``value`` is one of the strings ``choices`` and return it."""
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(name, value, "one of " + ", ".join(repr(c) for c in choices))
    return value
