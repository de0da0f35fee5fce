"""The CUSUM beside the threshold test (detector.sequential: cusum)."""
import numpy as np
import pytest

from pifdi_estimators.detection import CusumDetector, ThresholdDetector
from pifdi_estimators.params import ParameterError
from pifdi_estimators.pipeline import FdiConfig
from pifdi_sim.plant.simulation import merged_params

DT = 0.002


def _run(det, level, n, thr=0.1):
    for k in range(n):
        det.step(k * DT, np.array([level * thr, 0.3 * thr]), True, threshold_n_m=np.array([thr, thr]))
    return det


def test_cusum_declares_a_persistent_residual_below_the_threshold_in_the_expected_time():
    drift, h = 0.6, 0.2
    plain = _run(ThresholdDetector(2, 0.1, 5), 0.8, 2000)
    assert not plain.detected.any()                      # 0.8 x threshold: the threshold test never fires
    cus = _run(CusumDetector(2, 0.1, 5, drift=drift, limit_s=h), 0.8, 2000)
    assert cus.detected.tolist() == [True, False]        # 0.3 x threshold (below the drift) never accumulates
    expected = h / (0.8 - drift)                         # g grows by (s - nu) per second
    assert cus.detection_time_s[0] == pytest.approx(expected, abs=2 * DT)


def test_cusum_keeps_the_threshold_tests_declaration():
    cus = _run(CusumDetector(2, 0.1, 5, drift=0.6, limit_s=10.0), 2.0, 10)
    assert cus.detected[0] and cus.detection_time_s[0] == pytest.approx(4 * DT)    # 5th sample, as without it


def test_cusum_parameters_are_validated():
    p = merged_params()
    with pytest.raises(ParameterError, match="detector.sequential"):
        FdiConfig.from_params(dict(p, **{"detector.sequential": "glr2"}))
    with pytest.raises(ParameterError, match="detector.cusum_limit_s"):
        FdiConfig.from_params(dict(p, **{"detector.cusum_limit_s": -1.0}))


def test_saturation_inhibit_blocks_only_when_the_saturation_came_first():
    """detector.inhibit_on_saturation: a motor at its limit since well before the residual rose
    (wind beyond the envelope) blocks a declaration; a residual that rose first (a fault, then the
    controller saturating) is declared as usual."""
    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.pipeline import IsolatorStage
    p = merged_params([], {"detector.inhibit_on_saturation": True, "detector.arm_time_s": 0.0})
    af = build_airframe(p)
    cfg = FdiConfig.from_params(p)
    iso = IsolatorStage(af, cfg, 2, threshold_n_m=0.05)
    hover = np.full((2, 6), af.hover_thrust_n)
    big = (-0.5 * af.mixer[:, 0])[None].repeat(2, axis=0)          # a clear loss on motor 1
    sat = hover.copy()
    sat[:, 3] = af.f_max_n                                           # motor 4 at its limit
    for k in range(100):                                             # trial 0 saturates 0.2 s first
        iso.step(DT * k, np.zeros((2, 3)), np.zeros((2, 3)), np.where([[True], [False]], sat, hover))
    for k in range(100, 140):                                        # then both see the residual,
        cmd = sat if k >= 102 else np.where([[True], [False]], sat, hover)   # trial 1 saturates after it
        out = iso.step(DT * k, big, np.zeros((2, 3)), cmd)
    assert out.detected.tolist() == [False, True]


def test_calibration_skips_only_the_samples_the_saturation_inhibit_blocks():
    """pifdi-calibrate with inhibit_on_saturation: a sample counts unless a motor has been at
    its limit for SATURATION_LEAD_S (no declaration can start there); the first 0.1 s of a
    saturation and the samples after it count. Without the inhibit, every sample counts."""
    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.pipeline import SATURATION_LEAD_S, IsolatorStage
    p = merged_params([], {"detector.inhibit_on_saturation": True, "detector.arm_time_s": 0.0})
    af = build_airframe(p)
    hover = np.full((2, 6), af.hover_thrust_n)
    sat = hover.copy()
    sat[:, 3] = af.f_max_n
    lead_n = int(round(SATURATION_LEAD_S / DT))
    for inhibit in (True, False):
        cfg = FdiConfig.from_params(dict(p, **{"detector.inhibit_on_saturation": inhibit}))
        iso = IsolatorStage(af, cfg, 2, threshold_n_m=1e9)
        counted = []
        for k in range(200):                    # trial 0 saturated from sample 20 to 119, trial 1 never
            cmd = np.where([[20 <= k < 120], [False]], sat, hover)
            iso.step(DT * k, np.zeros((2, 3)), np.zeros((2, 3)), cmd)
            counted.append(iso.counts_for_calibration(DT * k))
        c = np.array(counted)
        assert c[:, 1].all()
        if inhibit:
            skipped = np.nonzero(~c[:, 0])[0]
            assert skipped.tolist() == list(range(20 + lead_n, 120))
        else:
            assert c[:, 0].all()


def test_saturation_hold_bridges_chattering_and_covers_the_recovery():
    """detector.saturation_hold_s: a motor touching its limit every other sample is one
    saturation (without the hold each gap restarts it, so it never blocks), and the inhibit
    lasts saturation_hold_s after the last touch."""
    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.pipeline import SATURATION_LEAD_S, IsolatorStage
    p = merged_params([], {"detector.inhibit_on_saturation": True, "detector.arm_time_s": 0.0})
    af = build_airframe(p)
    hover = np.full((1, 6), af.hover_thrust_n)
    sat = hover.copy()
    sat[:, 3] = af.f_max_n
    lead_n, hold_n = int(round(SATURATION_LEAD_S / DT)), 50
    res = {}
    for hold in (0.0, hold_n * DT):
        cfg = FdiConfig.from_params(dict(p, **{"detector.saturation_hold_s": hold}))
        iso = IsolatorStage(af, cfg, 1, threshold_n_m=1e9)
        counted = []
        for k in range(300):                    # chattering from sample 20 to 119 (even samples at the limit)
            cmd = sat if (20 <= k < 120 and k % 2 == 0) else hover
            iso.step(DT * k, np.zeros((1, 3)), np.zeros((1, 3)), cmd)
            counted.append(bool(iso.counts_for_calibration(DT * k)[0]))
        res[hold] = np.nonzero(~np.array(counted))[0].tolist()
    assert res[0.0] == []                                        # every gap restarts the saturation
    assert res[hold_n * DT] == list(range(20 + lead_n, 118 + hold_n + 1))   # last touch at 118, then the hold
    with pytest.raises(ParameterError, match="detector.saturation_hold_s"):
        FdiConfig.from_params(dict(p, **{"detector.saturation_hold_s": -0.1}))
