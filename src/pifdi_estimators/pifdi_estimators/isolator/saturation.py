r"""The saturation guard (``detector.inhibit_on_saturation``) and its complete-failure exemption.

A motor at its limit since well before the residual rose: the vehicle is at the edge of its
authority (wind beyond the envelope), where the residual floor calibrated in normal flight
does not hold, so no new declaration starts meanwhile. When the residual rose first, the
saturation is the controller answering a fault, and nothing is blocked. Per vehicle, at
stamp t [s], with the motor commands f_cmd (B, N) [N]::

    sat(t)     = any_i  f_cmd,i >= f_max (1 - 1e-9)  or  f_cmd,i <= f_min + 1e-9
    sat(t)     = t - t_last_sat <= hold + 1e-9        with hold = saturation_hold_s > 0:
                                                      chattering at the limit is one saturation
    t_sat      = start of the current run of sat      (inf outside one)
    t_above    = start of the current run of stat > thr  (inf outside one)
    blocked(t) = sat(t) and t_sat < t_above - SATURATION_LEAD_S

A complete failure met in such flight (a motor already at its limit in a gust) would stay
undeclared. :class:`CompleteSignatureExemption` (``detector.saturation_exempt_complete``)
does not block the samples whose smoothed residual r has one motor's complete-failure
signature, for i = argmax of eq. 6::

    S_i >= COMPLETE_SIGNATURE_SCORE                         aligned with -m_i
    0.9 <= delta_f / f_i <= 1.2                             as large as all of its thrust (eq. 7)
    delta_f >= isolation.complete_failure_min_loss_n       and that thrust not small

(a motor the allocation drives to idle has a small thrust any residual is "all of").
"""
from __future__ import annotations

import numpy as np

SATURATION_LEAD_S = 0.1         # the saturation must precede the residual by this much [s]
COMPLETE_SIGNATURE_SCORE = 0.95           # exemption: alignment with -m_i [-]
COMPLETE_SIGNATURE_FRACTION = (0.9, 1.2)  # ... and loss fraction of the motor's modelled thrust [-]


class CompleteSignatureExemption:
    """The exemption of the module docstring. ``exempt`` (B,) bool: the blocked samples it
    let through at the last step. ``loss_size(r, motor, f_model) -> (delta_f [N], fraction)``
    is eq. 7 (or its least-squares twin)."""

    def __init__(self, loss_size, min_loss_n: float, batch_size: int):
        self.loss_size = loss_size
        self.min_loss_n = min_loss_n
        self._false = np.zeros(int(batch_size), dtype=bool)
        self.exempt = self._false

    def signature(self, r, scores, best, f_model) -> np.ndarray:
        """(B,) bool: does residual r (B,3) [N m] look like motor ``best``'s complete failure?"""
        align = np.take_along_axis(scores, best[:, None], 1)[:, 0]
        sev_n, frac = self.loss_size(r, best, f_model)
        lo, hi = COMPLETE_SIGNATURE_FRACTION
        with np.errstate(invalid="ignore"):
            return ((align >= COMPLETE_SIGNATURE_SCORE) & (frac >= lo) & (frac <= hi)
                    & (sev_n >= self.min_loss_n))

    def release(self, blocked, r, scores, best, f_model) -> np.ndarray:
        """``blocked`` (B,) without the samples that have the signature (needs f_model (B,N) [N])."""
        if f_model is not None and blocked.any():
            self.exempt = blocked & self.signature(r, scores, best, f_model)
            return blocked & ~self.exempt
        if self.exempt.any():
            self.exempt = self._false
        return blocked


class SaturationGuard:
    """The saturation inhibit of the module docstring, from the ``detector`` section
    (``saturation_hold_s``) and the motor limits [N]. State (B,) [s]: ``sat_start_s``
    (t_sat), ``above_start_s`` (t_above), ``sat_last_s`` (last sample at a limit)."""

    def __init__(self, detector, f_min_n: float, f_max_n: float, batch_size: int,
                 exemption: CompleteSignatureExemption | None = None):
        B = int(batch_size)
        self.hold_s = detector.saturation_hold_s
        self.exemption = exemption
        self._f_hi_n = f_max_n * (1 - 1e-9)
        self._f_lo_n = f_min_n + 1e-9
        self._hold_tol_s = self.hold_s + 1e-9
        self._saturated = self._saturated_held if self.hold_s > 0 else self._saturated_now
        self.sat_start_s = np.full(B, np.inf)
        self.sat_last_s = np.full(B, -np.inf)
        self.above_start_s = np.full(B, np.inf)

    def _saturated_now(self, t: float, f_cmd_n) -> np.ndarray:
        """(B,) bool: a motor command at its limit at this sample."""
        fc = np.asarray(f_cmd_n, dtype=float)
        return ((fc >= self._f_hi_n) | (fc <= self._f_lo_n)).any(axis=1)

    def _saturated_held(self, t: float, f_cmd_n) -> np.ndarray:
        """(B,) bool: a motor command at its limit within the last ``hold_s``."""
        self.sat_last_s = np.where(self._saturated_now(t, f_cmd_n), t, self.sat_last_s)
        return t - self.sat_last_s <= self._hold_tol_s

    def blocked(self, t: float, f_cmd_n, stat_n_m, threshold_n_m, r_smooth, scores, best, f_model) -> np.ndarray:
        """(B,) bool: may no declaration start at stamp t [s]? (``r_smooth``, eq. 6's
        ``scores`` and ``best`` motor and the modelled thrusts are for the exemption.)"""
        sat = self._saturated(t, f_cmd_n)
        # start times are inf outside a run, so min() keeps a run's first sample
        self.sat_start_s = np.where(sat, np.minimum(self.sat_start_s, t), np.inf)
        self.above_start_s = np.where(stat_n_m > threshold_n_m, np.minimum(self.above_start_s, t), np.inf)
        blocked = sat & (self.sat_start_s < self.above_start_s - SATURATION_LEAD_S)
        if self.exemption is not None:
            blocked = self.exemption.release(blocked, r_smooth, scores, best, f_model)
        return blocked

    def counts_for_calibration(self, t_s: float) -> np.ndarray:
        """(B,) bool: may the sample at t_s [s] set a calibrated threshold? Not where a motor
        has been at its limit for SATURATION_LEAD_S (no declaration can start there,
        whatever the threshold), unless the exemption let it through."""
        counts = (t_s - self.sat_start_s) < SATURATION_LEAD_S - 1e-9
        return counts if self.exemption is None else counts | self.exemption.exempt
