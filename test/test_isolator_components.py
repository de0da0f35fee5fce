"""The isolator's components (pifdi_estimators.isolator), one at a time, and FaultKind."""
import numpy as np
import pytest

from detector_helpers import DT, make_cfg as _cfg
from pifdi_estimators.detection import CusumDetector, ThresholdDetector, make_detector
from pifdi_estimators.fault_kind import FaultKind
from pifdi_estimators.isolation import MixerIsolation
from pifdi_estimators.isolator.complete_failure import (COMPLETE_IDLE_FRACTION, CompleteFailureHold,
                                                        CompleteFailureTest, LeadCompensatedTest)
from pifdi_estimators.isolator.residual import (ExponentialSmoother, NominalWindMoment, OnlineWindMoment,
                                                Unsmoothed, make_smoother, make_wind_moment)
from pifdi_estimators.isolator.saturation import SATURATION_LEAD_S, CompleteSignatureExemption, SaturationGuard
from pifdi_estimators.isolator.severity import SettledSeverity, loss_size_of
from pifdi_estimators.isolator.sign_test import GAIN_EVIDENCE, SignTest, corrected_deficit
from pifdi_estimators.isolator.threshold import FixedThreshold, ScheduledThreshold, make_threshold
from pifdi_estimators.pipeline import IsolatorOutput, IsolatorStage, lost_thrust






# ---------------------------------------------------------------- FaultKind
def test_fault_kind_has_the_values_of_the_fault_status_constants():
    from pifdi_msgs.msg import FaultStatus
    assert FaultKind.NONE == FaultStatus.KIND_NONE == 0
    assert FaultKind.LOSS == FaultStatus.KIND_LOSS == 1
    assert FaultKind.GAIN == FaultStatus.KIND_GAIN == 2
    assert FaultKind.COMPLETE == FaultStatus.KIND_COMPLETE_FAILURE == 3
    assert np.where([True, False], FaultKind.GAIN, FaultKind.LOSS).dtype == np.int64


def test_lost_thrust_is_the_signed_severity_of_a_loss_or_gain_only():
    kinds = np.array([FaultKind.NONE, FaultKind.LOSS, FaultKind.GAIN, FaultKind.COMPLETE, FaultKind.LOSS])
    detected = np.array([False, True, True, True, False])
    z = np.zeros(5)
    sev_n = np.array([9.0, 1.0, -0.5, 3.0, 2.0])
    out = IsolatorOutput(0.0, np.zeros((5, 3)), z, np.zeros((5, 6)), z.astype(int), sev_n, z, True,
                         detected, detected, z, fault_kind=kinds)
    lost = lost_thrust(out)
    assert lost[1] == 1.0 and lost[2] == -0.5
    assert np.isnan(lost[[0, 3, 4]]).all()


# ---------------------------------------------------------------- features that are off are absent
def test_off_features_are_absent_and_on_features_present(af):
    off = IsolatorStage(af, _cfg(), 2)
    assert off.saturation is None and off.sign_test is None and off.lead is None
    assert isinstance(off.moment, NominalWindMoment) and off.rls is None
    assert type(off.threshold) is FixedThreshold and type(off.detector) is ThresholdDetector
    assert isinstance(off.smoother, ExponentialSmoother)
    assert off.counts_for_calibration(0.0).all() and np.isinf(off.sat_start_s).all()
    assert not off.gain.any() and not off.early_complete.any() and not off.deficit_sev.any()
    on = IsolatorStage(af, _cfg(**{"detector.inhibit_on_saturation": True, "detector.saturation_exempt_complete": True,
                                   "isolation.sign_test": True, "isolation.complete_failure_lead": True,
                                   "calibration.online": True, "detector.sequential": "cusum",
                                   "detector.threshold_mode": "airspeed_schedule",
                                   "isolation.smoothing_s": 0.0}), 2)
    assert isinstance(on.saturation, SaturationGuard) and isinstance(on.saturation.exemption,
                                                                     CompleteSignatureExemption)
    assert isinstance(on.sign_test, SignTest) and isinstance(on.lead, LeadCompensatedTest)
    assert isinstance(on.moment, OnlineWindMoment) and on.rls is on.moment.rls
    assert type(on.threshold) is ScheduledThreshold and type(on.detector) is CusumDetector
    assert isinstance(on.smoother, Unsmoothed)
    guard_only = IsolatorStage(af, _cfg(**{"detector.inhibit_on_saturation": True}), 2)
    assert guard_only.saturation.exemption is None


def test_make_detector_builds_what_the_section_asks_for():
    d = make_detector(_cfg(**{"detector.debounce_samples": 3}).detector, 2, 0.1)
    assert type(d) is ThresholdDetector and d.debounce_samples == 3
    c = make_detector(_cfg(**{"detector.sequential": "cusum", "detector.cusum_drift": 0.7}).detector, 2, 0.1)
    assert type(c) is CusumDetector and c.drift == 0.7


# ---------------------------------------------------------------- residual
def test_online_wind_moment_starts_at_the_nominal_law_and_learns_only_while_quiet(af):
    cal = _cfg(**{"calibration.online": True}).calibration
    m = make_wind_moment(cal, af.c_moment_n_s, 2)
    d_wind = np.array([[0.3, -0.2, 0.05], [0.1, 0.1, -0.1]])
    np.testing.assert_allclose(m.correct(d_wind), d_wind, rtol=1e-15)      # C_rls = C_nominal at first
    thr = np.array([0.2, 0.2])
    m.learn(d_wind * 1.5, np.array([False, True]), np.array([0.05, 0.05]), thr, True)
    assert m.learning.tolist() == [True, False]                            # detected: frozen
    assert not np.array_equal(m.rls.C[0], m.rls.c_nominal[0]) and np.array_equal(m.rls.C[1], m.rls.c_nominal[1])
    m.learn(d_wind, np.array([False, False]), np.array([0.15, 0.05]), thr, True)
    assert m.learning.tolist() == [False, True]                            # above freeze_fraction x thr
    nominal = make_wind_moment(_cfg().calibration, af.c_moment_n_s, 2)
    assert nominal.correct(d_wind) is d_wind and nominal.warmup_s == 0.0
    assert nominal.c_yaw_n_s().tolist() == [af.c_moment_n_s[2]] * 2


def test_smoother_is_the_first_order_low_pass_and_none_without_a_time_constant():
    s = make_smoother(_cfg(**{"isolation.smoothing_s": 0.01}).isolation)
    d0, d1 = np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 2.0, 0.0]])
    assert np.array_equal(s.step(DT, d0), d0) and s.r is not d0
    a = np.exp(-DT / 0.01)
    np.testing.assert_array_equal(s.step(DT, d1), a * d0 + (1 - a) * d1)
    assert np.array_equal(s.r_prev, d0)
    u = make_smoother(_cfg(**{"isolation.smoothing_s": 0.0}).isolation)
    u.step(DT, d0)
    assert np.array_equal(u.step(DT, d1), d1) and np.array_equal(u.r_prev, d0)


# ---------------------------------------------------------------- threshold
def test_scheduled_threshold_interpolates_and_holds_the_end_values():
    det = _cfg(**{"detector.threshold_mode": "airspeed_schedule", "detector.schedule_airspeed_m_s": [0.0, 10.0, 20.0],
                  "detector.schedule_threshold_n_m": [0.1, 0.2, 0.4]}).detector
    thr = make_threshold(det, 0.3, 4)
    assert type(thr) is ScheduledThreshold
    np.testing.assert_allclose(thr.at(np.array([5.0, 15.0, -1.0, 30.0])), [0.15, 0.3, 0.1, 0.4])
    assert thr.at(None).tolist() == [0.3] * 4                  # no airspeed: the fixed threshold


def test_fixed_threshold_broadcasts_and_follows_a_new_value():
    thr = make_threshold(_cfg().detector, 0.25, 3)
    assert type(thr) is FixedThreshold and thr.at(np.array([1.0, 2.0, 3.0])).tolist() == [0.25] * 3
    thr.threshold_n_m = np.array([0.1, 0.2, 0.3])
    assert thr.at().tolist() == [0.1, 0.2, 0.3]


# ---------------------------------------------------------------- saturation guard
def _guard(af, hold_s=0.0, exemption=None, B=2):
    det = _cfg(**{"detector.inhibit_on_saturation": True, "detector.saturation_hold_s": hold_s}).detector
    return SaturationGuard(det, af.f_min_n, af.f_max_n, B, exemption)


def test_saturation_guard_blocks_a_residual_that_rose_after_the_saturation_not_one_that_rose_before(af):
    g = _guard(af)
    hover = np.full((2, 6), af.hover_thrust_n)
    sat = hover.copy()
    sat[:, 3] = af.f_max_n
    thr = np.array([0.1, 0.1])
    z = np.zeros((2, 3))
    blocked = counts = None
    for k in range(200):
        t = DT * k
        # vehicle 0: saturated from 0 s, residual up at 0.2 s; vehicle 1: residual up at 0 s, saturated at 0.2 s
        cmd = np.stack([sat[0], sat[1] if k >= 100 else hover[1]])
        stat = np.array([0.5 if k >= 100 else 0.0, 0.5])
        blocked = g.blocked(t, cmd, stat, thr, z, np.zeros((2, 6)), np.zeros(2, dtype=int), None)
        if k == 120:
            counts = g.counts_for_calibration(t)
    assert blocked.tolist() == [True, False]
    assert SATURATION_LEAD_S < 0.2
    # for a calibration, a saturation older than SATURATION_LEAD_S does not count (vehicle 0 at
    # 0.24 s), a younger one does (vehicle 1, 0.04 s)
    assert counts.tolist() == [False, True]
    assert g.counts_for_calibration(DT * 199).tolist() == [False, False]


def test_saturation_hold_bridges_a_gap_in_the_saturation(af):
    held, plain = _guard(af, hold_s=0.05, B=1), _guard(af, hold_s=0.0, B=1)
    sat = np.full((1, 6), af.hover_thrust_n)
    sat[0, 0] = af.f_min_n
    hover = np.full((1, 6), af.hover_thrust_n)
    args = (np.zeros(1), np.array([1.0]), np.zeros((1, 3)), np.zeros((1, 6)), np.zeros(1, dtype=int), None)
    for k in range(149):                          # at the limit on even samples only, the last one too
        cmd = sat if k % 2 == 0 else hover
        held.blocked(DT * k, cmd, *args)
        plain.blocked(DT * k, cmd, *args)
    assert held.sat_start_s[0] == 0.0             # one saturation since the first sample
    assert plain.sat_start_s[0] == DT * 148       # restarted at every touch


def test_complete_signature_exemption_lets_one_motors_complete_failure_through(af):
    iso = MixerIsolation(af.mixer)
    ex = CompleteSignatureExemption(loss_size_of(iso), 2.0, 3)
    f = np.full((3, 6), af.hover_thrust_n)
    r = np.stack([-af.mixer[:, 0] * af.hover_thrust_n,          # all of motor 1's thrust: exempt
                  -af.mixer[:, 0] * 0.4 * af.hover_thrust_n,    # 40 %: no signature
                  -af.mixer[:, 0] * af.hover_thrust_n])         # not blocked: nothing to exempt
    scores = iso.scores(r)
    best = np.argmax(scores, axis=1)
    blocked = np.array([True, True, False])
    assert ex.release(blocked, r, scores, best, f).tolist() == [False, True, False]
    assert ex.exempt.tolist() == [True, False, False]
    assert ex.release(np.zeros(3, dtype=bool), r, scores, best, f).tolist() == [False] * 3
    assert not ex.exempt.any()
    small = CompleteSignatureExemption(loss_size_of(iso), 10.0, 3)     # above the motor's thrust
    assert small.release(blocked, r, scores, best, f).tolist() == [True, True, False]


# ---------------------------------------------------------------- severity
def test_settled_severity_is_the_mean_residual_and_thrust_of_the_same_window(af):
    iso_cfg = _cfg(**{"isolation.severity_window_s": 10 * DT, "isolation.severity_delay_s": 0.05}).isolation
    sev = SettledSeverity(iso_cfg, MixerIsolation(af.mixer), 2, 6)
    assert sev.settled(0.049, np.array([True, True]), np.array([0.0, np.nan])).tolist() == [False, False]
    settled = sev.settled(0.05, np.array([True, False]), np.array([0.0, 0.0]))
    assert settled.tolist() == [True, False]
    rng = np.random.default_rng(1)
    d = rng.normal(0.0, 1.0, (5, 2, 3))
    f = rng.uniform(1.0, 5.0, (5, 2, 6))
    r_smooth = np.ones((2, 3))
    for k in range(5):
        r, fm, w = sev.update(DT, settled, d[k], r_smooth, f[k])
    np.testing.assert_allclose(sev.r_sev[0], d[:, 0].mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(sev.f_sev[0], f[:, 0].mean(axis=0), rtol=1e-12)
    assert w[0, 0] == pytest.approx(1 / 5) and sev.n_sev.tolist() == [5, 0]
    assert np.array_equal(r[1], r_smooth[1]) and np.array_equal(fm[1], f[4, 1])   # not settled: as they come
    assert not sev.r_sev[1].any()
    for k in range(20):                                   # past the window: n stays at window / dt
        sev.update(DT, settled, d[0], r_smooth, f[0])
    assert sev.n_sev[0] == pytest.approx(10)
    r, fm = sev.clear(r_smooth, f[0])
    assert r is r_smooth and not sev.n_sev.any() and not sev.r_sev.any()


def test_settled_severity_refines_the_isolation_on_the_mean_residual(af):
    sev = SettledSeverity(_cfg().isolation, MixerIsolation(af.mixer), 1, 6)
    sev.r_sev = (-0.8 * af.mixer[:, 4])[None]
    scores, motor = sev.refine()
    assert motor.tolist() == [4] and scores[0, 4] == pytest.approx(1.0)


# ---------------------------------------------------------------- sign test
def test_sign_test_decides_a_mirror_pair_by_the_deficit(af):
    iso = MixerIsolation(af.mixer)
    st = SignTest(af.mixer, af.c_drag_n_s_m, 2, signed_size=False)
    r = np.stack([-af.mixer[:, 0], -af.mixer[:, 0]])         # loss on 1 or, the same moment, gain on 2
    scores = iso.scores(r)
    refined = np.argmax(scores, axis=1)
    c_z = np.full(2, af.c_moment_n_s[2])
    settled = np.array([True, True])
    motor = st.decide(settled, np.ones((2, 1)), scores, refined, np.array([1.0, -1.0]), np.zeros(2, dtype=bool),
                      r, c_z)
    assert motor.tolist() == [0, 1] and st.gain.tolist() == [False, True]
    sev_n, frac = st.sign(np.array([1.0, 1.0]), np.array([0.3, 0.3]))
    assert sev_n.tolist() == [1.0, -1.0] and frac.tolist() == [0.3, -0.3]
    st.clear()
    assert not st.gain.any() and not st.deficit_sev.any()


def test_at_the_declaration_a_mirror_pair_is_a_gain_only_on_clear_deficit_evidence(af):
    """Loss on motor 1 or gain on its mirror motor 2 (the same moment): the declared motor is
    the loss hypothesis unless the mean deficit of the samples that triggered the detection
    (above the threshold while enabled) is below -GAIN_EVIDENCE times the loss size dF."""
    iso = MixerIsolation(af.mixer)
    d_f = 1.0                                                   # [N]
    r = np.repeat(-af.mixer[:, 0][None] * d_f, 4, axis=0)
    scores = iso.scores(r)
    best = np.argmax(scores, axis=1)
    assert best.tolist() == [0, 0, 0, 0]
    st = SignTest(af.mixer, af.c_drag_n_s_m, 4, signed_size=False)
    # rows: a clear gain (-1 N), a weak one (-0.3 N: below the evidence), a loss (+1 N), and a
    # clear gain whose first samples were on the ground (not enabled: -8 N, not counted)
    enabled = np.array([True, True, True, False])
    st.track(enabled, np.array([-1.0, -0.3, 1.0, -8.0]))
    st.track(np.ones(4, dtype=bool), np.array([-1.0, -0.3, 1.0, 1.0]))
    new = np.ones(4, dtype=bool)
    motor = st.declare(new, new, scores, best, r)
    assert motor.tolist() == [1, 0, 0, 0]
    assert st.declared_gain.tolist() == [True, False, False, False]
    st.clear()                                                  # nothing settled: the declared gain holds
    assert st.gain.tolist() == [True, False, False, False]
    sev_n, _ = st.sign(np.ones(4), np.full(4, 0.3))
    assert sev_n.tolist() == [-1.0, 1.0, 1.0, 1.0]
    st.declare(np.zeros(4, dtype=bool), np.zeros(4, dtype=bool), scores, best, r)   # the fault cleared
    assert not st.declared_gain.any()
    assert GAIN_EVIDENCE == 0.5


def test_corrected_deficit_takes_the_vertical_wind_error_out_through_yaw(af):
    e = -3.0                                                   # vertical wind error [m/s]
    c_z = af.c_moment_n_s[2]
    r = (-1.0 * af.mixer[:, 0] + np.array([0.0, 0.0, c_z * e]))[None]
    raw = np.array([1.0 + af.c_drag_n_s_m * e])
    d_c = corrected_deficit(raw, r, af.mixer, np.array([0]), np.array([c_z]), af.c_drag_n_s_m)
    assert d_c[0] == pytest.approx(1.0, abs=1e-12)
    no_yaw = corrected_deficit(raw, r, af.mixer, np.array([0]), np.array([0.0]), af.c_drag_n_s_m)
    assert no_yaw[0] == raw[0]


# ---------------------------------------------------------------- complete failure
def test_complete_failure_test_needs_the_fraction_and_the_minimum_loss():
    test = CompleteFailureTest(_cfg(**{"isolation.complete_failure_fraction": 0.8,
                                       "isolation.complete_failure_min_loss_n": 2.0}).isolation)
    assert test(np.array([3.0, 3.0, 1.5, np.nan]), np.array([0.85, 0.7, 0.95, np.nan])).tolist() == \
        [True, False, False, False]


def test_lead_test_declares_a_step_loss_sooner_than_the_fraction_test(af):
    """A complete failure of motor 3 seen through the DOB lag and the smoothing: the fraction
    of eq. 7 on r_smooth reaches 0.9 tens of ms after the step; the lead-compensated test
    declares it within a few samples plus its debounce."""
    cfg = _cfg()
    iso = MixerIsolation(af.mixer)
    size = loss_size_of(iso)
    test = CompleteFailureTest(cfg.isolation)
    lead = LeadCompensatedTest(cfg.isolation, cfg.dob.tau_s, cfg.detector.debounce_samples, 1, iso, size, test)
    smoother = make_smoother(cfg.isolation)
    f = np.full((1, 6), af.hover_thrust_n)
    target = -af.mixer[:, 2] * af.hover_thrust_n
    a_dob = np.exp(-DT / cfg.dob.tau_s)
    d = np.zeros(3)
    latched = np.zeros(1, dtype=int)
    lead_k = frac_k = None
    for k in range(200):
        d = a_dob * d + (1 - a_dob) * target                   # the DOB's first-order lag
        r = smoother.step(DT, d[None])
        latched = lead.step(DT, np.array([True]), r, smoother.r_prev, f, latched)
        if lead_k is None and lead.early_complete[0]:
            lead_k = k
        if frac_k is None and test(*size(r, np.array([2]), f))[0]:
            frac_k = k
    assert lead_k is not None and frac_k is not None
    assert lead_k < frac_k and lead_k * DT < 0.03 and frac_k * DT > 0.04, (lead_k, frac_k)
    assert latched.tolist() == [2]
    kinds = lead.override(np.array([FaultKind.LOSS]))
    assert kinds.tolist() == [FaultKind.COMPLETE]


def test_lead_test_does_not_declare_a_partial_loss(af):
    cfg = _cfg()
    iso = MixerIsolation(af.mixer)
    lead = LeadCompensatedTest(cfg.isolation, cfg.dob.tau_s, 5, 1, iso, loss_size_of(iso),
                               CompleteFailureTest(cfg.isolation))
    smoother = make_smoother(cfg.isolation)
    f = np.full((1, 6), af.hover_thrust_n)
    a_dob = np.exp(-DT / cfg.dob.tau_s)
    d = np.zeros(3)
    for _ in range(200):
        d = a_dob * d + (1 - a_dob) * (-af.mixer[:, 2] * 0.4 * af.hover_thrust_n)
        lead.step(DT, np.array([True]), smoother.step(DT, d[None]), smoother.r_prev, f, np.zeros(1, dtype=int))
    assert not lead.early_complete.any()


def test_complete_failure_is_held_once_the_motor_is_dropped(af):
    hold = CompleteFailureHold(af.hover_thrust_n, 1)
    motor = np.array([1])
    f = np.full((1, 6), af.hover_thrust_n)
    f[0, 1] = 4.0
    kind = np.array([FaultKind.COMPLETE])
    hold.step(kind, motor, f, True)                            # reported complete at 4 N
    f[0, 1] = 0.5 * COMPLETE_IDLE_FRACTION * af.hover_thrust_n  # then the motor is dropped
    hold.step(np.array([FaultKind.LOSS]), motor, f, True)
    assert hold.complete.tolist() == [True]
    k, sev_n, frac, m = hold.apply(np.array([FaultKind.NONE]), np.array([0.01]), np.array([0.2]), np.array([0]),
                                   np.array([1]))
    assert k.tolist() == [FaultKind.COMPLETE] and sev_n.tolist() == [4.0] and frac.tolist() == [1.0]
    assert m.tolist() == [1]


def test_a_loss_is_not_held_when_its_motor_goes_idle(af):
    hold = CompleteFailureHold(af.hover_thrust_n, 1)
    f = np.zeros((1, 6))
    hold.step(np.array([FaultKind.LOSS]), np.array([0]), f, True)
    hold.step(np.array([FaultKind.LOSS]), np.array([0]), f, True)
    assert not hold.complete.any()
    k, *_ = hold.apply(np.array([FaultKind.LOSS]), np.zeros(1), np.zeros(1), np.zeros(1, dtype=int),
                       np.zeros(1, dtype=int))
    assert k.tolist() == [FaultKind.LOSS]
