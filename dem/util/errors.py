"""Input validation helpers: every bad input raises ``ValueError`` naming the parameter and range."""
from __future__ import annotations

import math

import numpy as np


class SimulationError(RuntimeError):
    """A run stopped because its state became invalid (NaN/inf, lost particles, ...)."""


def _is_finite(value) -> bool:
    arr = np.asarray(value, dtype=float)
    return bool(np.all(np.isfinite(arr)))


def require_positive(name: str, value, unit: str = "") -> float:
    """Return ``float(value)`` or raise if it is not a finite number > 0."""
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0{(' ' + unit) if unit else ''}, got {value!r}")
    return v


def require_nonnegative(name: str, value, unit: str = "") -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be a finite number >= 0{(' ' + unit) if unit else ''}, got {value!r}")
    return v


def require_range(name: str, value, lo: float, hi: float, lo_open: bool, hi_open: bool) -> float:
    """Check ``lo < value < hi`` with open/closed ends, e.g. restitution in (0, 1]."""
    v = float(value)
    ok = math.isfinite(v)
    ok = ok and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise ValueError(f"{name} must be in {left}{lo:g}, {hi:g}{right}, got {value!r}")
    return v


def require_finite_array(name: str, value, shape_tail: tuple | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if shape_tail is not None and arr.shape[1:] != shape_tail:
        raise ValueError(f"{name} must have shape (n, {', '.join(map(str, shape_tail))}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite numbers (found NaN or inf)")
    return arr
