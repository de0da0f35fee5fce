"""Estimator features for real flight logs: the trim, the airborne gate, the rate check and
the severity fraction at an idle motor (pifdi_estimators.isolator, FdiConfig._check)."""
from pathlib import Path

import numpy as np
import pytest

from detector_helpers import make_cfg as _cfg, make_params as _params
from pifdi_estimators.isolation import MixerIsolation
from pifdi_estimators.isolator.airborne import AirborneGate
from pifdi_estimators.isolator.complete_failure import COMPLETE_IDLE_FRACTION
from pifdi_estimators.isolator.residual import ConstantTrim, NoTrim
from pifdi_estimators.isolator.severity import loss_size_of
from pifdi_estimators.params import ParameterError, config_dir, default_param_files, load_params
from pifdi_estimators.pipeline import FaultKind, FdiConfig, FdiPipeline, FdiSample, IsolatorStage

DT = 0.002                                  # the default fdi.rate_hz, 500 Hz
TRIM = np.array([0.25, -0.15, 0.05])        # [N m], norm 0.30 > the default threshold 0.2327





def _loss_moment(af, motor: int, size_n_m: float) -> np.ndarray:
    """A residual (3,) [N m] of norm size_n_m along -m_motor: a loss on that motor."""
    m = af.mixer[:, motor]
    return -m / np.linalg.norm(m) * size_n_m


# ---------------------------------------------------------------- trim
def _hover_with_moment(af, cfg, moment_n_m, n: int = 1000):
    """FdiPipeline on a vehicle held still at hover while the motors command -moment: the
    DOB reads a constant external moment ``moment_n_m`` (3,) FRD. Returns the last output."""
    pipe = FdiPipeline(af, cfg)
    tau_cmd = -np.asarray(moment_n_m, dtype=float)
    f_cmd = np.full(af.n_motors, af.hover_thrust_n) + np.linalg.pinv(af.allocation[1:]) @ tau_cmd
    q = np.array([[1.0, 0.0, 0.0, 0.0]])
    declared = False
    for k in range(n):
        out = pipe.step(FdiSample(k * DT, np.zeros((1, 3)), np.array([[0.0, 0.0, -af.gravity_m_s2]]), q,
                                  np.zeros((1, 3)), f_cmd[None]))
        declared |= bool(out["iso"].detected[0])
    return out, declared


def test_trim_is_absent_when_zero_and_a_component_otherwise(af):
    assert isinstance(IsolatorStage(af, _cfg()).trim, NoTrim)
    stage = IsolatorStage(af, _cfg(**{"trim.moment_n_m": TRIM.tolist()}))
    assert isinstance(stage.trim, ConstantTrim)
    np.testing.assert_array_equal(stage.trim.moment_n_m, TRIM)


def test_a_constant_moment_equal_to_the_trim_leaves_no_residual(af):
    untrimmed, declared = _hover_with_moment(af, _cfg(), TRIM)
    np.testing.assert_allclose(untrimmed["d_total_n_m"][0], TRIM, atol=1e-9)
    assert declared                                        # without the trim it is a fault
    trimmed, declared = _hover_with_moment(af, _cfg(**{"trim.moment_n_m": TRIM.tolist()}), TRIM)
    np.testing.assert_allclose(trimmed["iso"].d_fault_n_m[0], 0.0, atol=1e-9)
    assert trimmed["iso"].residual_norm_n_m[0] < 1e-9
    assert not declared


def test_a_trim_of_the_wrong_sign_doubles_the_residual(af):
    out, declared = _hover_with_moment(af, _cfg(**{"trim.moment_n_m": (-TRIM).tolist()}), TRIM)
    np.testing.assert_allclose(out["iso"].d_fault_n_m[0], 2 * TRIM, atol=1e-9)
    assert declared


# ---------------------------------------------------------------- airborne gate
GATE = {"airborne.min_thrust_fraction": 0.5, "airborne.settle_s": 1.0}


def _fly(stage, af, phases, residual_n_m):
    """Step ``stage`` through ``phases`` [(duration s, thrust per motor as a fraction of
    hover, residual on?)] with d_total = residual (3,) where on. Returns t, airborne,
    detected, the detector's debounce count (arrays over samples) and the last output."""
    rows, t = [], 0.0
    for duration, thrust, on in phases:
        f_cmd = np.full((1, af.n_motors), thrust * af.hover_thrust_n)
        d = (residual_n_m if on else np.zeros(3))[None]
        for _ in range(int(round(duration / DT))):
            out = stage.step(t, d, np.zeros((1, 3)), f_cmd)
            rows.append((t, stage.airborne[0], out.detected[0], stage.detector.count[0]))
            t = round(t + DT, 9)
    ts, air, det, count = (np.array(c) for c in zip(*rows))
    return ts, air, det, count, out


def test_airborne_gate_is_absent_by_default(af):
    stage = IsolatorStage(af, _cfg())
    assert stage.airborne_gate is None
    out = stage.step(0.0, np.zeros((1, 3)), np.zeros((1, 3)))        # no motor commands needed
    assert out.airborne is None and stage.airborne.tolist() == [True]
    assert isinstance(IsolatorStage(af, _cfg(**GATE)).airborne_gate, AirborneGate)


@pytest.mark.parametrize("sequential", ["none", "cusum"])
def test_no_declaration_on_the_ground_nor_before_settle_s_after_take_off(af, sequential):
    stage = IsolatorStage(af, _cfg(**GATE, **{"detector.sequential": sequential}))
    big = _loss_moment(af, 0, 1.0)                   # 4x the threshold, the whole time
    t, air, det, count, out = _fly(stage, af, [(2.0, 0.2, True), (3.0, 1.0, True)], big)
    assert not air[t < 3.0 - 1e-9].any() and air[t >= 3.0 - 1e-9].all()
    assert not det[t < 3.0 - 1e-9].any()
    assert not count[t < 3.0 - 1e-9].any()           # nothing accumulated while on the ground
    assert out.detected[0] and out.airborne[0]
    n = stage.cfg.detector.debounce_samples
    assert stage.detector.detection_time_s[0] <= 3.0 + (n - 1) * DT + 1e-9
    assert out.motor_idx[0] == 0


def test_a_landing_resets_the_gate(af):
    stage = IsolatorStage(af, _cfg(**GATE))
    big = _loss_moment(af, 0, 1.0)
    # fly (airborne from 1 s), land at 3 s with the residual on, take off again at 4 s
    t, air, det, count, out = _fly(stage, af, [(3.0, 1.0, False), (1.0, 0.1, True), (2.0, 1.0, True)], big)
    assert air[(t >= 1.0 - 1e-9) & (t < 3.0 - 1e-9)].all()
    assert not air[(t >= 3.0 - 1e-9) & (t < 5.0 - 1e-9)].any()
    assert not det[t < 5.0 - 1e-9].any()
    n = stage.cfg.detector.debounce_samples
    assert stage.detector.detection_time_s[0] == pytest.approx(5.0 + (n - 1) * DT, abs=1e-9)


def test_the_gate_needs_the_motor_commands(af):
    stage = IsolatorStage(af, _cfg(**GATE))
    with pytest.raises(ValueError, match=r"airborne\.min_thrust_fraction .*needs the motor commands"):
        stage.step(0.0, np.zeros((1, 3)), np.zeros((1, 3)))


def test_the_online_moment_calibration_learns_only_airborne(af):
    on = {"calibration.online": True, "airframe.c_moment_n_s": [0.05, 0.05, 0.01]}
    gated = IsolatorStage(af, _cfg(**GATE, **on))
    free = IsolatorStage(af, _cfg(**on))
    for t, thrust in ((0.0, 0.1), (0.002, 0.1), (0.004, 1.0)):
        f_cmd = np.full((1, af.n_motors), thrust * af.hover_thrust_n)
        gated.step(t, np.zeros((1, 3)), np.full((1, 3), 0.01), f_cmd)
        free.step(t, np.zeros((1, 3)), np.full((1, 3), 0.01), f_cmd)
        assert free.calibration_learning.tolist() == [True]
        assert gated.calibration_learning.tolist() == [False]          # not yet settle_s airborne
    P0 = gated.rls.P.copy()
    gated.step(1.01, np.zeros((1, 3)), np.full((1, 3), 0.01), np.full((1, af.n_motors), af.hover_thrust_n))
    assert gated.calibration_learning.tolist() == [True] and not np.array_equal(gated.rls.P, P0)


# ---------------------------------------------------------------- rate check
def test_a_dob_faster_than_one_sample_is_refused():
    with pytest.raises(ParameterError) as e:
        FdiConfig.from_params({"fdi.rate_hz": 25.0, "dob.tau_s": 0.02})
    assert str(e.value) == ("parameter 'dob.tau_s': 0.02 s is shorter than one sample at fdi.rate_hz 25 Hz "
                            "(0.040 s): the observer cannot follow it; set dob.tau_s >= 0.04")
    FdiConfig.from_params({"fdi.rate_hz": 25.0, "dob.tau_s": 0.04})                  # one sample: accepted
    with pytest.raises(ParameterError, match=r"set dob\.tau_s >= 0\.103$"):          # rounded up, not down
        FdiConfig.from_params({"fdi.rate_hz": 9.8, "dob.tau_s": 0.1})


def test_a_wind_bandwidth_above_nyquist_is_refused():
    for name in ("wind_ekf.bandwidth_rad_s", "wind_ekf.vertical_bandwidth_rad_s"):
        with pytest.raises(ParameterError, match=rf"'{name}': 80 rad/s is above the Nyquist rate at fdi.rate_hz "
                                                 r"25 Hz \(pi \* rate = 78\.5 rad/s\).*<= 78\.5$"):
            FdiConfig.from_params({"fdi.rate_hz": 25.0, "dob.tau_s": 0.08, name: 80.0})


def test_the_import_like_setting_and_the_shipped_presets_are_accepted():
    cfg = FdiConfig.from_params(_params(**{"fdi.rate_hz": 25.0, "dob.tau_s": 0.08}))
    assert cfg.fdi.rate_hz == 25.0 and cfg.wind_ekf.bandwidth_rad_s == 50.0
    presets = sorted((Path(config_dir()) / "presets").glob("*.yaml"))
    assert len(presets) >= 3
    for preset in presets:
        FdiConfig.from_params(load_params([*default_param_files(), str(preset)]))


# ---------------------------------------------------------------- severity at an idle motor
@pytest.mark.parametrize("f_idle_n", [0.0, 1e-6])
@pytest.mark.parametrize("min_loss_n", [0.0, 2.0])
def test_severity_fraction_at_an_idle_motor_is_finite_and_bounded(af, f_idle_n, min_loss_n):
    """The declared motor commanded to ~0 (a logged output that is not the mixer's): the
    fraction is taken against the floor (COMPLETE_IDLE_FRACTION of hover), never NaN or 1e6."""
    stage = IsolatorStage(af, _cfg(**{"isolation.complete_failure_min_loss_n": min_loss_n}))
    floor_n = COMPLETE_IDLE_FRACTION * af.hover_thrust_n
    f_cmd = np.full((1, af.n_motors), af.hover_thrust_n)
    f_cmd[0, 0] = f_idle_n
    d = _loss_moment(af, 0, 0.5)[None]
    fracs, sevs, kinds = [], [], []
    for k in range(1500):
        out = stage.step(k * DT, d, np.zeros((1, 3)), f_cmd)
        if out.detected[0]:
            fracs.append(out.severity_fraction[0])
            sevs.append(out.severity_n[0])
            kinds.append(out.fault_kind[0])
    fracs, sevs = np.array(fracs), np.array(sevs)
    assert len(fracs) > 200 and out.motor_idx[0] == 0
    assert np.isfinite(fracs).all()
    assert (np.abs(fracs) <= np.maximum(1.0, np.abs(sevs) / floor_n) * (1 + 1e-12)).all()
    if min_loss_n > 0:          # a loss (too small to be complete): reported against the floor
        assert set(kinds) == {FaultKind.LOSS}
        np.testing.assert_allclose(fracs, sevs / floor_n, rtol=1e-12)
    else:                       # "all of" an idle motor's thrust: complete, then held at 1
        assert kinds[-1] == FaultKind.COMPLETE and fracs[-1] == 1.0


def test_severity_fraction_above_the_floor_is_unchanged(af):
    stage = IsolatorStage(af, _cfg())
    f_cmd = np.full((1, af.n_motors), af.hover_thrust_n)
    f_cmd[0, 0] = 0.5 * af.hover_thrust_n
    d = _loss_moment(af, 0, 0.3)[None]
    for k in range(1000):
        out = stage.step(k * DT, d, np.zeros((1, 3)), f_cmd)
    assert out.detected[0] and out.fault_kind[0] == FaultKind.LOSS
    sev_n, frac = MixerIsolation(af.mixer).severity(stage.r_sev, out.motor_idx, stage.f_sev)
    assert out.severity_fraction[0] == frac[0] and out.severity_n[0] == sev_n[0]


def test_loss_size_floor_is_absent_at_zero(af):
    iso = MixerIsolation(af.mixer)
    assert loss_size_of(iso) == iso.severity                   # no floor: NaN at a zero thrust
    r = _loss_moment(af, 0, 0.5)[None]
    f = np.zeros((1, af.n_motors))
    assert np.isnan(loss_size_of(iso)(r, np.array([0]), f)[1]).all()
    sev_n, frac = loss_size_of(iso, 0.2)(r, np.array([0]), f)
    assert frac[0] == sev_n[0] / 0.2
    assert np.isnan(loss_size_of(iso, 0.2)(r, np.array([0]), None)[1]).all()   # no commands: no fraction


def test_replay_refuses_a_time_constant_the_bags_rate_cannot_support():
    """pifdi-replay measures the bag's IMU rate: a dob.tau_s shorter than one of its samples is
    refused whatever fdi.rate_hz says (the observer's dt comes from the stamps)."""
    from pifdi_sim.graph.replay import input_rate_problem
    stamps_25hz = np.arange(100) * 40_000_000
    bad = {"fdi.rate_hz": 500.0, "dob.tau_s": 0.02, "wind_ekf.bandwidth_rad_s": 10.0}
    msg = input_rate_problem(bad, stamps_25hz)
    assert msg and "25 Hz" in msg and "dob.tau_s" in msg and ">= 0.04" in msg
    assert input_rate_problem({**bad, "dob.tau_s": 0.08}, stamps_25hz) is None
    assert input_rate_problem(bad, np.arange(100) * 2_000_000) is None          # 500 Hz: fine
