"""Checks of the numeric inputs of the offline analyses (ValueError naming the input), and
numbers for JSON."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray


def finite_real(name: str, value: Any) -> float:
    """``value`` as a float; ValueError unless it is a finite real number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def finite_array(name: str, a: ArrayLike, n: int | None) -> NDArray[np.float64]:
    """``a`` as a finite 1-D float array (of length ``n``, that of t, when given)."""
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric 1-D array: {exc}") from None
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise ValueError(f"{name} and t must have the same length, got {arr.size} and {n}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ValueError(
            f"{name} must be finite; {bad.size} non-finite samples, first at index {bad[0]}")
    return arr


def json_number(v: float) -> float | None:
    """``v`` as a float, None (JSON null) when not finite."""
    v = float(v)
    return v if math.isfinite(v) else None
