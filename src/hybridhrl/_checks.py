"""Construction-time validation of numeric parameters (runs in Python, never inside jit)."""

from __future__ import annotations

import math

import jax
import numpy as np


class _Traced:
    """Marker: the value is a tracer (inside jit/vmap) and cannot be checked."""


def _concrete(owner: str, name: str, value):
    """`value` as a float64 numpy array; `_Traced` for a tracer; ValueError naming
    `owner.name` for anything that is not a real number or array of them (strings, booleans,
    None, complex numbers, containers of those)."""
    if isinstance(value, jax.core.Tracer):
        return _Traced
    if isinstance(value, (str, bytes, bool, type(None), dict, complex)):
        raise ValueError(f"{owner}.{name} = {value!r} must be a number")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} = {value!r} must be a number") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{owner}.{name} = {value!r} must be a number")
    return arr.astype(np.float64)


def check_range(
    owner: str,
    name: str,
    value,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    """Raise ValueError naming `owner.name` and the allowed range when `value` is outside it.

    Works on scalars and on arrays (a batch of params for vmap); skipped for tracers.
    """
    arr = _concrete(owner, name, value)
    if arr is _Traced:
        return
    lo_ok = arr > low if low_open else arr >= low
    hi_ok = arr < high if high_open else arr <= high
    if not (np.all(np.isfinite(arr) | np.isinf(high)) and np.all(lo_ok & hi_ok)):
        lo_br = "(" if low_open else "["
        hi_br = ")" if high_open else "]"
        raise ValueError(
            f"{owner}.{name} = {value!r} is out of range; allowed {lo_br}{low}, {high}{hi_br}"
        )


def check_int(owner: str, name: str, value, low: int, high: int | None = None) -> None:
    """Raise ValueError naming `owner.name` unless `value` is an integer (not a bool, not a
    float) in [low, high]."""
    allowed = f"[{low}, {high}]" if high is not None else f">= {low}"
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{owner}.{name} = {value!r} must be an integer {allowed}")
    if value < low or (high is not None and value > high):
        raise ValueError(f"{owner}.{name} = {value!r} is out of range; allowed {allowed}")


def check_bool(owner: str, name: str, value) -> None:
    """Raise ValueError naming `owner.name` unless `value` is a bool (not 0 or 1)."""
    if not isinstance(value, bool):
        raise ValueError(f"{owner}.{name} = {value!r} must be true or false")


def check_choice(owner: str, name: str, value, choices) -> None:
    """Raise ValueError when `value` is not one of `choices` (also for unhashable values)."""
    try:
        ok = isinstance(value, str) and value in choices
    except TypeError:
        ok = False
    if not ok:
        raise ValueError(
            f"{owner}.{name} = {value!r} is not allowed; choose one of {sorted(choices)}"
        )
