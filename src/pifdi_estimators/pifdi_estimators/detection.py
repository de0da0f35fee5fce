"""Threshold detector with debounce, and the CUSUM beside it, batched.

A fault is declared at the ``n``-th consecutive sample whose residual norm exceeds the
threshold (``n = debounce_samples``); the declaration is latched. The detection time is
the stamp of that sample, so the latency is ``t_detect - t_fault`` and includes the
debounce. The threshold [N m] comes from config (calibrated from fault-free runs by
``pifdi-calibrate``).

Beside it (``detector.sequential: cusum``) runs a one-sided CUSUM on the statistic
normalised by the threshold in force, ``s_k = stat_k / thr_k``::

    g_k = max(0, g_{k-1} + (s_k - nu) dt_k)        nu = cusum_drift [-], g in seconds
    declare when g_k > h                           h = cusum_limit_s [s]

It accumulates evidence of a residual that sits between ``nu`` and 1 times the threshold
for long enough (a small persistent loss), which the plain threshold never declares. The
fault is declared by whichever test fires first.
"""
from __future__ import annotations

import numpy as np


class ThresholdDetector:
    """``detected`` (B,) bool, ``detection_time_s`` (B,) (NaN before detection)."""

    def __init__(self, batch_size: int, threshold_n_m, debounce_samples: int = 5):
        self.batch_size = int(batch_size)
        self.set_threshold(threshold_n_m)
        self.set_debounce(debounce_samples)
        self.reset()

    def set_threshold(self, threshold_n_m) -> None:
        """A new threshold [N m] (scalar or (B,)), in force from the next :meth:`step`."""
        thr = np.broadcast_to(np.asarray(threshold_n_m, dtype=float), (self.batch_size,)).copy()
        if not np.all(np.isfinite(thr)) or np.any(thr <= 0):
            raise ValueError(f"detector threshold must be finite and > 0 N m, got {threshold_n_m}")
        self.threshold_n_m = thr

    def set_debounce(self, debounce_samples: int) -> None:
        """A new debounce count, in force from the next :meth:`step`: the samples already
        above the threshold count towards it (a count already at the new value declares
        at the next sample above)."""
        if int(debounce_samples) != debounce_samples or int(debounce_samples) < 1:
            raise ValueError(f"debounce_samples must be an integer >= 1, got {debounce_samples}")
        self.debounce_samples = int(debounce_samples)

    def reset(self) -> None:
        B = self.batch_size
        self.count = np.zeros(B, dtype=int)
        self.detected = np.zeros(B, dtype=bool)
        self.detection_time_s = np.full(B, np.nan)

    def step(self, t_s: float, residual_norm_n_m: np.ndarray, enabled: np.ndarray | bool = True,
             threshold_n_m: np.ndarray | None = None) -> np.ndarray:
        """Feed one sample; returns (B,) bool "declared at this sample".

        ``threshold_n_m`` (B,) overrides the configured threshold for this sample (a
        scheduled threshold)."""
        r = np.asarray(residual_norm_n_m, dtype=float)
        thr = self.threshold_n_m if threshold_n_m is None else threshold_n_m
        above = r > thr
        if enabled is not True:
            above &= enabled
        self.count = np.where(above, self.count + 1, 0)
        new = (~self.detected) & (self.count >= self.debounce_samples)
        if new.any():
            self.detected |= new
            self.detection_time_s = np.where(new, t_s, self.detection_time_s)
        return new

    def declare(self, t_s: float, fired: np.ndarray) -> np.ndarray:
        """Declare where another test ``fired`` (B,) bool (the direction test) and nothing is
        declared yet; returns (B,) bool "declared at this sample" by it."""
        new = fired & ~self.detected
        if new.any():
            self.detected |= new
            self.detection_time_s = np.where(new, t_s, self.detection_time_s)
        return new


class CusumDetector(ThresholdDetector):
    """The threshold detector plus the CUSUM of the module docstring. ``g`` (B,) [s]."""

    def __init__(self, batch_size: int, threshold_n_m, debounce_samples: int = 5, *,
                 drift: float = 0.6, limit_s: float = 0.2):
        if not np.isfinite(drift) or drift <= 0:
            raise ValueError(f"cusum drift must be finite and > 0, got {drift}")
        if not np.isfinite(limit_s) or limit_s <= 0:
            raise ValueError(f"cusum limit must be finite and > 0 s, got {limit_s}")
        self.drift, self.limit_s = float(drift), float(limit_s)
        super().__init__(batch_size, threshold_n_m, debounce_samples)

    def reset(self) -> None:
        super().reset()
        self.g = np.zeros(self.batch_size)
        self._t_prev: float | None = None

    def step(self, t_s, residual_norm_n_m, enabled=True, threshold_n_m=None):
        dt = 0.0 if self._t_prev is None else max(0.0, float(t_s) - self._t_prev)
        self._t_prev = float(t_s)
        thr = self.threshold_n_m if threshold_n_m is None else threshold_n_m
        s = np.asarray(residual_norm_n_m, dtype=float) / thr
        self.g = np.where(enabled, np.maximum(0.0, self.g + (s - self.drift) * dt), 0.0)
        new = super().step(t_s, residual_norm_n_m, enabled, threshold_n_m)
        seq = (~self.detected) & (self.g > self.limit_s)
        self.detected |= seq
        self.detection_time_s = np.where(seq, t_s, self.detection_time_s)
        return new | seq


def make_detector(detector, batch_size: int, threshold_n_m) -> ThresholdDetector:
    """The detector the ``detector`` config section asks for: the debounce test, or with
    ``sequential: cusum`` the CUSUM beside it. ``threshold_n_m`` [N m] (scalar or (B,))."""
    if detector.sequential == "cusum":
        return CusumDetector(batch_size, threshold_n_m, detector.debounce_samples,
                             drift=detector.cusum_drift, limit_s=detector.cusum_limit_s)
    return ThresholdDetector(batch_size, threshold_n_m, detector.debounce_samples)
