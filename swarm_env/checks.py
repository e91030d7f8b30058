"""The number checks of every public entry point, once: what counts as an integer, a real number, a finite float.

numpy scalars count as the Python numbers they hold (a parameter sweep hands them over, and ``EnvConfig`` accepts
them); bools never count, though Python makes them integers.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

__all__ = ["finite_float", "is_int", "is_real"]


def is_int(x: Any) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def is_real(x: Any) -> bool:
    """A Python or numpy real number (integers included), not a bool."""
    return isinstance(x, (numbers.Real, np.floating, np.integer)) and not isinstance(x, (bool, np.bool_))


def finite_float(x: Any, name: str) -> float:
    """``float(x)`` for a finite real number (a 0-d numeric array too), else ValueError naming ``name``."""
    if isinstance(x, np.ndarray) and x.ndim == 0 and x.dtype.kind in "iuf":
        x = x.item()
    if not is_real(x) or not math.isfinite(x):
        raise ValueError(f"{name} must be a finite real number, got {x!r}.")
    return float(x)
