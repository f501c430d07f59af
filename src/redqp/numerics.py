"""Numerical tests cheap enough for every control step."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def all_finite(a: NDArray[np.float64]) -> bool:
    """True when every entry of the float array ``a`` is finite.

    A finite sum of squares proves it with one dot product (about 0.4 µs, against 1.5 µs for
    ``np.all(np.isfinite(a))``); only when the sum is not finite (a NaN or infinite entry, or an
    overflow of finite entries) does the exact test decide.
    """
    flat = a if a.ndim == 1 else a.ravel()
    return math.isfinite(flat.dot(flat)) or bool(np.isfinite(flat).all())
