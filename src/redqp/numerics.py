"""Numerical checks: finite-value tests cheap enough for every control step, and scalar arguments."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from redqp.errors import InputError


def all_finite(a: NDArray[np.float64]) -> bool:
    """True when every entry of the float array ``a`` is finite.

    A finite sum of squares proves it with one dot product (about 0.4 µs, against 1.5 µs for
    ``np.all(np.isfinite(a))``); only when the sum is not finite (a NaN or infinite entry, or an
    overflow of finite entries) does the exact test decide.
    """
    flat = a if a.ndim == 1 else a.ravel()
    return math.isfinite(flat.dot(flat)) or bool(np.isfinite(flat).all())


def finite_scalar(value: float, what: str) -> float:
    """Return ``value`` as a float, raising :class:`InputError` when it is not finite."""
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be a number, got {value!r}") from exc
    if not np.isfinite(out):
        raise InputError(f"{what} must be finite, got {out}")
    return out
