"""The argument checks that every stage shares, each defined once."""

from __future__ import annotations

import numbers

import numpy as np

# How far |n| may be from 1 for a vector to count as unit length.
UNIT_NORM_TOLERANCE = 1e-9


def is_real(value) -> bool:
    """True for a real number (Python or numpy), False for a bool or
    anything else: the type test of every numeric argument check."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def unit_vector(value, name: str, *, normalize: bool = False) -> np.ndarray:
    """``value`` as a finite unit 3-vector (a new float array).

    A vector whose length differs from 1 by more than
    ``UNIT_NORM_TOLERANCE`` raises ValueError naming ``name`` (it would
    silently scale distances and speeds), unless ``normalize`` is set, in
    which case any finite non-zero vector is scaled to unit length. A unit
    vector is returned unchanged, bit for bit.
    """
    try:
        vector = np.array(value, dtype=float).reshape(3)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}: expected 3 numbers (a unit vector), got {value!r}") \
            from None
    if not np.all(np.isfinite(vector)):
        raise ValueError(f"{name}: must be finite, got {vector}")
    length = float(np.linalg.norm(vector))
    if length == 0.0:
        raise ValueError(f"{name}: must be non-zero (a unit vector)")
    if abs(length - 1.0) > UNIT_NORM_TOLERANCE:
        if not normalize:
            raise ValueError(
                f"{name}: must be unit length, got |n| = {length:.6g}; "
                "divide it by its length")
        vector = vector / length
    return vector
