r"""Complete failures: the fraction test, its lead-compensated twin, and the hold after the drop.

:class:`CompleteFailureTest`: a declared loss is reported complete (``FaultKind.COMPLETE``)
when eq. 7 gives, on the motor's modelled thrust::

    fraction >= isolation.complete_failure_fraction   and   delta_f >= isolation.complete_failure_min_loss_n [N]

:class:`LeadCompensatedTest` (``isolation.complete_failure_lead``): the fraction of eq. 7
follows a step of the fault moment through the DOB's first-order lag (``dob.tau_s``) and
the smoothing (``isolation.smoothing_s``), and reaches 0.9 of a complete failure some
80 ms after the failure. The lead-compensated residual undoes both lags to first order::

    r_lead = r_smooth + (tau_dob + tau_smooth) (r_smooth,k - r_smooth,k-1) / dt

and a complete failure is declared when the fraction test on r_lead, for the motor eq. 6
picks on r_lead, passes for ``detector.debounce_samples`` consecutive samples on the same
motor, between a detection and the moment the severity settles (from then on the
mean-residual rule alone decides). The decision and that motor are latched: closing the
loop drops the motor at once, after which its residual vanishes and nothing could revise it.

:class:`CompleteFailureHold`: for the same reason a complete failure stays reported once
its motor is no longer commanded (modelled thrust below COMPLETE_IDLE_FRACTION of hover:
dropped from the allocation), with fraction 1 and, in newtons, the motor's modelled thrust
when it was first reported complete (not the last value before idle: after the drop the
model decays through the rotor lag, and the fraction stays near 1 all the way down).
"""
from __future__ import annotations

import numpy as np

from ..fault_kind import FaultKind
from ..isolation import MixerIsolation, isolate

COMPLETE_IDLE_FRACTION = 0.05    # a motor commanded below this fraction of hover thrust counts as dropped [-]


class CompleteFailureTest:
    """The fraction test, from the ``isolation`` section (``complete_failure_fraction``,
    ``complete_failure_min_loss_n``)."""

    def __init__(self, isolation):
        self.fraction = isolation.complete_failure_fraction
        self.min_loss_n = isolation.complete_failure_min_loss_n

    def __call__(self, sev_n: np.ndarray, frac: np.ndarray) -> np.ndarray:
        """(B,) bool: is a loss of delta_f (B,) [N], fraction (B,) [-] complete?"""
        with np.errstate(invalid="ignore"):
            return (frac >= self.fraction) & (sev_n >= self.min_loss_n)


class LeadCompensatedTest:
    """The lead-compensated test of the module docstring. ``tau_lead_s`` = dob.tau_s +
    isolation.smoothing_s [s]; state (B,): ``early_complete`` (declared, latched),
    ``count`` (consecutive passes), ``motor`` (their motor, -1 none)."""

    def __init__(self, isolation, dob_tau_s: float, debounce_samples: int, batch_size: int,
                 iso: MixerIsolation, loss_size, is_complete: CompleteFailureTest):
        B = int(batch_size)
        self.tau_lead_s = dob_tau_s + isolation.smoothing_s
        self.debounce_samples = debounce_samples
        self.iso, self.loss_size, self.is_complete = iso, loss_size, is_complete
        self.early_complete = np.zeros(B, dtype=bool)
        self.count = np.zeros(B, dtype=int)
        self.motor = np.full(B, -1)

    def step(self, dt: float, rows, r_smooth, r_prev, f_model, latched_motor) -> np.ndarray:
        """One sample on ``rows`` (B,) (detected, severity not settled yet); returns the
        latched motor (B,), changed where a complete failure is newly declared."""
        if f_model is None:
            return latched_motor
        prev = r_smooth if r_prev is None else r_prev
        r_lead = r_smooth + self.tau_lead_s / dt * (r_smooth - prev)
        best = isolate(self.iso.scores(r_lead))
        ok = (rows & ~self.early_complete & self.is_complete(*self.loss_size(r_lead, best, f_model))
              & ((self.count == 0) | (best == self.motor)))
        self.count = np.where(ok, self.count + 1, 0)
        self.motor = np.where(ok, best, -1)
        new = self.count >= self.debounce_samples
        if new.any():
            self.early_complete |= new
            latched_motor = np.where(new, best, latched_motor)
        return latched_motor

    def override(self, kind: np.ndarray) -> np.ndarray:
        """The fault kinds (B,) with the early-declared complete failures."""
        if self.early_complete.any():
            return np.where(self.early_complete, FaultKind.COMPLETE, kind)
        return kind


class CompleteFailureHold:
    """The hold of the module docstring. ``complete`` (B,) bool: held; ``complete_sev``
    (B,2): its [delta_f N, fraction] (the thrust when first reported complete, 1)."""

    def __init__(self, hover_thrust_n: float, batch_size: int):
        B = int(batch_size)
        self.B = B
        self.idle_n = COMPLETE_IDLE_FRACTION * hover_thrust_n
        self.complete = np.zeros(B, dtype=bool)
        self.complete_sev = np.zeros((B, 2))
        self._prev_kind = np.zeros(B, dtype=int)
        self._prev_any3 = False                 # does _prev_kind hold a COMPLETE?
        self._prev_f_i = np.zeros(B)            # modelled thrust of the motor when first reported complete [N]

    def step(self, kind, motor, f_model, any_detected: bool) -> None:
        """Follow this sample's kinds (B,) and motors (B,): hold where a motor reported
        complete at the last sample is no longer commanded (needs f_model (B,N) [N])."""
        if f_model is not None and (self._prev_any3 or any_detected):
            was3, is3 = self._prev_kind == FaultKind.COMPLETE, kind == FaultKind.COMPLETE
            if self._prev_any3 or is3.any():
                f_i = np.take_along_axis(f_model, motor[:, None], 1)[:, 0]
                newly = was3 & (f_i < self.idle_n) & ~self.complete
                if newly.any():
                    self.complete_sev = np.where(newly[:, None], np.stack([self._prev_f_i, np.ones(self.B)], axis=1),
                                                 self.complete_sev)
                    self.complete |= newly
                self._prev_f_i = np.where(is3 & ~was3, f_i, self._prev_f_i)
        self._prev_kind = kind
        self._prev_any3 = any_detected and bool((kind == FaultKind.COMPLETE).any())

    def apply(self, kind, sev_n, frac, motor, latched_motor):
        """(kind, delta_f [N], fraction, motor) (B,) each, with the held complete failures."""
        if not self.complete.any():
            return kind, sev_n, frac, motor
        c = self.complete
        return (np.where(c, FaultKind.COMPLETE, kind), np.where(c, self.complete_sev[:, 0], sev_n),
                np.where(c, self.complete_sev[:, 1], frac), np.where(c, latched_motor, motor))
