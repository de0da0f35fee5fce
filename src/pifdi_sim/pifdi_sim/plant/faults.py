"""Thrust-fault injection: partial loss, complete failure, thrust bias (batched).

A fault acts on the thrust a rotor produces: ``f_eff = max(0, (1 - loss) f + bias)``.
``partial_loss`` sets ``loss = fraction`` in [0, 1); ``complete_failure`` sets loss = 1;
``thrust_bias`` adds ``bias_n`` [N] (either sign). Motors are 1-based here, as on
autopilots. Each trial of a batch has its own fault.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from pifdi_estimators.isolation import check_severity

MODES = {"none": 0, "partial_loss": 1, "complete_failure": 2, "thrust_bias": 3}


@dataclass
class FaultSet:
    """Per-trial faults. ``mode`` (B,) codes of MODES, ``motor`` (B,) 1-based (0 = none),
    ``fraction`` (B,) loss fraction, ``bias_n`` (B,), ``t_start_s`` (B,)."""

    mode: np.ndarray
    motor: np.ndarray
    fraction: np.ndarray
    bias_n: np.ndarray
    t_start_s: np.ndarray

    @classmethod
    def build(cls, specs: list[dict], n_motors: int) -> "FaultSet":
        """From a list (one per trial) of dicts ``{mode, motor, fraction, bias_n, t_start_s}``."""
        B = len(specs)
        out = cls(np.zeros(B, int), np.zeros(B, int), np.zeros(B), np.zeros(B), np.full(B, np.inf))
        for i, s in enumerate(specs):
            mode = (s or {}).get("mode", "none")
            if mode not in MODES:
                raise ValueError(f"fault {i}: unknown mode {mode!r}; known: {list(MODES)}")
            out.mode[i] = MODES[mode]
            if mode == "none":
                continue
            motor = s.get("motor")
            if not isinstance(motor, (int, np.integer)) or not 1 <= motor <= n_motors:
                raise ValueError(f"fault {i}: motor must be an integer in 1..{n_motors}, got {motor!r}")
            t0 = float(s.get("t_start_s", 0.0))
            if not np.isfinite(t0) or t0 < 0:
                raise ValueError(f"fault {i}: t_start_s must be finite and >= 0, got {t0}")
            out.motor[i], out.t_start_s[i] = motor, t0
            if mode == "partial_loss":
                out.fraction[i] = check_severity(s.get("fraction", float("nan")), f"fault {i}: fraction")
            elif mode == "complete_failure":
                out.fraction[i] = 1.0
            elif mode == "thrust_bias":
                b = float(s.get("bias_n", float("nan")))
                if not np.isfinite(b):
                    raise ValueError(f"fault {i}: bias_n must be finite, got {b}")
                out.bias_n[i] = b
        return out

    def active(self, t_s: float) -> np.ndarray:
        return (self.mode > 0) & (t_s >= self.t_start_s)

    def apply_or_none(self, t_s: float, n_motors: int):
        """As :meth:`apply`, but (None, None) while no trial of the batch has an active fault
        (the plant then skips the fault arithmetic: same numbers, less work).

        Called twice per IMU sample: which faults are active is known from how many of the
        (sorted) start times have passed, so the arrays are rebuilt only when that changes.
        The fault arrays must not be changed after the first call."""
        starts = self.__dict__.get("_starts")
        if starts is None:
            starts = self._starts = sorted(float(t) for t, m in zip(self.t_start_s, self.mode) if m > 0)
        n = bisect.bisect_right(starts, float(t_s))      # faults with t_s >= t_start
        if n == 0:
            return None, None
        cached = self.__dict__.get("_started")
        if cached is not None and cached[0] == (n, n_motors):
            return cached[1], cached[2]
        scale, bias = self.apply(t_s, n_motors)
        self._started = ((n, n_motors), scale, bias)
        return scale, bias

    def apply(self, t_s: float, n_motors: int) -> tuple[np.ndarray, np.ndarray]:
        """(loss_scale (B,N), bias (B,N)) in force at time ``t_s``."""
        B = self.mode.size
        act = self.active(t_s)
        cache = getattr(self, "_cache", None)
        if cache is not None and cache[0] == n_motors and np.array_equal(cache[1], act):
            return cache[2], cache[3]          # unchanged since the last call (read-only arrays)
        scale = np.ones((B, n_motors))
        bias = np.zeros((B, n_motors))
        rows = np.nonzero(act)[0]
        cols = self.motor[rows] - 1
        scale[rows, cols] = 1.0 - self.fraction[rows]
        bias[rows, cols] = self.bias_n[rows]
        scale.flags.writeable = False
        bias.flags.writeable = False
        self._cache = (n_motors, act, scale, bias)
        return scale, bias
