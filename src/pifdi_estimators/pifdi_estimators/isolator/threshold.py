r"""The detection threshold in force at a sample, fixed or scheduled on the airspeed.

The detector compares ``||W d_fault||`` [N m] with a threshold ``thr`` (B,) [N m]:

* :class:`FixedThreshold` (``detector.threshold_mode: fixed``): ``thr = detector.threshold_n_m``
  (or the value the caller gives, e.g. a calibrated one), the same for every sample;
* :class:`ScheduledThreshold` (``airspeed_schedule``): linear interpolation in the table
  ``schedule_airspeed_m_s`` -> ``schedule_threshold_n_m`` of the estimated horizontal
  airspeed ``V_a`` [m/s], since the residual floor grows with the wind::

      thr(V_a) = thr_j + (thr_{j+1} - thr_j) (V_a - V_j) / (V_{j+1} - V_j),   V_j <= V_a <= V_{j+1}

  held at the end values outside the table; the fixed threshold when no airspeed is given.
"""
from __future__ import annotations

import numpy as np


class FixedThreshold:
    """``threshold_n_m`` [N m] (scalar or (B,)), broadcast to (B,)."""

    def __init__(self, threshold_n_m, batch_size: int):
        self.threshold_n_m = threshold_n_m
        self.B = int(batch_size)
        self._cache = None             # (the threshold_n_m object, its (B,) broadcast)

    def set(self, threshold_n_m) -> None:
        """A new fixed threshold [N m] (scalar or (B,)), in force from the next :meth:`at`."""
        thr = np.asarray(threshold_n_m, dtype=float)
        if not np.all(np.isfinite(thr)) or np.any(thr <= 0) or thr.size not in (1, self.B):
            raise ValueError(f"detector threshold must be finite and > 0 N m (scalar or {self.B} values), "
                             f"got {threshold_n_m}")
        self.threshold_n_m = threshold_n_m

    def at(self, airspeed_m_s=None) -> np.ndarray:
        """Threshold in force (B,) [N m]; the airspeed is not used."""
        src = self.threshold_n_m
        if self._cache is None or self._cache[0] is not src:
            self._cache = (src, np.broadcast_to(np.asarray(src, float), (self.B,)))
        return self._cache[1]


class ScheduledThreshold(FixedThreshold):
    """The airspeed schedule of the ``detector`` section; ``threshold_n_m`` when no airspeed."""

    def __init__(self, detector, threshold_n_m, batch_size: int):
        super().__init__(threshold_n_m, batch_size)
        self.schedule_airspeed_m_s = np.asarray(detector.schedule_airspeed_m_s, dtype=float)
        self.schedule_threshold_n_m = np.asarray(detector.schedule_threshold_n_m, dtype=float)

    def at(self, airspeed_m_s=None) -> np.ndarray:
        """thr(V_a) (B,) [N m] for the estimated horizontal airspeed V_a (B,) [m/s]."""
        if airspeed_m_s is None:
            return super().at()
        return np.interp(airspeed_m_s, self.schedule_airspeed_m_s, self.schedule_threshold_n_m)


def make_threshold(detector, threshold_n_m, batch_size: int) -> FixedThreshold:
    """The threshold of the ``detector`` section's ``threshold_mode``."""
    if detector.threshold_mode == "fixed":
        return FixedThreshold(threshold_n_m, batch_size)
    return ScheduledThreshold(detector, threshold_n_m, batch_size)
