"""Input checks shared by the core classes: clear errors for wrong shapes and non-finite data."""
from __future__ import annotations

import math

import numpy as np

_F64 = np.dtype(np.float64)


class InputError(ValueError):
    """Bad input to a core function (wrong shape, NaN/inf, out-of-order time)."""


def batch_array(value, name: str, batch_size: int, tail: tuple[int, ...], *, finite: bool = True) -> np.ndarray:
    """``value`` as a float array of shape (B, *tail); raise :class:`InputError` otherwise."""
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (batch_size,) + tail:
        # hot path: a NaN or inf anywhere makes the sum non-finite (one reduction instead of two)
        if finite and not math.isfinite(value.sum()):
            if not np.all(np.isfinite(value)):
                raise InputError(f"{name}: contains NaN or infinite values")
        return value
    arr = np.asarray(value, dtype=float)
    if arr.shape != (batch_size,) + tail:
        if arr.shape == tail and batch_size == 1:
            arr = arr.reshape((1,) + tail)
        else:
            raise InputError(f"{name}: expected shape {(batch_size,) + tail}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: contains NaN or infinite values")
    return arr


def positive_dt(dt_s: float, name: str = "dt_s") -> float:
    dt = float(dt_s)
    if not math.isfinite(dt) or dt <= 0.0:
        raise InputError(f"{name}: time step must be finite and > 0 s (stamps out of order?), got {dt_s}")
    return dt
