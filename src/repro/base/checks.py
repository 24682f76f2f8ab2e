"""Checks of values every layer shares: a height map, a whole number, a JSON integer.

Each raises (or answers) without side effects; a failed check is a :class:`ReproError` with one line.
"""

from __future__ import annotations

import math

import numpy as np

from repro.base.errors import ReproError


def is_whole(value, minimum: int) -> bool:
    """Is ``value`` a whole number (not a bool) >= ``minimum``? Never raises."""
    try:
        return not isinstance(value, bool) and int(value) == value and value >= minimum
    except (TypeError, ValueError, OverflowError):
        return False


def is_int(v, minimum: int | None = None) -> bool:
    """Is ``v`` an integer object (int or numpy integer, not a bool), at least ``minimum`` if given?"""
    ok = isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))
    return ok and (minimum is None or v >= minimum)


def is_number(v) -> bool:
    """Is ``v`` a finite real number (int or float, not a bool; an int beyond float's range is not)?"""
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def is_integral(v) -> bool:
    """A JSON whole number: an int (not a bool) or a float with no fraction, of sane size."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    if isinstance(v, float) and not (np.isfinite(v) and v == round(v)):
        return False
    return abs(v) < 2**62


def as_heights(heights) -> np.ndarray:
    """``heights`` checked as a height map: a 2D array of at least 2 x 2 finite real numbers >= 0 (0 =
    street), returned C-contiguous float64 and writeable (one compiled signature for the kernels)."""
    h = np.asarray(heights)
    if h.ndim != 2:
        raise ReproError(f"heights must be a 2D array, got {h.ndim} dimension(s); pass one height map")
    if h.shape[0] < 2 or h.shape[1] < 2:
        raise ReproError(f"heights must be at least 2 x 2 cells, got {h.shape[0]} x {h.shape[1]}")
    if not np.issubdtype(h.dtype, np.number) or np.issubdtype(h.dtype, np.complexfloating):
        raise ReproError(f"heights must be real numbers, got dtype {h.dtype}")
    h = np.ascontiguousarray(h, dtype=np.float64)
    if not h.flags.writeable:  # one compiled signature for the kernels
        h = h.copy()
    if not np.all(np.isfinite(h)):
        raise ReproError("heights contain NaN or infinite values; fill them (e.g. with 0 for street)")
    if h.min() < 0:
        raise ReproError(f"heights must be >= 0 (0 = street), found {h.min():g}; shift or clip the map")
    return h
