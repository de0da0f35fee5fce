"""Threshold detector with debounce, batched.

A fault is declared at the ``n``-th consecutive sample whose residual norm exceeds the
threshold (``n = debounce_samples``); the declaration is latched. The detection time is
the stamp of that sample, so the latency is ``t_detect - t_fault`` and includes the
debounce. The threshold [N m] comes from config (calibrated from fault-free runs by
``pifdi-calibrate``).
"""
from __future__ import annotations

import numpy as np


class ThresholdDetector:
    """``detected`` (B,) bool, ``detection_time_s`` (B,) (NaN before detection)."""

    def __init__(self, batch_size: int, threshold_n_m, debounce_samples: int = 5):
        thr = np.broadcast_to(np.asarray(threshold_n_m, dtype=float), (batch_size,)).copy()
        if not np.all(np.isfinite(thr)) or np.any(thr <= 0):
            raise ValueError(f"detector threshold must be finite and > 0 N m, got {threshold_n_m}")
        if int(debounce_samples) < 1:
            raise ValueError(f"debounce_samples must be >= 1, got {debounce_samples}")
        self.batch_size = int(batch_size)
        self.threshold_n_m = thr
        self.debounce_samples = int(debounce_samples)
        self.reset()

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
        above = (r > thr) & enabled
        self.count = np.where(above, self.count + 1, 0)
        new = (~self.detected) & (self.count >= self.debounce_samples)
        self.detected |= new
        self.detection_time_s = np.where(new, t_s, self.detection_time_s)
        return new
