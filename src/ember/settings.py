"""Validation shared by every settings dataclass.

Settings are frozen, keyword-only dataclasses; each checks its fields in
``__post_init__`` with :func:`check_number` (and friends), which raise
:class:`~ember.errors.InputError` naming ``Owner.field`` and the allowed range,
so the command line reports them as bad input (exit 2).
"""

from __future__ import annotations

import math

from .errors import InputError

__all__ = ["check_choice", "check_number", "check_type", "check_vector"]


def check_number(
    owner: str,
    name: str,
    value,
    lo: float | None = None,
    hi: float | None = None,
    *,
    integer: bool = False,
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    """Raise unless ``value`` is a finite number (an int when ``integer``) in
    the range ``lo``..``hi`` (either end open with ``lo_open``/``hi_open``,
    either bound None for none).

    The message reads ``Owner.name must be in [lo, hi], got value``.
    """
    what = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{owner}.{name} must be {what}, got {value!r}")
    if integer and not isinstance(value, int):
        raise InputError(f"{owner}.{name} must be {what}, got {value!r}")
    if not math.isfinite(value):
        raise InputError(f"{owner}.{name} must be a finite number, got {value!r}")
    low_bad = lo is not None and (value <= lo if lo_open else value < lo)
    high_bad = hi is not None and (value >= hi if hi_open else value > hi)
    if low_bad or high_bad:
        a = "(" if lo_open else "["
        b = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo}"
        hi_s = "inf" if hi is None else f"{hi}"
        raise InputError(f"{owner}.{name} must be in {a}{lo_s}, {hi_s}{b}, got {value}")


def check_vector(
    owner: str, name: str, value, n: int, lo: float | None = None, hi=None
) -> tuple[float, ...]:
    """Raise unless ``value`` is ``n`` finite numbers in ``lo``..``hi``; returns
    them as a tuple of floats."""
    try:
        items = tuple(value)
    except TypeError:
        raise InputError(f"{owner}.{name} must be {n} numbers, got {value!r}") from None
    if len(items) != n:
        raise InputError(f"{owner}.{name} must be {n} numbers, got {len(items)}")
    for i, v in enumerate(items):
        check_number(owner, f"{name}[{i}]", v, lo, hi)
    return tuple(float(v) for v in items)


def check_choice(owner: str, name: str, value, choices) -> None:
    """Raise unless ``value`` is one of ``choices``, listing them."""
    if value not in choices:
        raise InputError(
            f"{owner}.{name}: {value!r} is not one of {', '.join(map(str, choices))}"
        )


def check_type(owner: str, name: str, value, cls, *, optional: bool = False) -> None:
    """Raise unless ``value`` is a ``cls`` (or None when ``optional``)."""
    if value is None and optional:
        return
    if not isinstance(value, cls):
        names = (
            cls.__name__
            if isinstance(cls, type)
            else " or ".join(c.__name__ for c in cls)
        )
        tail = " or None" if optional else ""
        raise InputError(
            f"{owner}.{name} must be a {names}{tail}, got {type(value).__name__}"
        )
