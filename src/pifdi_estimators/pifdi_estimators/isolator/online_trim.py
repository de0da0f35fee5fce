r"""The online trim (``online_trim.time_constant_s`` > 0): a residual baseline learnt while nothing is suspected.

A real vehicle's fault-free residual is not zero: a centre-of-gravity offset, the spread of
the rotors' thrust coefficients, an accelerometer bias the wind EKF turns into a wrong wind,
a scale error, all leave a moment of a few hundredths to a few tenths of a newton metre that
changes slowly (with the thrust, the airspeed, the bias walk). A thrust fault is abrupt. Per
vehicle, body FRD [N m], with ``r = d_fault`` of eq. 4 (after the static trim) and the
baseline ``b``::

    r'      = r - b                                   what the detector, eq. 6 and eq. 7 see
    suspect = not detected and armed and stat' >= freeze_fraction thr
    t_s     = start of the current run of suspect               (the freeze)
    quiet   = not detected and (not suspect or t - t_s > max_freeze_s)
    alpha_k = min(exp(-dt_k / tau), 1 - 1 / n_k)               tau = online_trim.time_constant_s [s]
    b      <- alpha_k b + (1 - alpha_k) r                      where quiet; b frozen elsewhere
    b_0     = r_0                                              (the first sample)

with ``stat' = ||W r'||`` the detector's statistic, ``thr`` the threshold in force and ``n_k``
the number of samples learnt so far (a growing-window mean at the start, so b has converged
when the detector arms, ``online_trim.warmup_s`` after the usual arm time). The
baseline follows the slow part of the residual in fault-free flight and freezes as soon as
the statistic rises towards the threshold, so the step a fault makes stays in ``r'`` (until
a detection, which latches the freeze) and eq. 7 measures the change the fault made, not the
vehicle's trim plus the fault. A residual that rises slower than about
``freeze_fraction thr / tau`` is followed (and so is not detected): the price of the feature.
A freeze longer than ``max_freeze_s`` [s] without a detection ends (b learns again): a slow
change of the trim (a gust on a drag error) that took the statistic over the freeze level
would otherwise hold a stale baseline until a false alarm.
Off (``time_constant_s`` 0, the default) it is absent (:class:`NoOnlineTrim`, a null object
chosen at construction): the residual as it comes.
"""
from __future__ import annotations

import numpy as np


class OnlineTrim:
    """The baseline of the module docstring from the ``online_trim`` section, batch B. State:
    ``b_n_m`` (B,3) body FRD [N m] (None before the first sample), ``n`` samples learnt (B,),
    ``suspect_start_s`` (B,) [s] (inf outside a freeze), ``learning`` (B,) bool."""

    def __init__(self, online_trim, batch_size: int):
        self.tau_s = float(online_trim.time_constant_s)
        self.freeze_fraction = float(online_trim.freeze_fraction)
        self.max_freeze_s = float(online_trim.max_freeze_s)
        self.warmup_s = float(online_trim.warmup_s)
        self.B = int(batch_size)
        self.b_n_m: np.ndarray | None = None
        self.n = np.zeros(self.B)
        self.suspect_start_s = np.full(self.B, np.inf)
        self.learning = np.zeros(self.B, dtype=bool)
        self._alpha: dict[float, float] = {}        # exp(-dt / tau) per dt seen

    def remove(self, d_fault_n_m: np.ndarray) -> np.ndarray:
        """r' = r - b (B,3) [N m]; the first sample sets b = r (so r' = 0 there)."""
        if self.b_n_m is None:
            self.b_n_m = np.array(d_fault_n_m, dtype=float, copy=True)     # (n = 0: the first learn sets it again)
        return d_fault_n_m - self.b_n_m

    def learn(self, t_s: float, dt_s: float, d_fault_n_m, detected, stat_n_m, threshold_n_m, armed) -> None:
        """One update of b on this sample's residual r (B,3) [N m] (before the baseline is
        removed), stamp ``t_s`` [s], where nothing is suspected (module docstring): not
        ``detected`` (B,), and the statistic ``stat_n_m`` (B,) [N m] of r' below
        ``freeze_fraction`` x ``threshold_n_m`` (B,) or the detector not ``armed`` or the freeze
        older than ``max_freeze_s``."""
        free = ~np.asarray(detected, dtype=bool)
        if armed:
            suspect = free & (np.asarray(stat_n_m) >= self.freeze_fraction * np.asarray(threshold_n_m))
            self.suspect_start_s = np.where(suspect, np.minimum(self.suspect_start_s, t_s), np.inf)
            quiet = free & (~suspect | (t_s - self.suspect_start_s > self.max_freeze_s))
        else:
            quiet = free
        a = self._alpha.get(dt_s)
        if a is None:
            a = self._alpha[dt_s] = float(np.exp(-dt_s / self.tau_s)) if dt_s > 0 else 1.0
        n = np.where(quiet, self.n + 1.0, self.n)
        alpha = np.minimum(a, 1.0 - 1.0 / n)[:, None]
        self.b_n_m = np.where(quiet[:, None], alpha * self.b_n_m + (1.0 - alpha) * d_fault_n_m, self.b_n_m)
        self.n = n
        self.learning = quiet


class NoOnlineTrim:
    """``online_trim.time_constant_s`` 0: no baseline (the residual unchanged, nothing learnt)."""

    b_n_m = None
    warmup_s = 0.0

    def remove(self, d_fault_n_m: np.ndarray) -> np.ndarray:
        """r (B,3) [N m], unchanged."""
        return d_fault_n_m

    def learn(self, t_s, dt_s, d_fault_n_m, detected, stat_n_m, threshold_n_m, armed) -> None:
        """Nothing to learn."""


def make_online_trim(online_trim, batch_size: int) -> OnlineTrim | NoOnlineTrim:
    """The online trim of the ``online_trim`` section: absent (:class:`NoOnlineTrim`) when
    ``time_constant_s`` is 0."""
    if online_trim.time_constant_s <= 0:
        return NoOnlineTrim()
    return OnlineTrim(online_trim, batch_size)
