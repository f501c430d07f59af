"""Validation of the outer loop's gains and weights."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from redqp.errors import InputError

FloatArray = NDArray[np.float64]


def positive_gain(value: ArrayLike, size: int, what: str) -> FloatArray:
    """Return a diagonal gain as a vector of ``size`` strictly positive finite entries.

    A scalar is broadcast; anything else must have exactly ``size`` entries.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise InputError(f"{what} must be a scalar or have {size} entries, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InputError(f"{what} must be finite and > 0, got {arr.tolist()}")
    return arr
