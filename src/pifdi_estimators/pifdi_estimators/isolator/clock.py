"""The sample clock of a stage: dt from successive stamps.

    dt_k = t_k - t_{k-1} > 0 [s]         dt_0 = 1 / fdi.rate_hz (the nominal period)

Shared by the three stages (wind, DOB, isolator); the isolator also needs ``t0``, the
first stamp, for its arming time.
"""
from __future__ import annotations

import math

from .._checks import InputError, positive_dt


class SampleClock:
    """dt from successive stamps; rejects stamps that are not finite or do not increase."""

    def __init__(self, nominal_dt_s: float):
        self.nominal_dt_s = nominal_dt_s
        self.t_prev: float | None = None
        self.t0: float | None = None

    def tick(self, t_s: float) -> float:
        """The time step [s] that ends at stamp ``t_s`` [s] (the nominal one at the first stamp)."""
        t = float(t_s)
        if not math.isfinite(t):
            raise InputError(f"stamp must be finite, got {t_s}")
        if self.t_prev is None:
            self.t0, self.t_prev = t, t
            return self.nominal_dt_s
        dt = positive_dt(t - self.t_prev, "stamp difference")
        self.t_prev = t
        return dt
