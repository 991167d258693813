"""Checks for configuration values, each returning the problem as a message that names the field, the value
and what is allowed (or None). A leaf module with no dependencies, used by every config of the package.

Numbers must be finite and inside a stated range; a bool must be a bool (not 'no', not 1); a whole number
must be an int (not 1.7, not True). Values arrive from Python, from YAML and from draccus' command-line
decoding, which already turns "true"/"3"/"2.5" into the field's type.
"""

from __future__ import annotations

import math
from typing import Any


def is_finite_number(value: Any) -> bool:
    """A finite int or float (a bool is not a number here)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def is_whole_number(value: Any) -> bool:
    """An int (not a bool, not 2.0)."""
    return isinstance(value, int) and not isinstance(value, bool)


def number_problem(name: str, value: Any, low: float | None = None, high: float | None = None, *,
                   integer: bool = False, low_open: bool = False, unit: str = "") -> str | None:
    """`value` must be a finite number (an int when `integer`) in [low, high] ((low, high] when `low_open`)."""
    kind = "a whole number" if integer else "a number"
    bounds = _bounds(low, high, low_open, unit)
    if isinstance(value, bool) or not isinstance(value, int | float) or (integer and not is_whole_number(value)):
        return f"{name}={value!r} is invalid: it must be {kind}{bounds}"
    if not math.isfinite(value):
        return f"{name}={value!r} is invalid: it must be a finite number{bounds}"
    if (low is not None and (value < low or (low_open and value == low))) or (high is not None and value > high):
        return f"{name}={value!r} is invalid: it must be {kind}{bounds}"
    return None


def bool_problem(name: str, value: Any) -> str | None:
    if not isinstance(value, bool):
        return f"{name}={value!r} is invalid: it must be true or false"
    return None


def text_problem(name: str, value: Any, example: str) -> str | None:
    if not isinstance(value, str) or not value.strip():
        return f"{name}={value!r} is invalid: give {example}"
    return None


def _bounds(low: float | None, high: float | None, low_open: bool, unit: str) -> str:
    unit = f" {unit}" if unit else ""
    if low is not None and high is not None:
        return f" {'>' if low_open else 'from'} {low:g}{' and <=' if low_open else ' to'} {high:g}{unit}"
    if low is not None:
        return f" {'>' if low_open else '>='} {low:g}{unit}"
    if high is not None:
        return f" <= {high:g}{unit}"
    return ""
