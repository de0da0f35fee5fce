"""Issue 16 part 3: the online trim, the noise-scaled threshold and the realistic preset."""
import numpy as np
import pytest

from detector_helpers import DT, make_cfg as _cfg
from pifdi_estimators.isolator.noise_threshold import (NoiseThreshold, NormalisedThreshold, NoNoiseThreshold,
                                                       make_noise_threshold, make_normalised_threshold)
from pifdi_estimators.isolator.residual import make_statistic_filter
from pifdi_estimators.isolator.whitened import FullCovarianceTest, WhitenedTest, make_whitened_test
from pifdi_estimators.isolator.online_trim import NoOnlineTrim, OnlineTrim, make_online_trim
from pifdi_estimators.params import ParameterError, config_dir
from pifdi_estimators.pipeline import IsolatorStage

PRESET = config_dir() / "presets" / "realistic.yaml"





def _trim(tau=0.5, freeze=0.5, max_freeze=1e9, B=1):
    return OnlineTrim(_cfg(**{"online_trim.time_constant_s": tau, "online_trim.freeze_fraction": freeze,
                              "online_trim.max_freeze_s": max_freeze}).online_trim, B)


def test_off_by_default_both_components_are_absent(af):
    cfg = _cfg()
    assert isinstance(make_online_trim(cfg.online_trim, 2), NoOnlineTrim)
    assert isinstance(make_noise_threshold(cfg.noise_threshold, 2), NoNoiseThreshold)
    stage = IsolatorStage(af, cfg, 2)
    assert isinstance(stage.online_trim, NoOnlineTrim) and isinstance(stage.noise_threshold, NoNoiseThreshold)
    d = np.array([[0.1, -0.2, 0.3], [0.0, 0.0, 0.0]])
    assert stage.online_trim.remove(d) is d
    thr = np.array([0.2, 0.3])
    assert stage.noise_threshold.at(thr) is thr


def test_the_online_trim_starts_as_the_mean_of_what_it_saw():
    trim = _trim(tau=10.0)
    rs = [np.array([[0.1, 0.2, 0.0]]), np.array([[0.3, 0.0, 0.0]]), np.array([[0.2, 0.1, 0.3]])]
    for k, r in enumerate(rs):
        trim.remove(r)
        trim.learn(k * DT, DT, r, np.array([False]), np.zeros(1), np.ones(1), armed=False)
    np.testing.assert_allclose(trim.b_n_m, np.mean(rs, axis=0), atol=1e-12)


def test_the_online_trim_takes_a_constant_offset_out_and_keeps_a_step():
    trim = _trim(tau=0.5)
    offset = np.array([[0.15, -0.08, 0.02]])
    thr = np.array([0.05])
    for k in range(1500):                           # 3 s of a constant trim, armed from 1 s
        r = trim.remove(offset)
        trim.learn(k * DT, DT, offset, np.array([False]), np.array([np.linalg.norm(r)]), thr, armed=k > 500)
    np.testing.assert_allclose(trim.remove(offset), 0.0, atol=1e-9)
    step = offset + np.array([[0.1, 0.0, 0.0]])     # a fault: 0.1 N m of roll
    for k in range(1500, 1600):
        r = trim.remove(step)
        trim.learn(k * DT, DT, step, np.array([False]), np.array([np.linalg.norm(r)]), thr, armed=True)
    np.testing.assert_allclose(trim.remove(step), [[0.1, 0.0, 0.0]], atol=1e-9)   # frozen: the step stays
    assert not trim.learning[0]


def test_a_detection_freezes_the_trim_and_a_long_freeze_ends_without_one():
    b0 = np.zeros((2, 3))
    trim = _trim(tau=0.5, max_freeze=0.2, B=2)
    trim.remove(b0)
    trim.learn(0.0, DT, b0, np.zeros(2, dtype=bool), np.zeros(2), np.full(2, 0.1), armed=False)   # b = 0 learnt
    r = np.tile([[0.2, 0.0, 0.0]], (2, 1))
    for k in range(1, 200):                         # 0.4 s above the freeze level; vehicle 0 declared
        trim.learn(k * DT, DT, r, np.array([True, False]), np.full(2, 0.2), np.full(2, 0.1), armed=True)
    assert np.all(trim.b_n_m[0] == 0.0)             # detected: never learns
    assert 0.0 < trim.b_n_m[1, 0] < 0.2             # not detected: learns again after 0.2 s


def test_the_noise_threshold_is_k_times_the_rms_above_the_floor():
    cfg = _cfg(**{"noise_threshold.sigmas": 4.0, "noise_threshold.time_constant_s": 100.0}).noise_threshold
    nt = NoiseThreshold(cfg, 2)
    rng = np.random.default_rng(0)
    s = np.abs(rng.normal(0.0, [0.01, 0.05], size=(4000, 2)))
    floor = np.full(2, 0.1)
    for k in range(len(s)):
        nt.learn(DT, s[k], np.zeros(2, dtype=bool), nt.at(floor), armed=False)
    rms = np.sqrt(np.mean(s * s, axis=0))
    np.testing.assert_allclose(np.sqrt(nt.s2), rms, rtol=0.03)       # a mean square over the samples
    thr = nt.at(floor)
    assert thr[0] == 0.1                                            # the quiet vehicle keeps the floor
    assert thr[1] == pytest.approx(4.0 * rms[1], rel=0.03)          # the noisy one, 4 x its own rms


def test_the_noise_threshold_does_not_learn_a_fault():
    cfg = _cfg(**{"noise_threshold.sigmas": 5.0}).noise_threshold
    nt = NoiseThreshold(cfg, 2)
    for _ in range(500):
        nt.learn(DT, np.full(2, 0.01), np.zeros(2, dtype=bool), np.full(2, 0.1), armed=False)
    before = nt.s2.copy()
    for _ in range(500):                            # near the threshold, or declared: frozen
        nt.learn(DT, np.full(2, 0.08), np.array([True, False]), np.full(2, 0.1), armed=True)
    np.testing.assert_array_equal(nt.s2, before)


def test_the_normalised_threshold_is_off_by_default(af):
    cfg = _cfg()
    assert isinstance(make_normalised_threshold(cfg.normalised_threshold, 2), NoNoiseThreshold)
    assert isinstance(IsolatorStage(af, cfg, 2).normalised_threshold, NoNoiseThreshold)


def test_the_normalised_threshold_is_the_mean_plus_k_sd_not_k_times_the_level():
    """A statistic that sits at a level (0.05 N m, sd 0.005): k x rms puts the threshold at
    k x the level, mu + k sd just above it."""
    over = {"time_constant_s": 100.0, "sigmas": 5.0}
    nt = NoiseThreshold(_cfg(**{f"noise_threshold.{k}": v for k, v in over.items()}).noise_threshold, 1)
    nn = NormalisedThreshold(_cfg(**{f"normalised_threshold.{k}": v for k, v in over.items()}).normalised_threshold, 1)
    s = 0.05 + np.random.default_rng(1).normal(0.0, 0.005, size=(4000, 1))
    floor = np.full(1, 0.01)
    for k in range(len(s)):
        nt.learn(DT, s[k], np.zeros(1, dtype=bool), nt.at(floor), armed=False)
        nn.learn(DT, s[k], np.zeros(1, dtype=bool), nn.at(floor), armed=False)
    mu, sd = float(np.mean(s)), float(np.std(s))
    assert nn.at(floor)[0] == pytest.approx(mu + 5.0 * sd, rel=0.03)     # 0.075 N m
    assert nt.at(floor)[0] == pytest.approx(5.0 * np.sqrt(np.mean(s * s)), rel=0.03)   # 0.25 N m
    assert nn.at(np.full(1, 0.2))[0] == 0.2                               # the floor still holds


def test_the_normalised_threshold_does_not_learn_a_fault():
    nn = NormalisedThreshold(_cfg(**{"normalised_threshold.sigmas": 5.0}).normalised_threshold, 2)
    for _ in range(500):
        nn.learn(DT, np.full(2, 0.01), np.zeros(2, dtype=bool), np.full(2, 0.1), armed=False)
    before = nn.at(np.zeros(2)).copy()
    for _ in range(500):                            # near the threshold, or declared: frozen
        nn.learn(DT, np.full(2, 0.08), np.array([True, False]), np.full(2, 0.1), armed=True)
    np.testing.assert_array_equal(nn.at(np.zeros(2)), before)


def _whitened(B=1, weights=(1.0, 1.0, 0.25), **over):
    cfg = _cfg(**{f"whitened_test.{k}": v for k, v in {"sigmas": 5.0, **over}.items()})
    return make_whitened_test(cfg.whitened_test, weights, B)


def test_the_whitened_test_is_off_by_default_and_the_weighted_norm_at_its_floor(af):
    assert make_whitened_test(_cfg().whitened_test, (1.0, 1.0, 1.0), 2) is None
    assert IsolatorStage(af, _cfg(), 2).whitened is None
    wt = _whitened(B=2)                             # nothing learnt: every axis at its floor
    r = np.array([[0.03, -0.02, 0.08], [0.0, 0.01, 0.0]])
    np.testing.assert_allclose(wt.statistic(r, np.full(2, 0.04)), np.linalg.norm(r * [1.0, 1.0, 0.25], axis=1))


def test_a_live_change_of_the_axis_weights_reaches_the_whitened_floor(af):
    stage = IsolatorStage(af, _cfg(**{"whitened_test.sigmas": 5.0}), 1)
    stage.tune(axis_weights=[1.0, 1.0, 0.5])
    r = np.array([[0.0, 0.0, 0.08]])
    assert stage.whitened.statistic(r, np.full(1, 0.04))[0] == pytest.approx(0.04)   # ||W r|| at the floor


def test_the_whitened_test_divides_each_axis_by_its_own_noise():
    """Yaw noise 0.1 N m, roll and pitch 0.005: the same 0.05 N m is 10 sigmas in roll and
    half a sigma in yaw."""
    wt = _whitened(time_constant_s=100.0)
    rng = np.random.default_rng(2)
    r = rng.normal(0.0, [0.005, 0.005, 0.1], size=(4000, 3))
    thr = np.full(1, 0.001)                         # a floor far below the noise
    for k in range(len(r)):
        wt.learn(DT, r[k:k + 1], np.zeros(1), np.zeros(1, dtype=bool), thr, armed=False)
    np.testing.assert_allclose(np.sqrt(wt.v[0]), np.sqrt(np.mean(r * r, axis=0)), rtol=0.03)
    z_roll = wt.statistic(np.array([[0.05, 0.0, 0.0]]), thr)[0] * 5.0 / thr[0]
    z_yaw = wt.statistic(np.array([[0.0, 0.0, 0.05]]), thr)[0] * 5.0 / thr[0]
    assert z_roll == pytest.approx(10.0, rel=0.05) and z_yaw == pytest.approx(0.5, rel=0.05)


def test_the_full_covariance_test_sees_a_step_across_correlated_noise():
    """Roll and pitch noise that moves together (0.05 N m): a 0.02 N m step along roll = -pitch
    is half a sigma per axis and about 20 sigmas across the correlation."""
    full, diag = _whitened(full_covariance=True, time_constant_s=100.0), _whitened(time_constant_s=100.0)
    assert isinstance(full, FullCovarianceTest) and type(diag) is WhitenedTest
    rng = np.random.default_rng(5)
    common = rng.normal(0.0, 0.05, size=(4000, 1))
    r = np.hstack([common, common, np.zeros_like(common)]) + rng.normal(0.0, 0.001, size=(4000, 3))
    thr = np.full(1, 0.001)
    for k in range(len(r)):
        for wt in (full, diag):
            wt.learn(DT, r[k:k + 1], np.zeros(1), np.zeros(1, dtype=bool), thr, armed=False)
    step = np.array([[0.02, -0.02, 0.0]])
    z_full, z_diag = (wt.statistic(step, thr)[0] * 5.0 / thr[0] for wt in (full, diag))
    assert z_diag < 1.0 and z_full > 15.0
    fresh = _whitened(full_covariance=True)                                 # nothing learnt: the floor
    np.testing.assert_allclose(fresh.statistic(step, np.full(1, 0.04)), np.linalg.norm(step * [1.0, 1.0, 0.25]))


def test_the_whitened_test_does_not_learn_a_fault():
    wt = _whitened(B=2)
    r = np.full((2, 3), 0.01)
    for _ in range(500):
        wt.learn(DT, r, np.zeros(2), np.zeros(2, dtype=bool), np.full(2, 0.1), armed=False)
    before = wt.v.copy()
    for _ in range(500):                            # near the threshold, or declared: frozen
        wt.learn(DT, 8 * r, np.full(2, 0.08), np.array([True, False]), np.full(2, 0.1), armed=True)
    np.testing.assert_array_equal(wt.v, before)


def _feed(stage, d, fault_at=1.5, fault=0.0):
    """The outputs of a stage fed the DOB outputs ``d`` (n,1,3) [N m], no wind, with
    ``fault`` [N m of roll] added from ``fault_at`` [s]."""
    out = []
    for k in range(len(d)):
        t = k * DT
        dk = d[k] + (np.array([[fault, 0.0, 0.0]]) if t >= fault_at else 0.0)
        out.append(stage.step(t, dk, np.zeros((1, 3)), np.full((1, 6), 2.5), np.zeros(1), np.zeros(1)))
    return out


def _noisy_stats(stage, d, fault_at=1.5, fault=0.0):
    """The detector statistics of :func:`_feed`."""
    return np.array([o.statistic_n_m[0] for o in _feed(stage, d, fault_at, fault)])


def test_the_statistic_filter_averages_the_noise_out_and_keeps_a_step(af):
    assert make_statistic_filter(_cfg().statistic_filter) is None
    assert IsolatorStage(af, _cfg(), 1).statistic_filter is None
    d = np.random.default_rng(3).normal(0.0, 0.03, size=(1000, 1, 3))      # white, 0.03 N m per axis
    over = {"detector.threshold_n_m": 10.0}                                # never declared
    raw = _noisy_stats(IsolatorStage(af, _cfg(**over), 1), d, fault=0.1)
    filt = _noisy_stats(IsolatorStage(af, _cfg(**over, **{"statistic_filter.time_constant_s": 0.05}), 1), d,
                        fault=0.1)
    quiet, step = slice(250, 750), slice(850, 1000)                         # 0.5-1.5 s, 1.7-2 s
    assert np.sqrt(np.mean(filt[quiet] ** 2)) < 0.3 * np.sqrt(np.mean(raw[quiet] ** 2))
    assert np.mean(filt[step]) == pytest.approx(0.1, abs=0.01)              # the 0.1 N m step stays
    assert np.min(filt[step]) > 3 * np.max(filt[quiet])                     # and stands out of the noise
    assert np.min(raw[step]) < np.max(raw[quiet])                           # which the raw statistic's does not


def test_bad_values_are_refused_by_name():
    with pytest.raises(ParameterError, match="online_trim.freeze_fraction"):
        _cfg(**{"online_trim.freeze_fraction": 1.5})
    with pytest.raises(ParameterError, match="noise_threshold.time_constant_s"):
        _cfg(**{"noise_threshold.time_constant_s": 0.0})
    with pytest.raises(ParameterError, match="statistic_filter.time_constant_s"):
        _cfg(**{"statistic_filter.time_constant_s": -0.1})
    with pytest.raises(ParameterError, match="whitened_test.sigmas"):
        _cfg(**{"whitened_test.sigmas": -1.0})
    with pytest.raises(ParameterError, match="normalised_threshold.freeze_fraction"):
        _cfg(**{"normalised_threshold.freeze_fraction": -0.1})


def _run(stage, d_total, t_end, fault_at=None, fault=None):
    """Feed a constant DOB output (1,3) [N m] (plus ``fault`` from ``fault_at``) with no wind."""
    det_t = None
    for k in range(int(t_end / DT)):
        t = k * DT
        d = d_total + (fault if fault_at is not None and t >= fault_at else 0.0)
        out = stage.step(t, d, np.zeros((1, 3)), np.full((1, 6), 2.5), np.zeros(1), np.zeros(1))
        if out.new_detection[0]:
            det_t = t
    return det_t


def test_the_realistic_preset_ignores_a_trim_the_robust_one_declares_and_detects_a_step(af):
    robust = _cfg([config_dir() / "presets" / "robust.yaml"])
    realistic = _cfg([PRESET])
    assert realistic.online_trim.time_constant_s > 0 and realistic.noise_threshold.sigmas > 0
    cog = np.array([[0.12, -0.05, 0.01]])           # a centre-of-gravity offset's moment [N m]
    assert _run(IsolatorStage(af, robust, 1), cog, 2.0) is not None
    assert _run(IsolatorStage(af, realistic, 1), cog, 6.0) is None
    loss = np.array([[0.2, 0.0, 0.0]])              # an abrupt 0.2 N m of roll at 4.5 s
    det_t = _run(IsolatorStage(af, realistic, 1), cog, 6.0, fault_at=4.5, fault=loss)
    assert det_t is not None and 4.5 <= det_t < 4.6


def test_the_whitened_preset_detects_a_roll_step_that_yaw_noise_hides_from_the_rms_threshold(af):
    """Yaw noise 0.1 N m (0.025 after its 0.25 weight), roll and pitch 0.005 N m, on a CoG
    trim; a 0.08 N m roll step at 4 s. 5 x the weighted norm's rms (0.13 N m) is above the
    step; the whitened test sees it in roll's own units (about 15 sigmas)."""
    rms_cfg, white_cfg = _cfg([PRESET]), _cfg([config_dir() / "presets" / "realistic_whitened.yaml"])
    assert white_cfg.noise_threshold.sigmas == 0 and white_cfg.whitened_test.sigmas > 0
    n = int(4.3 / DT)
    d = np.array([[0.12, -0.05, 0.01]]) + np.random.default_rng(4).normal(0.0, [0.005, 0.005, 0.1], size=(n, 1, 3))
    det = {}
    for name, cfg in (("rms", rms_cfg), ("whitened", white_cfg)):
        out = _feed(IsolatorStage(af, cfg, 1), d, fault_at=4.0, fault=0.08)
        times = [o.t_s for o in out if o.new_detection[0]]
        det[name] = times[0] if times else None
    assert det["rms"] is None
    assert det["whitened"] is not None and 4.0 <= det["whitened"] < 4.05     # not before the step: no false alarm


def _gusty_wind_moment(t: float) -> np.ndarray:
    """An estimated wind moment (1,3) [N m] in gusts: roll and pitch up to ~0.4 N m."""
    return np.array([[0.35 * np.sin(2 * np.pi * t / 1.7) + 0.1 * np.sin(2 * np.pi * t / 0.45),
                      0.3 * np.sin(2 * np.pi * t / 2.3 + 1.0), 0.05 * np.sin(t)]])


def _first_detection(af, cfg, c_moment_scale, fault_at=None, t_end=8.0, wind=None):
    """The true wind moment ``c_moment_scale`` x the estimated one ``wind(t)`` (default
    :func:`_gusty_wind_moment`; a C_moment error), on a CoG trim with noise; a 0.2 N m roll
    step from ``fault_at``. The first declaration [s] or None."""
    wind = _gusty_wind_moment if wind is None else wind
    stage, rng = IsolatorStage(af, cfg, 1), np.random.default_rng(3)
    for k in range(int(t_end / DT)):
        t = k * DT
        d_wind = wind(t)
        d = c_moment_scale * d_wind + np.array([[0.12, -0.05, 0.01]]) + rng.normal(0.0, [0.005, 0.005, 0.02], (1, 3))
        if fault_at is not None and t >= fault_at:
            d = d + np.array([[0.2, 0.0, 0.0]])
        if stage.step(t, d, d_wind, np.full((1, 6), 2.5), np.zeros(1), np.zeros(1)).new_detection[0]:
            return t
    return None


def test_the_joint_preset_learns_a_c_moment_error_that_hides_a_step_from_the_whitened_one(af):
    """C_moment 30 % above the model in gusts: the whitened preset's per-axis rms fills with the
    unmodelled moment and the 0.2 N m roll step at 6 s goes unseen; the joint trim / C_moment
    RLS (realistic_joint) learns the coefficient and declares the step within 10 ms. Without
    the error both declare it; with it, neither declares anything before the step."""
    white = _cfg([config_dir() / "presets" / "realistic_whitened.yaml"])
    joint = _cfg([config_dir() / "presets" / "realistic_joint.yaml"])
    assert joint.calibration.online and joint.calibration.learn_trim and not white.calibration.online
    for cfg in (white, joint):
        assert _first_detection(af, cfg, 1.3) is None                     # no false alarm
        assert 6.0 <= _first_detection(af, cfg, 1.0, fault_at=6.0) < 6.01
    assert _first_detection(af, white, 1.3, fault_at=6.0) is None
    assert 6.0 <= _first_detection(af, joint, 1.3, fault_at=6.0) < 6.01


def _sharp_gust(t: float, t0: float = 4.0, rise_s: float = 0.6, peak: float = 1.0) -> np.ndarray:
    """An estimated wind moment (1,3) [N m]: calm, then from t0 a 1-cosine gust to ``peak`` in
    roll (0.6 of it in pitch) in ``rise_s``, held: the gust of a weak mean wind, before the
    RLS has seen any airspeed."""
    g = 0.0 if t < t0 else peak * 0.5 * (1.0 - np.cos(np.pi * min((t - t0) / rise_s, 1.0)))
    return np.array([[g + 0.01 * np.sin(2 * np.pi * t / 0.7), 0.6 * g + 0.01 * np.sin(2 * np.pi * t / 1.1), 0.1 * g]])


def _gust_detection(af, cfg, c_moment_scale=1.3, fault_at=None, t_end=9.0):
    return _first_detection(af, cfg, c_moment_scale, fault_at, t_end, wind=_sharp_gust)


def test_the_wind_moment_uncertainty_keeps_a_sharp_gust_on_an_unlearnt_law_from_declaring(af):
    """C_moment 30 % above the model and a sharp gust after calm air: the RLS has had no airspeed
    to learn from, and the direction preset declares the gust's unmodelled moment at once. With
    whitened_test.wind_moment_uncertainty 0.3 the test widens by what the law may get wrong
    there and stays silent, and still declares a 0.2 N m roll step 3 s later within 10 ms."""
    preset = [config_dir() / "presets" / "realistic_direction.yaml"]
    plain = _cfg(preset)
    aware = _cfg(preset, **{"whitened_test.wind_moment_uncertainty": 0.3})
    assert isinstance(IsolatorStage(af, plain, 1).whitened, WhitenedTest)
    assert IsolatorStage(af, aware, 1).whitened.u == 0.3
    t_false = _gust_detection(af, plain)
    assert t_false is not None and 4.0 < t_false < 4.6             # the gust, declared
    assert _gust_detection(af, aware) is None
    assert 7.0 <= _gust_detection(af, aware, fault_at=7.0) < 7.01
    assert 7.0 <= _gust_detection(af, aware, c_moment_scale=1.0, fault_at=7.0) < 7.01
    with pytest.raises(ParameterError, match="wind_moment_uncertainty.*calibration.online"):
        _cfg(**{"whitened_test.sigmas": 8.0, "whitened_test.wind_moment_uncertainty": 0.3})


def test_the_rls_learns_the_coefficient_only_above_the_minimum_airspeed(af):
    """In a weak wind the regressor (the estimated air-relative wind) is mostly the wind
    estimate's own noise, and least squares on a noisy regressor pulls the coefficient towards
    zero (errors in variables). With calibration.min_airspeed_m_s the RLS learns only where the
    airspeed reaches it, so the coefficient stays where it was; above it, it learns as before."""
    from pifdi_estimators.isolator.residual import make_wind_moment
    joint = [config_dir() / "presets" / "realistic_joint.yaml"]
    plain = make_wind_moment(_cfg(joint).calibration, af.c_moment_n_s, 2)
    gated = make_wind_moment(_cfg(joint, **{"calibration.min_airspeed_m_s": 2.0}).calibration, af.c_moment_n_s, 2)
    c_nom = np.asarray(af.c_moment_n_s, dtype=float)
    c_true = 1.2 * c_nom
    rng = np.random.default_rng(5)
    airspeed = np.array([0.9, 6.0])                 # vehicle 0 in a weak wind, vehicle 1 in a strong one
    for _ in range(2500):                           # 5 s at 500 Hz
        true_phi = np.array([[0.3, -0.8, 0.1], [4.0, -3.0, 1.0]]) + rng.normal(0.0, [[0.05], [1.0]], (2, 3))
        phi_est = true_phi + rng.normal(0.0, 0.5, (2, 3))              # the wind estimate's noise
        d_wind_est = phi_est * c_nom                                   # the nominal law on the estimate
        y = true_phi * c_true + np.array([0.1, -0.08, 0.05])            # the DOB: true law plus a trim
        for m in (plain, gated):
            m.correct(d_wind_est)
            m.learn(y, np.zeros(2, dtype=bool), np.zeros(2), np.ones(2), True, True, airspeed)
    weak_plain, weak_gated = plain.rls.C[0, :2], gated.rls.C[0, :2]
    assert np.all(weak_plain < 0.5 * c_nom[:2]), weak_plain                # pulled towards zero
    np.testing.assert_allclose(weak_gated, c_nom[:2], rtol=1e-12)         # not learnt: still nominal
    assert not gated.learning[0] and gated.learning[1]
    np.testing.assert_allclose(gated.rls.C[1], plain.rls.C[1], rtol=1e-12)   # the strong wind: as before
    with pytest.raises(ParameterError, match="calibration.min_airspeed_m_s"):
        _cfg(**{"calibration.min_airspeed_m_s": 2.0})                    # no online RLS to gate


def test_the_rotor_lag_uncertainty_widens_the_test_by_the_modelled_moment_rate(af):
    """whitened_test.rotor_lag_uncertainty_s u: each axis' noise gains u (M f_dot_model)_a, the
    moment a rotor u seconds slower or faster than the model leaves; nothing while the
    commands hold still."""
    from pifdi_estimators.rotor import RotorLag
    cfg = _cfg([config_dir() / "presets" / "realistic_joint.yaml"], **{"whitened_test.rotor_lag_uncertainty_s": 0.01})
    stage = IsolatorStage(af, cfg, 1)
    test = stage.whitened
    assert test.lag is stage.lag and test.u == 0.0
    thr = np.array([0.04])
    hover = np.full((1, af.n_motors), af.hover_thrust_n)
    stage.lag.step(DT, hover)
    stage.lag.step(DT, hover)
    test.statistic(np.zeros((1, 3)), thr)
    still = test.sigma.copy()
    np.testing.assert_allclose(still, np.maximum(np.sqrt(test.v), (thr / test.k)[:, None] * test._inv_w))
    step = hover.copy()
    step[0, 0] += 1.0                                  # motor 1 asked for 1 N more
    stage.lag.step(DT, step)
    stage.lag.step(DT, step)
    rate = stage.lag.rate
    assert rate[0, 0] > 0 and np.allclose(rate[0, 1:], 0.0)
    test.statistic(np.zeros((1, 3)), thr)
    s_lag = 0.01 * (rate @ np.asarray(af.mixer).T)
    np.testing.assert_allclose(test.sigma ** 2, still ** 2 + s_lag ** 2, rtol=1e-12)
    assert RotorLag(1, 2, 0.02).rate is None
    with pytest.raises(ParameterError, match="rotor_lag_uncertainty_s"):
        _cfg(**{"whitened_test.rotor_lag_uncertainty_s": 0.01})


def test_learning_on_the_noise_alone_keeps_a_loss_the_gust_widening_hides():
    """Case 2 (today's world), tuning seed 5, faulty trial 258: a 33 % loss of motor 1 at
    6.51 s, as a 3.8 m/s gust peaks in a 1.2 m/s wind. The widening by the unlearnt wind-moment
    law hides the 0.21 N m roll step (the statistic stays under half the threshold), so with the
    realistic_lag preset's learners on the widened statistic the mean square, the regressor mean
    and the online trim take it in and the residual fades below 0.02 N m by 9 s: never declared.
    With whitened_test.learn_on_noise_only the mean square and the regressor mean learn on the
    residual over its noise alone (the gate's statistic): the step is kept (the online trim,
    still on the widened statistic, takes some of it before the declaration) and declared on
    motor 1 about a second after the loss."""
    from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
    from pifdi_sim.plant.simulation import Simulation, merged_params

    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.isolator.whitened import ModelAwareWhitenedTest, NoiseGatedWhitenedTest
    from pifdi_estimators.pipeline import FdiConfig, FdiPipeline
    sc = McScenario.load("case2")
    gated = merged_params([str(config_dir() / "presets" / "realistic_lag.yaml")], {})
    plain = {**gated, "whitened_test.learn_on_noise_only": False}
    af = build_airframe(gated)
    trial = make_trials(sc, 5, 259, True, af.n_motors, hover_thrust_n=af.hover_thrust_n)[258]
    fault_t = trial.fault["t_start_s"]
    assert trial.fault["motor"] == 1 and trial.fault["fraction"] > 0.3 and 6.4 < fault_t < 6.6
    sim = Simulation(gated, [trial])
    runs = {name: FdiPipeline(sim.af_nominal, FdiConfig.from_params(p), 1, sc.threshold_n_m)
            for name, p in (("plain", plain), ("gated", gated))}
    assert type(runs["plain"].isolator.whitened) is ModelAwareWhitenedTest
    assert isinstance(runs["gated"].isolator.whitened, NoiseGatedWhitenedTest)
    peak = {name: 0.0 for name in runs}
    late = {name: [] for name in runs}
    for _ in range(int(round(9.5 / sim.dt_imu_s)) + 1):
        s = sim.step(truth=False)
        for name, fdi in runs.items():
            iso = fdi.step(s.fdi)["iso"]
            if fault_t <= s.t_s < fault_t + 0.3 and not iso.detected[0]:
                peak[name] = max(peak[name], iso.statistic_n_m[0] / iso.threshold_n_m[0])
            if s.t_s >= 9.0:
                late[name].append(abs(iso.d_fault_n_m[0, 0]))
            w = fdi.isolator.whitened
            if name == "gated":
                np.testing.assert_array_equal(w.learning_statistic(iso.statistic_n_m), w.noise_stat_n_m)
    det = {name: fdi.isolator.detector.detection_time_s[0] for name, fdi in runs.items()}
    assert peak["plain"] < 0.5                                          # hidden by the widening
    assert not np.isfinite(det["plain"]) and max(late["plain"]) < 0.03  # and learnt away
    assert fault_t < det["gated"] < fault_t + 1.25                     # measured: 1.02 s after the loss
    assert runs["gated"].isolator.latched_motor[0] == 0                 # motor 1
    assert min(late["gated"]) > 0.1                                     # the step is still there (0.14-0.17)


def test_learning_on_the_noise_alone_needs_a_model_term():
    with pytest.raises(ParameterError, match="whitened_test.learn_on_noise_only"):
        _cfg(**{"whitened_test.sigmas": 8.0, "whitened_test.learn_on_noise_only": True})
