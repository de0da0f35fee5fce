"""The PI-FDI chain as three stages, each wrapped by one ROS 2 node, and their composition.

One IMU sample flows through::

    WindStage      IMU + velocity + command wrench -> wind EKF (eq. 1) -> d_wind (eq. 2)
    DobStage       gyro + command wrench           -> DOB (eq. 3)      -> d_total
    IsolatorStage  d_total, d_wind (+ motor cmds)  -> d_fault (eq. 4), scores (eq. 6),
                                                      severity (eq. 7), detection
    StandardDobDetector  the Table 2 baseline: the same detector on the raw DOB output

:class:`FdiPipeline` chains the stages in-process (Case 1, Monte Carlo, bag analysis);
the nodes call the very same stage classes, one per process. Every array has a leading
batch axis B. Body frame FRD, world NED, SI units.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ._checks import InputError, batch_array, positive_dt
from .airframe import Airframe
from .detection import CusumDetector, ThresholdDetector
from .dob import DisturbanceObserver
from .frames import quat_to_rotmat
from .isolation import MixerIsolation, _row_norm, isolate
from .config import FdiConfig
from .rotor import RotorLag
from .wind_ekf import WindEKF
from .wind_moment import wind_moment


ISOLATION_METHODS = ("paper", "weighted_projection")
SATURATION_LEAD_S = 0.1         # inhibit_on_saturation: saturation must precede the residual by this much [s]
COMPLETE_SIGNATURE_SCORE = 0.95           # detector.saturation_exempt_complete: alignment with -m_i [-]
COMPLETE_SIGNATURE_FRACTION = (0.9, 1.2)  # ... and loss fraction of the motor's commanded thrust [-]
COMPLETE_IDLE_FRACTION = 0.05    # a motor commanded below this fraction of hover thrust counts as dropped [-]


class _Clock:
    """dt from successive stamps; rejects stamps that do not increase."""

    def __init__(self, nominal_dt_s: float):
        self.nominal_dt_s = nominal_dt_s
        self.t_prev: float | None = None
        self.t0: float | None = None

    def tick(self, t_s: float) -> float:
        t = float(t_s)
        if not math.isfinite(t):
            raise InputError(f"stamp must be finite, got {t_s}")
        if self.t_prev is None:
            self.t0, self.t_prev = t, t
            return self.nominal_dt_s
        dt = positive_dt(t - self.t_prev, "stamp difference")
        self.t_prev = t
        return dt


class WindStage:
    """Wind EKF (eq. 1) + wind moment (eq. 2). Outputs NED wind [m/s] and d_wind [N m].

    With ``wind_ekf.measurement: body_3d`` the wind is 3-D (see :mod:`.wind_ekf`) and the
    wind moment uses the full air-relative velocity. Once a fault is declared, the thrust
    the faulty motor lost must not be taken for an updraft: with ``lost_thrust_n`` (the
    isolator's signed severity [N], NaN where unknown) the z measurement uses the thrust
    model minus that loss and the vertical channel keeps tracking the turbulence;
    otherwise ``fault_declared`` freezes the vertical channel of those vehicles.
    """

    def __init__(self, airframe: Airframe, cfg: FdiConfig, batch_size: int = 1):
        self.af, self.cfg, self.B = airframe, cfg, int(batch_size)
        self.three_d = cfg.wind_ekf.measurement == "body_3d"
        self.ekf = WindEKF(self.B, c_drag_n_s_m=airframe.c_drag_n_s_m, mass_kg=airframe.mass_kg,
                           dt_nominal_s=1.0 / cfg.fdi.rate_hz, bandwidth_rad_s=cfg.wind_ekf.bandwidth_rad_s,
                           accel_noise_m_s2=cfg.wind_ekf.accel_noise_m_s2,
                           initial_std_m_s=cfg.wind_ekf.initial_std_m_s, backend=cfg.wind_ekf.backend,
                           dim=3 if self.three_d else 2,
                           vertical_bandwidth_rad_s=cfg.wind_ekf.vertical_bandwidth_rad_s)
        self.reset()

    def reset(self) -> None:
        self.clock = _Clock(1.0 / self.cfg.fdi.rate_hz)
        self.lag = RotorLag(self.B, 4, self.af.rotor_tau_s)
        self.ekf.reset()
        self._initialised = False
        self._H_t = np.empty((2, 2, self.B))
        self._deficit_inputs = None
        self._thrust_deficit_n = None

    def step(self, t_s: float, f_b_m_s2, q_nb, v_n_m_s, wrench_cmd,
             fault_declared=None, lost_thrust_n=None) -> tuple[np.ndarray, np.ndarray]:
        """IMU specific force (B,3) FRD [m/s^2], attitude quaternion (B,4) body->NED,
        velocity (B,3) NED [m/s], command wrench [T N, tau N m] (B,4); ``fault_declared``
        (B,) bool and ``lost_thrust_n`` (B,) [N] (used by ``body_3d`` only).
        Returns (wind_n_m_s (B,3) NED, z = 0 unless ``body_3d``; d_wind_n_m (B,3) FRD)."""
        B = self.B
        f_b = batch_array(f_b_m_s2, "f_b_m_s2", B, (3,))
        q = batch_array(q_nb, "q_nb", B, (4,))
        v = batch_array(v_n_m_s, "v_n_m_s", B, (3,))
        dt = self.clock.tick(t_s)
        wrench = self.lag.step(dt, wrench_cmd)
        R = quat_to_rotmat(q)
        k = self.ekf.H_gain
        if self.three_d:
            # z = f_b = k R^T (w - v) + [0, 0, -T/m], T the modelled thrust
            RT = np.swapaxes(R, 1, 2)
            z = f_b
            H = k * RT
            off = -k * (RT @ v[:, :, None])[:, :, 0]
            off[:, 2] -= wrench[:, 0] / self.af.mass_kg
            freeze = None if fault_declared is None else np.asarray(fault_declared, bool).reshape(B).copy()
            if lost_thrust_n is not None:
                lost = np.asarray(lost_thrust_n, dtype=float).reshape(B)
                known = np.isfinite(lost)
                off[:, 2] += np.where(known, lost, 0.0) / self.af.mass_kg     # T_true = T_model - lost
                if freeze is not None:
                    freeze &= ~known
        elif self.cfg.wind_ekf.measurement == "body_xy":
            # z = f_b,xy = k [R^T (w - v)]_xy with w = [x, 0]: thrust-free
            RT = np.swapaxes(R, 1, 2)
            z = f_b[:, :2]
            off = -k * (RT[:, :2, :] @ v[:, :, None])[:, :, 0]
            if self.ekf.backend == "vectorized" and self._initialised:
                # the batched filter works on component-major arrays: H_t[i, j] = k R[:, j, i]
                H_t = np.multiply(k, np.transpose(R[:, :2, :2], (2, 1, 0)), out=self._H_t)
                wind = np.zeros((B, 3))
                wind[:, :2] = self.ekf.step_2d_t(dt, z.T, off.T, H_t).T
                return self._finish(wind, v, f_b, R, wrench)
            H = k * RT[:, :2, :2]
        else:
            z = (R @ f_b[:, :, None])[:, :2, 0]
            a_thrust = R[:, :2, 2] * (-wrench[:, 0:1] / self.af.mass_kg)
            H = np.broadcast_to(k * np.eye(2), (B, 2, 2))
            off = a_thrust - k * v[:, :2]
        if not self._initialised:
            # invert the measurement on the first sample so the filter starts near the truth
            self.ekf.set_state(np.linalg.solve(H, (z - off)[:, :, None])[:, :, 0])
            self._initialised = True
        if self.three_d:
            wind = self.ekf.step(dt, z, off, H, freeze_vertical=freeze).copy()
        else:
            x = self.ekf.step(dt, z, off, H)
            wind = np.concatenate([x, np.zeros((B, 1))], axis=1)
        return self._finish(wind, v, f_b, R, wrench)

    def _finish(self, wind, v, f_b, R, wrench):
        v_rel = wind - v
        self.airspeed_m_s = np.sqrt(v_rel[:, 0] ** 2 + v_rel[:, 1] ** 2)   # estimated horizontal airspeed
        self._deficit_inputs = (wrench, f_b[:, 2].copy(), R, v_rel)
        self._thrust_deficit_n = None
        d_wind = wind_moment(self.af.wind_moment_law, self.af.c_moment_n_s, v_rel, R)
        return wind, d_wind

    @property
    def thrust_deficit_n(self) -> np.ndarray:
        """Thrust deficit (B,) [N] at the last step (computed when first asked for)."""
        if self._thrust_deficit_n is None and self._deficit_inputs is not None:
            wrench, f_bz, R, v_rel = self._deficit_inputs
            # modelled thrust minus the thrust the accelerometer's z axis shows,
            # f_b,z = -T/m + k [R^T v_rel]_z  ->  T_meas = -m (f_b,z - k [R^T v_rel]_z); > 0 for a loss
            drag_z = self.ekf.H_gain * np.einsum("bj,bj->b", R[:, :, 2], v_rel)
            self._thrust_deficit_n = wrench[:, 0] + self.af.mass_kg * (f_bz - drag_z)
        return self._thrust_deficit_n


class DobStage:
    """Disturbance observer (eq. 3) with u_m from the lagged command wrench."""

    def __init__(self, airframe: Airframe, cfg: FdiConfig, batch_size: int = 1):
        self.af, self.cfg, self.B = airframe, cfg, int(batch_size)
        self.reset()

    def reset(self) -> None:
        self.clock = _Clock(1.0 / self.cfg.fdi.rate_hz)
        self.lag = RotorLag(self.B, 4, self.af.rotor_tau_s)
        self.dob = DisturbanceObserver(self.B, self.af.inertia_kg_m2, self.cfg.dob.tau_s)

    def step(self, t_s: float, omega_b_rad_s, wrench_cmd) -> np.ndarray:
        """Gyro (B,3) FRD [rad/s] and command wrench (B,4) -> d_total (B,3) FRD [N m]."""
        dt = self.clock.tick(t_s)
        wrench = self.lag.step(dt, wrench_cmd)
        return self.dob.step(dt, omega_b_rad_s, wrench[:, 1:4])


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
    fault_kind: np.ndarray | None = None         # 0 none, 1 thrust loss, 2 thrust gain (bias), 3 complete failure


class IsolatorStage:
    """Residual (eq. 4), isolation (eq. 6), severity (eq. 7) and the detector.

    Before a detection, scores and severity use the residual low-passed with
    ``smoothing_s``. At the detection the motor is latched (argmax of eq. 6); once the DOB has settled
    (``severity_delay_s`` after the detection) the severity uses the mean residual since
    then (over at most ``severity_window_s``, then a moving exponential average with that
    time constant), which averages turbulence out, and the isolation is re-evaluated on
    that mean residual.

    The detector compares ``||W d_fault||`` (``detector.axis_weights`` W, default identity:
    the paper's norm) with the threshold: fixed (``detector.threshold_n_m``) or, with
    ``detector.threshold_mode: airspeed_schedule``, interpolated in a table of the estimated
    horizontal airspeed (``schedule_airspeed_m_s`` -> ``schedule_threshold_n_m``), since the
    residual floor grows with the wind.

    Complete failures are reported (``fault_kind`` 3) once the loss fraction reaches
    ``isolation.complete_failure_fraction``. The fraction of eq. 7 follows a step of the
    fault moment through the DOB's first-order lag (``dob.tau_s``) and the smoothing
    (``smoothing_s``): it reaches 0.9 of a complete failure some 80 ms after the failure.
    With ``isolation.complete_failure_lead`` a second test runs beside it on the
    lead-compensated residual, which undoes both lags to first order::

        r_lead = r_smooth + (tau_dob + tau_smooth) d r_smooth / dt

    A complete failure is declared when the fraction of eq. 7 on ``r_lead``, for the motor
    eq. 6 picks on ``r_lead``, stays at or above the complete-failure fraction for
    ``detector.debounce_samples`` consecutive samples on the same motor, between a detection
    and the moment the severity settles (``severity_delay_s`` later; from then on the
    mean-residual rule alone decides).
    The decision and that motor are latched: closing the loop drops the motor at once,
    after which its residual vanishes and nothing could revise it.

    ``detector.inhibit_on_saturation`` blocks new declarations while a motor has been at
    its limit since before the residual rose. A complete failure met in such flight (a
    motor already at its limit in a gust) would stay undeclared; with
    ``detector.saturation_exempt_complete`` the samples whose smoothed residual has one
    motor's complete-failure signature are not blocked: aligned with ``-m_i`` (eq. 6 score
    >= COMPLETE_SIGNATURE_SCORE) and as large as all of that motor's modelled thrust
    (fraction of eq. 7 within COMPLETE_SIGNATURE_FRACTION), that thrust being at least
    ``isolation.complete_failure_min_loss_n``.
    """

    def __init__(self, airframe: Airframe, cfg: FdiConfig, batch_size: int = 1, threshold_n_m=None):
        self.af, self.cfg, self.B = airframe, cfg, int(batch_size)
        self.threshold_n_m = cfg.detector.threshold_n_m if threshold_n_m is None else threshold_n_m
        w = np.asarray(cfg.detector.axis_weights, dtype=float)
        self._weights = None if np.all(w == 1.0) else w
        self._iso_weights = w if cfg.isolation.method == "weighted_projection" else None
        self.reset()

    def reset(self) -> None:
        self.clock = _Clock(1.0 / self.cfg.fdi.rate_hz)
        self.lag = RotorLag(self.B, self.af.n_motors, self.af.rotor_tau_s)
        if self.cfg.detector.sequential == "cusum":
            self.detector = CusumDetector(self.B, self.threshold_n_m, self.cfg.detector.debounce_samples,
                                          drift=self.cfg.detector.cusum_drift, limit_s=self.cfg.detector.cusum_limit_s)
        else:
            self.detector = ThresholdDetector(self.B, self.threshold_n_m, self.cfg.detector.debounce_samples)
        self.latched_motor = np.zeros(self.B, dtype=int)
        self.r_smooth = None
        self.r_sev = np.zeros((self.B, 3))
        self.f_sev = np.zeros((self.B, self.af.n_motors))   # mean modelled thrust over r_sev's window [N]
        self.n_sev = np.zeros(self.B)
        self.deficit_sev = np.zeros(self.B)
        self.gain = np.zeros(self.B, dtype=bool)
        self.complete = np.zeros(self.B, dtype=bool)        # a complete failure has been reported
        self.early_complete = np.zeros(self.B, dtype=bool)  # ... declared by the lead-compensated test (latched)
        self._lead_count = np.zeros(self.B, dtype=int)      # consecutive samples of that test above the fraction
        self._lead_motor = np.full(self.B, -1)              # the motor of that run (0-based, -1 none)
        self._r_smooth_prev = None
        self.sat_start_s = np.full(self.B, np.inf)          # start of the current saturation [s] (inhibit_on_saturation)
        self.sat_last_s = np.full(self.B, -np.inf)          # last sample with a motor at its limit [s]
        self.above_start_s = np.full(self.B, np.inf)        # start of the current run above threshold [s]
        self.complete_sev = np.zeros((self.B, 2))           # its [severity N, fraction] when reported
        self._prev_kind = np.zeros(self.B, dtype=int)
        self._prev_f_i = np.zeros(self.B)                   # commanded thrust of the motor while kind 3 [N]
        self._isolation = MixerIsolation(self.af.mixer, self._iso_weights)
        self._smooth_alpha: dict[float, float] = {}
        self._false = np.zeros(self.B, dtype=bool)
        self._exempt = self._false                          # blocked samples exempted (saturation_exempt_complete)
        self._prev_any3 = False                             # does _prev_kind hold a 3?
        self._thr_fixed = None
        self.rls = None
        self.calibration_learning = self._false             # (B,) did the RLS learn at the last step?
        if self.cfg.calibration.online:
            from .moment_rls import MomentCoefficientRLS
            self.rls = MomentCoefficientRLS(self.B, self.af.c_moment_n_s, forgetting=self.cfg.calibration.forgetting)

    def counts_for_calibration(self, t_s: float) -> np.ndarray:
        """(B,) bool: may this sample's statistic set a calibrated threshold? All samples,
        except with ``inhibit_on_saturation`` those where a motor has been at its limit for
        at least SATURATION_LEAD_S: no declaration can start there, whatever the threshold
        (the statistic, still under the threshold, cannot have risen first), so they would
        only inflate it with what the vehicle does outside its authority. The first
        SATURATION_LEAD_S of a saturation and the samples after it still count, and so do
        the samples ``saturation_exempt_complete`` exempts (they can declare)."""
        if not self.cfg.detector.inhibit_on_saturation:
            return np.ones(self.B, dtype=bool)
        return ((t_s - self.sat_start_s) < SATURATION_LEAD_S - 1e-9) | self._exempt

    def threshold_for(self, airspeed_m_s=None) -> np.ndarray:
        """Threshold in force (B,) [N m] for the estimated horizontal airspeed (B,) [m/s]."""
        if self.cfg.detector.threshold_mode == "fixed" or airspeed_m_s is None:
            src = self.threshold_n_m
            if self._thr_fixed is None or self._thr_fixed[0] is not src:
                self._thr_fixed = (src, np.broadcast_to(np.asarray(src, float), (self.B,)))
            return self._thr_fixed[1]
        return np.interp(airspeed_m_s, self.cfg.detector.schedule_airspeed_m_s, self.cfg.detector.schedule_threshold_n_m)

    def step(self, t_s: float, d_total_n_m, d_wind_n_m, f_cmd_n=None, airspeed_m_s=None,
             thrust_deficit_n=None) -> IsolatorOutput:
        # Hot path of the Monte Carlo: the branches on "any vehicle of the batch ..." skip
        # the work whose result is known (nothing settled, nothing detected, no complete
        # failure); the arrays they leave are exactly those the full expressions give.
        B = self.B
        d_total = batch_array(d_total_n_m, "d_total_n_m", B, (3,))
        d_wind = batch_array(d_wind_n_m, "d_wind_n_m", B, (3,))
        dt = self.clock.tick(t_s)
        t = float(t_s)
        f_model = self.lag.step(dt, f_cmd_n) if f_cmd_n is not None else None
        if self.rls is not None:
            # d_wind = C_nominal (.) phi for both laws: recover phi, use the calibrated C instead
            c_nom = self.af.c_moment_n_s
            phi = np.where(c_nom != 0, d_wind / np.where(c_nom != 0, c_nom, 1.0), 0.0)
            d_wind = self.rls.C * phi
        d_fault = d_total - d_wind                                   # eq. (4)
        norm = _row_norm(d_fault)
        if self.cfg.isolation.complete_failure_lead:      # the last sample's, for the lead test's derivative
            self._r_smooth_prev = self.r_smooth
        if self.r_smooth is None or self.cfg.isolation.smoothing_s <= 0:
            self.r_smooth = d_fault.copy()
        else:
            a = self._smooth_alpha.get(dt)
            if a is None:
                a = self._smooth_alpha[dt] = np.exp(-dt / self.cfg.isolation.smoothing_s)
            self.r_smooth = a * self.r_smooth + (1 - a) * d_fault
        iso = self._isolation
        scores = iso.scores(self.r_smooth)                           # eq. (6)
        best = isolate(scores)
        arm_time = self.cfg.detector.arm_time_s + (self.cfg.calibration.warmup_s if self.rls is not None else 0.0)
        armed = (t - self.clock.t0) >= arm_time
        w_ax = self._weights
        stat = norm if w_ax is None else _row_norm(d_fault * w_ax)
        thr = self.threshold_for(airspeed_m_s)
        enabled = armed
        if self.cfg.detector.inhibit_on_saturation and f_cmd_n is not None:
            # a motor at its limit since well before the residual rose (SATURATION_LEAD_S): the vehicle is at the edge of its
            # authority (wind beyond the envelope) and the residual floor calibrated in normal
            # flight does not hold, so no new declaration meanwhile. When the residual rose
            # first, the saturation is the controller answering a fault, and it is not inhibited.
            fc = np.asarray(f_cmd_n, dtype=float)
            sat = ((fc >= self.af.f_max_n * (1 - 1e-9)) | (fc <= self.af.f_min_n + 1e-9)).any(axis=1)
            hold = self.cfg.detector.saturation_hold_s
            if hold > 0:     # a motor chattering at its limit is one saturation, which ends `hold` after the last
                self.sat_last_s = np.where(sat, t, self.sat_last_s)
                sat = t - self.sat_last_s <= hold + 1e-9
            # start times are inf outside a run, so min() keeps a run's first sample
            self.sat_start_s = np.where(sat, np.minimum(self.sat_start_s, t), np.inf)
            self.above_start_s = np.where(stat > thr, np.minimum(self.above_start_s, t), np.inf)
            blocked = sat & (self.sat_start_s < self.above_start_s - SATURATION_LEAD_S)
            if self.cfg.detector.saturation_exempt_complete and f_model is not None and blocked.any():
                # one motor's complete failure is no saturation's doing either (class docstring)
                self._exempt = blocked & self._complete_signature(self.r_smooth, scores, best, f_model)
                blocked &= ~self._exempt
            elif self._exempt.any():
                self._exempt = self._false
            enabled = armed & ~blocked
        new = self.detector.step(t, stat, enabled, threshold_n_m=thr)
        if self.rls is not None:   # learn only while nothing is suspected
            quiet = (~self.detector.detected) & ((stat < self.cfg.calibration.freeze_fraction * thr) | (not armed))
            self.rls.update(phi, d_total, quiet)
            self.calibration_learning = quiet
        det = self.detector.detected
        any_det = bool(det.any())
        if any_det:
            self.latched_motor = np.where(new, best, self.latched_motor)
            # running mean of the residual since the detection (exponential once the window is full)
            settled = det & (t >= self.detector.detection_time_s + self.cfg.isolation.severity_delay_s - 1e-9)
            any_settled = bool(settled.any())
        else:     # new is all False: latched_motor is unchanged
            settled, any_settled = self._false, False
        if any_settled:
            n_max = max(1.0, self.cfg.isolation.severity_window_s / dt)
            self.n_sev = np.where(settled, np.minimum(self.n_sev + 1, n_max), 0.0)
            w = np.where(settled, 1.0 / np.maximum(self.n_sev, 1.0), 0.0)[:, None]
            self.r_sev = np.where(settled[:, None], (1 - w) * self.r_sev + w * d_fault, 0.0)
            r_for_sev = np.where(settled[:, None], self.r_sev, self.r_smooth)
            f_for_sev = f_model
            if f_model is not None:   # eq. 7's fraction: the mean loss over the mean thrust of the same window
                self.f_sev = np.where(settled[:, None], (1 - w) * self.f_sev + w * f_model, 0.0)   # (w = 1 first)
                f_for_sev = np.where(settled[:, None], self.f_sev, f_model)
            # once settled, the isolation is refined on the mean residual (more evidence, same rule)
            sc_settled = iso.scores(self.r_sev)
            refined = isolate(sc_settled)
            if self.cfg.isolation.sign_test and thrust_deficit_n is not None:
                # loss or gain? eq. 6 assumes a loss (direction -m_i); a thrust *gain* on motor j points
                # along +m_j, and on mirror pairs (m_j = -m_i) the two are the same moment. The mean
                # thrust deficit (> 0 loss, < 0 gain) decides; elsewhere the better-aligned hypothesis.
                dfc = np.asarray(thrust_deficit_n, dtype=float)
                self.deficit_sev = np.where(settled, (1 - w[:, 0]) * self.deficit_sev + w[:, 0] * dfc, 0.0)
                best_gain = np.argmin(sc_settled, axis=1)
                s_loss = np.take_along_axis(sc_settled, refined[:, None], 1)[:, 0]
                s_gain = -np.take_along_axis(sc_settled, best_gain[:, None], 1)[:, 0]
                tie = np.abs(s_loss - s_gain) < 0.05
                gain = np.where(tie, self.deficit_corrected(refined) < 0.0, s_gain > s_loss)
                self.gain = np.where(settled & ~self.early_complete, gain, False)
                refined = np.where(self.gain, best_gain, refined)
            self.latched_motor = np.where(settled & ~(self.complete | self.early_complete), refined,
                                          self.latched_motor)
        else:
            # nothing settled: the running mean, its scores and the loss/gain test are all zero
            if self.n_sev.any() or self.r_sev.any():
                self.n_sev, self.r_sev = np.zeros(B), np.zeros((B, 3))
            r_for_sev = self.r_smooth
            f_for_sev = f_model
            if self.cfg.isolation.sign_test and thrust_deficit_n is not None:
                if self.deficit_sev.any():
                    self.deficit_sev = np.zeros(B)
                if self.gain.any():
                    self.gain = np.zeros(B, dtype=bool)
        if self.cfg.isolation.complete_failure_lead and any_det:
            self._lead_test(dt, det & ~settled, f_model)
        motor = np.where(det, self.latched_motor, best) if any_det else best
        sev_n, frac = self._severity(r_for_sev, motor, f_for_sev)
        if self._iso_weights is None and self.gain.any():
            # eq. (7) is a size >= 0: a gain is a negative loss (the projection is signed already:
            # a gain on the motor projects onto -m_i as a negative loss)
            sev_n = np.where(self.gain, -sev_n, sev_n)
            frac = np.where(self.gain, -frac, frac)
        if any_det:
            kind = np.where(~det, 0, np.where(self.gain, 2, np.where(self._is_complete(sev_n, frac), 3, 1)))
            if self.early_complete.any():
                kind = np.where(self.early_complete, 3, kind)
        else:
            kind = np.zeros(B, dtype=int)
        # a complete failure stays reported once the motor is no longer commanded (dropped from
        # the allocation): its residual vanishes then, so the complete-failure report is held,
        # with fraction 1 and in newtons the motor's modelled thrust when it was first
        # reported complete (not the last value before idle: after the drop the model decays
        # through the rotor lag, and the fraction stays near 1 all the way down)
        if f_model is not None and (self._prev_any3 or any_det):
            was3, is3 = self._prev_kind == 3, kind == 3
            if self._prev_any3 or is3.any():
                f_i = np.take_along_axis(f_model, motor[:, None], 1)[:, 0]
                newly = was3 & (f_i < COMPLETE_IDLE_FRACTION * self.af.hover_thrust_n) & ~self.complete
                if newly.any():
                    self.complete_sev = np.where(newly[:, None], np.stack([self._prev_f_i, np.ones(self.B)], axis=1),
                                                 self.complete_sev)
                    self.complete |= newly
                self._prev_f_i = np.where(is3 & ~was3, f_i, self._prev_f_i)
        self._prev_kind = kind
        self._prev_any3 = any_det and bool((kind == 3).any())
        if self.complete.any():
            kind = np.where(self.complete, 3, kind)
            sev_n = np.where(self.complete, self.complete_sev[:, 0], sev_n)
            frac = np.where(self.complete, self.complete_sev[:, 1], frac)
            motor = np.where(self.complete, self.latched_motor, motor)
        return IsolatorOutput(t, d_fault, norm, scores, motor, sev_n, frac, armed,
                              det.copy(), new, self.detector.detection_time_s.copy(),
                              stat, thr, kind)

    def _severity(self, r: np.ndarray, motor: np.ndarray, f_model: np.ndarray):
        """Lost thrust [N] (B,) and fraction (B,) of eq. 7 (or of its least-squares twin,
        ``isolation.method``) on residual r for motor."""
        iso = self._isolation
        if self._iso_weights is None:
            return iso.severity(r, motor, f_model)
        return iso.severity_projection(r, motor, f_model)

    def _is_complete(self, sev_n: np.ndarray, frac: np.ndarray) -> np.ndarray:
        """(B,) bool: a loss of at least ``complete_failure_fraction`` of the motor's thrust
        and at least ``complete_failure_min_loss_n`` [N]: reported as a complete failure."""
        with np.errstate(invalid="ignore"):
            return (frac >= self.cfg.isolation.complete_failure_fraction) & (sev_n >= self.cfg.isolation.complete_failure_min_loss_n)

    def _complete_signature(self, r, scores, best, f_model) -> np.ndarray:
        """(B,) bool: does residual r look like one motor's complete failure? Aligned with
        -m_i (eq. 6 score >= COMPLETE_SIGNATURE_SCORE) and as large as all of that motor's
        commanded thrust (fraction of eq. 7 in COMPLETE_SIGNATURE_FRACTION), and at least
        ``isolation.complete_failure_min_loss_n`` of thrust (a motor the allocation is
        driving to idle has a small thrust any residual is "all of")."""
        align = np.take_along_axis(scores, best[:, None], 1)[:, 0]
        sev_n, frac = self._severity(r, best, f_model)
        lo, hi = COMPLETE_SIGNATURE_FRACTION
        with np.errstate(invalid="ignore"):
            return ((align >= COMPLETE_SIGNATURE_SCORE) & (frac >= lo) & (frac <= hi)
                    & (sev_n >= self.cfg.isolation.complete_failure_min_loss_n))

    def _lead_test(self, dt: float, det: np.ndarray, f_model: np.ndarray | None) -> None:
        """The lead-compensated complete-failure test (class docstring) on the rows ``det``
        (detected, severity not settled yet): updates ``early_complete`` and, where it is
        newly declared, ``latched_motor``. (Rows not settled carry no gain: nothing to undo.)"""
        if f_model is None:
            return
        prev = self.r_smooth if self._r_smooth_prev is None else self._r_smooth_prev
        r_lead = self.r_smooth + (self.cfg.dob.tau_s + self.cfg.isolation.smoothing_s) / dt * (self.r_smooth - prev)
        best = isolate(self._isolation.scores(r_lead))
        ok = (det & ~self.early_complete & self._is_complete(*self._severity(r_lead, best, f_model))
              & ((self._lead_count == 0) | (best == self._lead_motor)))
        self._lead_count = np.where(ok, self._lead_count + 1, 0)
        self._lead_motor = np.where(ok, best, -1)
        new = self._lead_count >= self.cfg.detector.debounce_samples
        if new.any():
            self.early_complete |= new
            self.latched_motor = np.where(new, best, self.latched_motor)

    def deficit_corrected(self, motor_idx: np.ndarray) -> np.ndarray:
        """Mean thrust deficit [N] with the vertical-wind error taken out through the yaw axis.

        An error e [m/s] in the vertical air-relative wind adds ``c_drag e`` to the thrust
        deficit (accelerometer z) and ``C_z e`` to the yaw residual; a thrust change on motor
        i adds ``-m_i dF`` to the moments. With dF from the roll/pitch residual (the loss
        hypothesis on ``motor_idx``; a gain on the mirror motor predicts the same yaw), the
        yaw residual left over gives e, and the deficit is corrected by ``c_drag e``.
        """
        c_z = (self.rls.C[:, 2] if self.rls is not None
               else np.full(self.B, float(self.af.c_moment_n_s[2])))   # per vehicle [N s]
        m = self.af.mixer[:, motor_idx].T                           # (B, 3) moment per newton of motor i
        mxy2 = np.maximum((m[:, :2] ** 2).sum(axis=1), 1e-12)
        d_f = -(self.r_sev[:, :2] * m[:, :2]).sum(axis=1) / mxy2     # loss [N] seen in roll/pitch
        ok = c_z != 0.0                                               # no yaw coupling: no correction
        e = np.where(ok, (self.r_sev[:, 2] + m[:, 2] * d_f) / np.where(ok, c_z, 1.0), 0.0)   # vertical wind error [m/s]
        return self.deficit_sev - self.af.c_drag_n_s_m * e


class StandardDobDetector:
    """Table 2's "standard DOB": the same detector on the raw DOB output.

    The raw output is referenced to its mean over ``baseline_window_s`` (a trim taken in
    calm flight), since the steady wind moment alone (about 1 N m at 10 m/s) would
    otherwise trip any useful threshold at once; what remains is the disturbance
    *change*, wind and fault lumped together.
    """

    def __init__(self, cfg: FdiConfig, batch_size: int = 1, threshold_n_m=None):
        self.cfg, self.B = cfg, int(batch_size)
        self.t0, self.t1 = cfg.baseline.reference_window_s
        self.detector = ThresholdDetector(self.B, cfg.detector.threshold_n_m if threshold_n_m is None else threshold_n_m,
                                          cfg.detector.debounce_samples)
        self._sum = np.zeros((self.B, 3))
        self._n = 0
        self._start: float | None = None
        self.reference = None
        self.residual_norm_n_m = None

    def step(self, t_s: float, d_total_n_m) -> tuple[np.ndarray, np.ndarray]:
        """Returns (residual (B,3) [N m] relative to the trim, newly declared (B,))."""
        d = batch_array(d_total_n_m, "d_total_n_m", self.B, (3,))
        if self._start is None:
            self._start = float(t_s)
        rel_t = float(t_s) - self._start
        if self.reference is None:
            if rel_t >= self.t0:
                self._sum += d
                self._n += 1
            if rel_t >= self.t1 and self._n:
                self.reference = self._sum / self._n
            self.residual_norm_n_m = np.zeros(self.B)
            return np.zeros_like(d), np.zeros(self.B, dtype=bool)
        r = d - self.reference
        self.residual_norm_n_m = _row_norm(r)          # ||r|| (B,) of this sample
        return r, self.detector.step(float(t_s), self.residual_norm_n_m)


@dataclass
class FdiSample:
    """One IMU-rate sample of estimator inputs (arrays (B, ...), FRD/NED, SI units)."""

    t_s: float
    omega_b_rad_s: np.ndarray
    f_b_m_s2: np.ndarray
    q_nb: np.ndarray
    v_n_m_s: np.ndarray
    f_cmd_n: np.ndarray          # commanded, clipped per-motor thrusts issued at t_s


class FdiPipeline:
    """The three stages plus the baseline, chained in one process."""

    def __init__(self, airframe: Airframe, cfg: FdiConfig, batch_size: int = 1, threshold_n_m=None):
        self.af, self.cfg, self.B = airframe, cfg, int(batch_size)
        self.wind = WindStage(airframe, cfg, batch_size)
        self.dob = DobStage(airframe, cfg, batch_size)
        self.isolator = IsolatorStage(airframe, cfg, batch_size, threshold_n_m)
        self.baseline = StandardDobDetector(cfg, batch_size, threshold_n_m)
        self._lost_thrust_n = None

    def step(self, s: FdiSample) -> dict[str, Any]:
        f_cmd = batch_array(s.f_cmd_n, "f_cmd_n", self.B, (self.af.n_motors,))
        wrench_cmd = f_cmd @ self.af.allocation.T
        # the wind stage sees the fault status of the previous sample, as the node does
        wind, d_wind = self.wind.step(s.t_s, s.f_b_m_s2, s.q_nb, s.v_n_m_s, wrench_cmd,
                                      fault_declared=self.isolator.detector.detected,
                                      lost_thrust_n=self._lost_thrust_n)
        d_total = self.dob.step(s.t_s, s.omega_b_rad_s, wrench_cmd)
        iso = self.isolator.step(s.t_s, d_total, d_wind, f_cmd, airspeed_m_s=self.wind.airspeed_m_s,
                                 thrust_deficit_n=self.wind.thrust_deficit_n if self.cfg.isolation.sign_test else None)
        if self.wind.three_d:    # (the other wind measurements do not use it)
            self._lost_thrust_n = lost_thrust(iso)
        base_r, base_new = self.baseline.step(s.t_s, d_total)
        return {"wind_n_m_s": wind, "d_wind_n_m": d_wind, "d_total_n_m": d_total, "iso": iso,
                "baseline_residual_n_m": base_r, "baseline_new": base_new}


def lost_thrust(iso: IsolatorOutput) -> np.ndarray:
    """The thrust [N] the isolator says is lost now (B,): its signed severity for a declared
    loss or gain, NaN where nothing is declared or the motor failed completely (then the
    wind stage freezes its vertical channel instead: the motor may be dropped from the
    allocation, so the command no longer includes it)."""
    return np.where(iso.detected & ((iso.fault_kind == 1) | (iso.fault_kind == 2)), iso.severity_n, np.nan)
