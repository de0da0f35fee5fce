r"""The isolator stage: residual (eq. 4), isolation (eq. 6), severity (eq. 7), detection.

One sample, body FRD, batch B, the components of this subpackage composed::

    d_fault  = d_total - d_wind - trim                 residual       (eq. 4; trim, online C_moment optional)
    d_fault <- d_fault - H theta                       lag_calibration (each motor's lag error learnt, optional)
    d_fault <- d_fault - b                             online_trim    (baseline learnt while quiet, optional)
    r_smooth = low-pass(d_fault, smoothing_s)          residual
    S, i*    = eq. 6 on r_smooth                       (the motor latched at the detection)
    r_det    = low-pass(d_fault) or d_fault            statistic_filter (the detector's low-pass, optional)
    stat     = ||W r_det|| vs thr                      threshold      (fixed or airspeed-scheduled)
    thr     <- max(thr, k sigma(stat))                 noise_threshold (online rms of stat, optional)
    thr     <- max(thr, mu + k sd (stat))              normalised_threshold (online mean, std; optional)
    stat    <- (thr / k) ||d_fault / sigma_axis||      whitened_test (per-axis online rms; optional)
    g_i      = CUSUM of r_det along -m_i / sigma       direction_test (declares too; freezes the learners)
    g2_i     = the same, lower drift, in steady air     direction_test.steady_drift (optional)
    enabled  = armed and airborne and not blocked      airborne       (min_thrust_fraction > 0, optional),
                                                       saturation     (inhibit_on_saturation, optional)
    declared = debounce or CUSUM on stat / thr         detector       (detection.py)
    delta_f  = eq. 7 on r_bar (settled) or r_smooth    severity       (+ the refined isolation on r_bar)
    gain?    = sign test on r_bar and the deficit      sign_test      (isolation.sign_test, optional)
    kind     = none / loss / gain / complete           complete_failure (+ lead test, optional; + hold)

A feature that is off is absent: its component is None (or a null object chosen here at
construction), so the per-sample path tests no configuration flag.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import batch_array
from ..airframe import Airframe
from ..config import FdiConfig
from ..detection import make_detector
from ..fault_kind import FaultKind
from ..isolation import MixerIsolation, _row_norm, isolate
from ..rotor import RotorLag
from .airborne import make_airborne_gate
from .clock import SampleClock
from .direction_test import make_direction_test
from .lag_calibration import make_lag_calibration
from .complete_failure import COMPLETE_IDLE_FRACTION, CompleteFailureHold, CompleteFailureTest, LeadCompensatedTest
from .noise_threshold import make_noise_threshold, make_normalised_threshold
from .online_trim import make_online_trim
from .residual import make_smoother, make_statistic_filter, make_trim, make_wind_moment
from .saturation import CompleteSignatureExemption, SaturationGuard
from .severity import SettledSeverity, loss_size_of
from .sign_test import SignTest, corrected_deficit
from .threshold import make_threshold
from .whitened import make_whitened_test


@dataclass
class IsolatorOutput:
    """One isolator sample (arrays (B, ...)); motor indices are 0-based here."""

    t_s: float
    d_fault_n_m: np.ndarray
    residual_norm_n_m: np.ndarray
    scores: np.ndarray
    motor_idx: np.ndarray
    severity_n: np.ndarray
    severity_fraction: np.ndarray
    armed: bool
    detected: np.ndarray
    new_detection: np.ndarray
    detection_time_s: np.ndarray
    statistic_n_m: np.ndarray | None = None      # what the detector compares: ||W d_fault||
    threshold_n_m: np.ndarray | None = None      # the threshold in force at this sample
    fault_kind: np.ndarray | None = None         # FaultKind values (int64)
    airborne: np.ndarray | None = None           # (B,) bool, with the airborne gate (else None)


class IsolatorStage:
    """Residual (eq. 4), isolation (eq. 6), severity (eq. 7) and the detector (module docstring).

    Components (``None`` when their feature is off): ``trim`` (a null object when zero),
    ``online_trim``, ``noise_threshold``, ``normalised_threshold``, ``direction`` (null objects when
    off), ``whitened``, ``statistic_filter``,
    ``moment`` (online C_moment or the nominal one), ``lag_calibration`` (a null object when off),
    ``smoother``, ``threshold``,
    ``airborne_gate``, ``saturation`` (with its ``exemption``),
    ``detector``, ``severity``, ``sign_test``, ``complete_test``, ``lead``, ``hold``.
    ``latched_motor`` (B,) is the motor reported once detected (0-based).
    """

    def __init__(self, airframe: Airframe, cfg: FdiConfig, batch_size: int = 1, threshold_n_m=None):
        self.af, self.cfg, self.B = airframe, cfg, int(batch_size)
        det = cfg.detector
        self.threshold = make_threshold(det, det.threshold_n_m if threshold_n_m is None else threshold_n_m, self.B)
        w = np.asarray(det.axis_weights, dtype=float)
        self._weights = None if np.all(w == 1.0) else w            # W of ||W d_fault|| (None: the paper's norm)
        self._iso_weights = w if cfg.isolation.method == "weighted_projection" else None
        self.reset()

    def reset(self) -> None:
        """Back to the state before the first sample (every component rebuilt)."""
        af, cfg, B = self.af, self.cfg, self.B
        self.clock = SampleClock(1.0 / cfg.fdi.rate_hz)
        self.lag = RotorLag(B, af.n_motors, af.rotor_tau_s)
        self.detector = make_detector(cfg.detector, B, self.threshold.threshold_n_m)
        self.trim = make_trim(cfg.trim)
        self.online_trim = make_online_trim(cfg.online_trim, B)
        self.noise_threshold = make_noise_threshold(cfg.noise_threshold, B)
        self.normalised_threshold = make_normalised_threshold(cfg.normalised_threshold, B)
        self.moment = make_wind_moment(cfg.calibration, af.c_moment_n_s, B)
        self.lag_calibration = make_lag_calibration(cfg.lag_calibration, af.mixer, af.rotor_tau_s, cfg.dob.tau_s, B)
        self.whitened = make_whitened_test(cfg.whitened_test, cfg.detector.axis_weights, B, self.moment,
                                           self.lag, af.mixer,
                                           self.lag_calibration if cfg.lag_calibration.widen else None)
        self.direction = make_direction_test(cfg.direction_test, af.mixer, B, self.whitened)
        self.airborne_gate = make_airborne_gate(cfg.airborne, af.mass_kg * af.gravity_m_s2, B)
        self.smoother = make_smoother(cfg.isolation)
        self.statistic_filter = make_statistic_filter(cfg.statistic_filter)
        self._isolation = iso = MixerIsolation(af.mixer, self._iso_weights)
        self._loss_size = loss_size_of(iso, COMPLETE_IDLE_FRACTION * af.hover_thrust_n)
        self.complete_test = CompleteFailureTest(cfg.isolation)
        self.saturation = self._make_saturation_guard()
        self.severity = SettledSeverity(cfg.isolation, iso, B, af.n_motors)
        self.sign_test = (SignTest(af.mixer, af.c_drag_n_s_m, B, signed_size=self._iso_weights is not None)
                          if cfg.isolation.sign_test else None)
        self.lead = (LeadCompensatedTest(cfg.isolation, cfg.dob.tau_s, cfg.detector.debounce_samples, B,
                                         iso, self._loss_size, self.complete_test)
                     if cfg.isolation.complete_failure_lead else None)
        self.hold = CompleteFailureHold(af.hover_thrust_n, B)
        self.latched_motor = np.zeros(B, dtype=int)
        self._arm_time_s = cfg.detector.arm_time_s + self.moment.warmup_s + self.online_trim.warmup_s
        self._false = np.zeros(B, dtype=bool)

    def _make_saturation_guard(self) -> SaturationGuard | None:
        """The saturation guard (``detector.inhibit_on_saturation``) and its exemption."""
        det = self.cfg.detector
        if not det.inhibit_on_saturation:
            return None
        exemption = (CompleteSignatureExemption(self._loss_size, self.cfg.isolation.complete_failure_min_loss_n, self.B)
                     if det.saturation_exempt_complete else None)
        return SaturationGuard(det, self.af.f_min_n, self.af.f_max_n, self.B, exemption)

    # ------------------------------------------------------------------ one sample
    def step(self, t_s: float, d_total_n_m, d_wind_n_m, f_cmd_n=None, airspeed_m_s=None,
             thrust_deficit_n=None) -> IsolatorOutput:
        """DOB output and wind moment (B,3) FRD [N m], motor commands (B,N) [N], estimated
        horizontal airspeed (B,) [m/s] and thrust deficit (B,) [N] -> one isolator sample."""
        # Hot path of the Monte Carlo: the branches on "any vehicle of the batch ..." skip
        # the work whose result is known (nothing settled, nothing detected, no complete
        # failure); the arrays they leave are exactly those the full expressions give.
        d_total = batch_array(d_total_n_m, "d_total_n_m", self.B, (3,))
        d_wind = batch_array(d_wind_n_m, "d_wind_n_m", self.B, (3,))
        dt = self.clock.tick(t_s)
        t = float(t_s)
        f_model = self.lag.step(dt, f_cmd_n) if f_cmd_n is not None else None
        d_total = self.lag_calibration.remove(dt, self.trim.remove(d_total), f_model, f_cmd_n)
        d_raw = d_total - self.moment.correct(d_wind)                  # eq. (4)
        d_fault = self.online_trim.remove(d_raw)
        norm = _row_norm(d_fault)
        r_smooth = self.smoother.step(dt, d_fault)
        scores = self._isolation.scores(r_smooth)                      # eq. (6)
        best = isolate(scores)
        armed = (t - self.clock.t0) >= self._arm_time_s
        r_det = d_fault if self.statistic_filter is None else self.statistic_filter.step(dt, d_fault)
        if self._weights is not None:
            stat = _row_norm(r_det * self._weights)
        else:
            stat = norm if self.statistic_filter is None else _row_norm(r_det)
        thr = self.normalised_threshold.at(self.noise_threshold.at(self.threshold.at(airspeed_m_s)))
        if self.whitened is not None:
            stat = self.whitened.statistic(r_det, thr)
        enabled, airborne = armed, True
        if self.airborne_gate is not None:                             # (raises without f_cmd_n)
            airborne = self.airborne_gate.step(t, f_cmd_n)
            enabled = armed & airborne
        if self.saturation is not None and f_cmd_n is not None:
            enabled = enabled & ~self.saturation.blocked(t, f_cmd_n, stat, thr, r_smooth, scores, best, f_model)
        new = self.detector.step(t, stat, enabled, threshold_n_m=thr)
        fired, dir_motor = self.direction.step(dt, r_det, self.whitened.sigma if self.whitened else None, enabled)
        new_dir = self.detector.declare(t, fired)
        best = np.where(new_dir & ~new, dir_motor, best)
        new = new | new_dir
        frozen = self.direction.frozen(self.detector.detected)
        self.moment.learn(self.online_trim.remove(d_total), frozen, stat, thr, armed, airborne, airspeed_m_s)
        self.online_trim.learn(t, dt, d_raw, frozen, stat, thr, armed)
        self.lag_calibration.learn(d_fault, frozen, stat, thr, armed, airborne)
        self.noise_threshold.learn(dt, stat, frozen, thr, armed)
        self.normalised_threshold.learn(dt, stat, frozen, thr, armed)
        if self.whitened is not None:
            self.whitened.learn(dt, r_det, stat, frozen, thr, armed)
        det = self.detector.detected
        any_det = bool(det.any())
        if self.sign_test is not None and thrust_deficit_n is not None:
            self.sign_test.track(enabled & (stat > thr), thrust_deficit_n)   # the samples the debounce counts
            best_new = self.sign_test.declare(new, det, scores, best, r_smooth)
        else:
            best_new = best
        motor, r_for_sev, f_for_sev = self._isolate(t, dt, det, any_det, new, best, best_new, d_fault, r_smooth,
                                                    f_model, thrust_deficit_n)
        kind, sev_n, frac, motor = self._classify(det, any_det, motor, r_for_sev, f_for_sev, f_model)
        return IsolatorOutput(t, d_fault, norm, scores, motor, sev_n, frac, armed,
                              det.copy(), new, self.detector.detection_time_s.copy(),
                              stat, thr, kind, None if self.airborne_gate is None else airborne)

    def _isolate(self, t, dt, det, any_det, new, best, best_new, d_fault, r_smooth, f_model, thrust_deficit_n):
        """The motor (B,) and the residual and thrusts eq. 7 uses: latch at the detection
        (``best_new``: eq. 6, or the sign test's gain motor), the settled mean and its refined
        isolation, the lead test before it settles."""
        if any_det:
            self.latched_motor = np.where(new, best_new, self.latched_motor)
            settled = self.severity.settled(t, det, self.detector.detection_time_s)
            any_settled = bool(settled.any())
        else:     # new is all False: latched_motor is unchanged
            settled, any_settled = self._false, False
        sign_test = self.sign_test if thrust_deficit_n is not None else None
        if any_settled:
            r_for_sev, f_for_sev = self._settle(dt, settled, d_fault, r_smooth, f_model, sign_test, thrust_deficit_n)
        else:
            # nothing settled: the running mean, its scores and the loss/gain test are all zero
            r_for_sev, f_for_sev = self.severity.clear(r_smooth, f_model)
            if sign_test is not None:
                sign_test.clear()
        if self.lead is not None and any_det:
            self.latched_motor = self.lead.step(dt, det & ~settled, r_smooth, self.smoother.r_prev, f_model,
                                                self.latched_motor)
        motor = np.where(det, self.latched_motor, best) if any_det else best
        return motor, r_for_sev, f_for_sev

    def _settle(self, dt, settled, d_fault, r_smooth, f_model, sign_test, thrust_deficit_n):
        """The settled rows: running means, the isolation refined on r_bar (and the sign
        test), the latched motor moved to it unless a complete failure is declared."""
        r_for_sev, f_for_sev, w = self.severity.update(dt, settled, d_fault, r_smooth, f_model)
        sc_settled, refined = self.severity.refine()
        early = self.early_complete
        if sign_test is not None:
            refined = sign_test.decide(settled, w, sc_settled, refined, thrust_deficit_n, early,
                                       self.severity.r_sev, self.moment.c_yaw_n_s())
        self.latched_motor = np.where(settled & ~(self.hold.complete | early), refined, self.latched_motor)
        return r_for_sev, f_for_sev

    def _classify(self, det, any_det, motor, r_for_sev, f_for_sev, f_model):
        """(kind, delta_f [N], fraction, motor) (B,) each: eq. 7, its sign, the kind."""
        sev_n, frac = self._loss_size(r_for_sev, motor, f_for_sev)
        gain = self._false
        if self.sign_test is not None:
            sev_n, frac = self.sign_test.sign(sev_n, frac)
            gain = self.sign_test.gain
        if any_det:
            kind = np.where(~det, FaultKind.NONE,
                            np.where(gain, FaultKind.GAIN,
                                     np.where(self.complete_test(sev_n, frac), FaultKind.COMPLETE, FaultKind.LOSS)))
            if self.lead is not None:
                kind = self.lead.override(kind)
        else:
            kind = np.zeros(self.B, dtype=int)
        self.hold.step(kind, motor, f_model, any_det)
        return self.hold.apply(kind, sev_n, frac, motor, self.latched_motor)

    # ------------------------------------------------------------------ live tuning
    def tune(self, threshold_n_m=None, debounce_samples: int | None = None, axis_weights=None) -> None:
        """Change the detector on the running stage, in force from the next :meth:`step`
        (a ``ros2 param set``): the fixed threshold [N m], the debounce count, the axis
        weights W of ``||W d_fault||``. Nothing else is rebuilt: the debounce count
        already reached, the filters and the latched fault stay; a :meth:`reset` keeps the
        new values. Raises ValueError (or ParameterError) naming a bad value; then nothing
        is changed."""
        changes = {}
        if debounce_samples is not None:
            changes["detector.debounce_samples"] = debounce_samples
        if axis_weights is not None:
            if self._iso_weights is not None:
                raise ValueError("detector.axis_weights cannot change with isolation.method weighted_projection: "
                                 "the isolation's projection is built with them at start-up")
            changes["detector.axis_weights"] = [float(x) for x in axis_weights]
        cfg = self.cfg.replace(**changes) if changes else self.cfg     # checks every value first
        if threshold_n_m is not None:
            if self.cfg.detector.threshold_mode != "fixed":
                raise ValueError("detector.threshold_n_m is not in force with detector.threshold_mode "
                                 f"{self.cfg.detector.threshold_mode} (the schedule is)")
            self.threshold.set(threshold_n_m)
            self.detector.set_threshold(threshold_n_m)
        self.cfg = cfg
        self.detector.set_debounce(cfg.detector.debounce_samples)
        if self.lead is not None:
            self.lead.debounce_samples = cfg.detector.debounce_samples
        w = np.asarray(cfg.detector.axis_weights, dtype=float)
        self._weights = None if np.all(w == 1.0) else w
        if self.whitened is not None:
            self.whitened.set_weights(w)

    # ------------------------------------------------------------------ queries
    def counts_for_calibration(self, t_s: float) -> np.ndarray:
        """(B,) bool: may this sample's statistic set a calibrated threshold? All samples,
        except with ``inhibit_on_saturation`` those where a motor has been at its limit for
        at least SATURATION_LEAD_S: no declaration can start there, whatever the threshold
        (the statistic, still under the threshold, cannot have risen first), so they would
        only inflate it with what the vehicle does outside its authority. The first
        SATURATION_LEAD_S of a saturation and the samples after it still count, and so do
        the samples ``saturation_exempt_complete`` exempts (they can declare)."""
        if self.saturation is None:
            return np.ones(self.B, dtype=bool)
        return self.saturation.counts_for_calibration(t_s)

    def threshold_for(self, airspeed_m_s=None) -> np.ndarray:
        """Threshold in force (B,) [N m] for the estimated horizontal airspeed (B,) [m/s]."""
        return self.threshold.at(airspeed_m_s)

    def deficit_corrected(self, motor_idx: np.ndarray) -> np.ndarray:
        """Mean thrust deficit [N] (B,) with the vertical-wind error taken out through the yaw
        axis, for the loss hypothesis ``motor_idx`` (B,) (:mod:`.sign_test`)."""
        return corrected_deficit(self.deficit_sev, self.severity.r_sev, self.af.mixer, motor_idx,
                                 self.moment.c_yaw_n_s(), self.af.c_drag_n_s_m)

    @property
    def threshold_n_m(self):
        """The configured (fixed) threshold [N m], scalar or (B,)."""
        return self.threshold.threshold_n_m

    @threshold_n_m.setter
    def threshold_n_m(self, value) -> None:
        self.threshold.threshold_n_m = value

    @property
    def rls(self):
        """The online C_moment RLS (``calibration.online``), else None."""
        return self.moment.rls

    @property
    def calibration_learning(self) -> np.ndarray:
        """(B,) bool: did the RLS learn at the last step?"""
        return self.moment.learning

    @property
    def r_smooth(self) -> np.ndarray | None:
        """The smoothed residual (B,3) [N m] of the last step."""
        return self.smoother.r

    @property
    def r_sev(self) -> np.ndarray:
        """The settled mean residual r_bar (B,3) [N m] (0 where not settled)."""
        return self.severity.r_sev

    @property
    def f_sev(self) -> np.ndarray:
        """The mean modelled thrust f_bar (B,N) [N] over r_bar's window."""
        return self.severity.f_sev

    @property
    def deficit_sev(self) -> np.ndarray:
        """The mean thrust deficit (B,) [N] over r_bar's window (0 without the sign test)."""
        return np.zeros(self.B) if self.sign_test is None else self.sign_test.deficit_sev

    @property
    def gain(self) -> np.ndarray:
        """(B,) bool: a thrust gain is reported (never without the sign test)."""
        return self._false if self.sign_test is None else self.sign_test.gain

    @property
    def complete(self) -> np.ndarray:
        """(B,) bool: a complete failure is held (its motor no longer commanded)."""
        return self.hold.complete

    @property
    def early_complete(self) -> np.ndarray:
        """(B,) bool: a complete failure declared by the lead-compensated test (latched)."""
        return self._false if self.lead is None else self.lead.early_complete

    @property
    def airborne(self) -> np.ndarray:
        """(B,) bool: airborne at the last step (the airborne gate; always True without it)."""
        return np.ones(self.B, dtype=bool) if self.airborne_gate is None else self.airborne_gate.airborne.copy()

    @property
    def sat_start_s(self) -> np.ndarray:
        """Start of the current saturation (B,) [s] (inf outside one, or without the guard)."""
        return np.full(self.B, np.inf) if self.saturation is None else self.saturation.sat_start_s
