"""Range checks whose messages name the field and the allowed range."""

from __future__ import annotations

import math
from typing import Any


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def check_range(
    owner: str,
    name: str,
    value: Any,
    *,
    lo: float,
    hi: float,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> float:
    """Returns ``value`` as a float, or raises ``ValueError`` naming ``owner name``.

    Args:
        owner: What the field belongs to, e.g. ``"gain"`` or ``"circle"``.
        name: The field's name as the user writes it.
        value: The candidate value; bools and non-numbers are refused.
        lo: Lower bound.
        hi: Upper bound.
        lo_open: Whether ``lo`` itself is excluded.
        hi_open: Whether ``hi`` itself is excluded.
        unit: Unit printed after the range.
    """
    interval = _interval(lo, hi, lo_open, hi_open) + (f" {unit}" if unit else "")
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{owner} {name} must be a number in {interval}, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an integer too large for any float
        raise ValueError(f"{owner} {name} must be in {interval}, got a number too large") from None
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        raise ValueError(f"{owner} {name} must be in {interval}, got {value!r}")
    return v
