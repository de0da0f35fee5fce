"""Fault modes beyond partial loss (complete failure, thrust bias), and the loss-versus-gain
ambiguity of mirror-image motors handled explicitly by the thrust-deficit sign test."""
import copy

import numpy as np
import pytest

from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.pipeline import FdiConfig, IsolatorStage
from pifdi_sim.experiments.montecarlo.runner import run_batches, run_summary
from pifdi_sim.experiments.scenario import load_scenario
from pifdi_sim.plant.simulation import merged_params

FAULTS = [  # (spec, expected motor, expected kind: 1 loss, 2 gain, 3 complete failure)
    ({"mode": "thrust_bias", "motor": 2, "bias_n": 1.2, "t_start_s": 6.0}, 2, 2),
    ({"mode": "thrust_bias", "motor": 5, "bias_n": -1.2, "t_start_s": 6.0}, 5, 1),
    ({"mode": "thrust_bias", "motor": 1, "bias_n": 1.2, "t_start_s": 6.0}, 1, 2),
    ({"mode": "complete_failure", "motor": 3, "t_start_s": 6.0}, 3, 3),
    ({"mode": "partial_loss", "motor": 4, "fraction": 0.2, "t_start_s": 6.0}, 4, 1),
]


@pytest.fixture(scope="module")
def results():
    p = merged_params(["config/presets/robust.yaml"], {"wind_ekf.backend": "vectorized"})
    assert FdiConfig.from_params(p).isolation.sign_test is True
    base = load_scenario("case1").trial
    trials = []
    for i, (f, _, _) in enumerate(FAULTS):
        t = copy.deepcopy(base)
        t.seed, t.fault, t.gusts = 100 + i, f, []       # 10 m/s mean wind + turbulence, no gust
        trials.append(t)
    return run_summary(p, trials, 8.0, 0.2327)


@pytest.mark.parametrize("i", range(len(FAULTS)))
def test_fault_mode_is_detected_isolated_signed_and_sized(results, i):
    spec, motor, kind = FAULTS[i]
    assert 6.0 <= results["det_t"][i] <= 6.1, spec             # detected within 0.1 s
    assert results["det_motor"][i] == motor, spec
    assert results["det_kind"][i] == kind, spec
    if spec["mode"] == "thrust_bias":                            # eq. 7 in newtons, signed
        assert results["sev_n"][i] == pytest.approx(-spec["bias_n"], abs=0.25)
    elif spec["mode"] == "complete_failure":
        assert results["sev_frac"][i] > 0.9
    else:
        assert results["sev_frac"][i] == pytest.approx(spec["fraction"], abs=0.03)


def test_without_the_sign_test_a_gain_reads_as_the_mirror_motors_loss():
    """Eq. 6 alone (loss-only): +1 N on motor 2 looks exactly like a loss on motor 1 (m_2 = -m_1)."""
    p = merged_params()
    af = build_airframe(p)
    d = (1.0 * af.mixer[:, 1])[None]                    # a gain on motor 2 moves the body along +m_2
    for sign_test, want in ((False, 0), (True, 1)):
        cfg = FdiConfig.from_params(dict(p, **{"isolation.sign_test": sign_test, "detector.arm_time_s": 0.0,
                                               "isolation.severity_delay_s": 0.0}))
        iso = IsolatorStage(af, cfg, 1, threshold_n_m=0.05)
        for k in range(20):
            out = iso.step(0.002 * k, d, np.zeros((1, 3)), np.full((1, 6), 3.27), thrust_deficit_n=np.array([-1.0]))
        assert out.motor_idx[0] == want, (sign_test, out.motor_idx)
        assert out.fault_kind[0] == (2 if sign_test else 1)


# ---------------------------------------------------------------- thrust bias on the Monte Carlo
def test_bias_trials_draw_case2s_trials_with_a_signed_bias():
    from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
    loss, bias = McScenario.load("case2"), McScenario.load("case2_bias")
    a = make_trials(loss, 3, 40, True, 6)
    b = make_trials(bias, 3, 40, True, 6, hover_thrust_n=3.27)
    for x, y in zip(a, b):      # same wind, gust, motor, time and size; the sign is drawn last
        assert (x.seed, x.mean_speed_m_s, x.fault["motor"], x.fault["t_start_s"]) == \
            (y.seed, y.mean_speed_m_s, y.fault["motor"], y.fault["t_start_s"])
        assert y.fault["mode"] == "thrust_bias"
        assert abs(y.fault["bias_n"]) == pytest.approx(x.fault["fraction"] * 3.27)
    signs = [np.sign(t.fault["bias_n"]) for t in b]
    assert 10 <= signs.count(1.0) <= 30                       # gains and losses, about half each
    assert [t.seed for t in make_trials(bias, 3, 5, False, 6)] == [t.seed for t in make_trials(loss, 3, 5, False, 6)]
    with pytest.raises(ValueError, match="hover_thrust_n"):
        make_trials(bias, 3, 2, True, 6)


def test_bias_monte_carlo_isolates_motor_and_sign_and_sizes_the_bias():
    """12 case2_bias trials (robust preset, seed 3): every bias detected, the right motor
    with the right sign (gain or loss), sized in newtons; the metrics count the sign."""
    from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
    from pifdi_sim.experiments.montecarlo.metrics import mc_metrics
    from pifdi_sim.experiments.montecarlo.runner import run_trials
    p = merged_params(["config/presets/robust.yaml"])
    sc = McScenario.load("case2_bias")
    af = build_airframe(p)
    trials = make_trials(sc, 3, 12, True, 6, hover_thrust_n=af.hover_thrust_n)
    r = run_trials(p, trials, sc.duration_s, sc.threshold_n_m, workers=1, chunk_size=12)
    bias = r["fault_bias_n"]
    assert (bias > 0).any() and (bias < 0).any()
    assert np.all(r["det_t"] >= r["fault_t"]) and np.all(np.isfinite(r["det_t"]))
    assert np.array_equal(r["det_motor"], r["fault_motor"])
    assert np.array_equal(r["det_kind"] == 2, bias > 0)          # gain reported exactly for the gains
    np.testing.assert_allclose(r["sev_n"], -bias, atol=0.15)     # signed size [N]
    free = {k: v[:0] for k, v in r.items()}
    m = mc_metrics(r, free, sc, 6, sc.threshold_n_m)["pifdi"]
    assert m["isolation_accuracy_detected"] == 1.0 and m["n_thrust_bias"] == 12
    assert m["severity_error_pp"]["mean_abs"] < 2.0
    wrong = dict(r, det_kind=np.where(r["det_kind"] == 2, 1.0, 2.0))   # every sign flipped
    assert mc_metrics(wrong, free, sc, 6, sc.threshold_n_m)["pifdi"]["isolation_accuracy_detected"] == 0.0


def test_a_complete_failure_while_another_motor_is_saturated_is_still_declared():
    """case2_complete, seed 2, trial 6: motor 1 fails at the peak of a 7.1 m/s gust while
    motor 6 has been at its limit since before. The saturation inhibit blocks every new
    declaration there, and the failure, with 1.7-2 N m of residual for 4 s, was never
    declared. ``detector.saturation_exempt_complete`` (robust preset) lets a residual
    with one motor's complete-failure signature through: declared 0.085 s after the
    failure, motor 1, complete. (On the 1000 fault-free trials of seed 3: 0 false alarms
    with it, C_moment nominal, x 1.2 and x 0.8 with online calibration.)"""
    from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
    mc = McScenario.load("case2_complete")
    trial = make_trials(mc, 2, 7, True, 6)[6]
    assert trial.fault["mode"] == "complete_failure" and trial.fault["motor"] == 1
    off, r = run_batches([(merged_params(["config/presets/robust.yaml"],
                                         {"wind_ekf.backend": "vectorized",
                                          "detector.saturation_exempt_complete": exempt}),
                           [trial], 8.0, mc.threshold_n_m) for exempt in (False, True)], workers=2)   # side by side
    assert np.isnan(off["det_t"][0])
    assert r["det_t"][0] - trial.fault["t_start_s"] < 0.15, r["det_t"]
    assert r["det_motor"][0] == 1 and r["det_kind"][0] == 3


def test_a_bias_on_a_lightly_loaded_motor_is_not_taken_for_a_complete_failure():
    """case2_bias, seed 2, trial 180: a loss bias of 39 % of the hover thrust (1.26 N) on a
    motor commanded little more than that. For a moment it is most of the motor's thrust,
    and the lead-compensated complete-failure test declared it complete: closing the loop
    then dropped a working motor 0.022 s after the fault. The robust preset's
    ``isolation.complete_failure_min_loss_n`` (2 N, above any bias of the Monte Carlo)
    keeps it a thrust loss, and the motor in use. (Every complete failure of
    case2_complete seeds 2, 5, 6, 7 is still reported complete: 240 / 240.)"""
    from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
    mc = McScenario.load("case2_bias")
    af = build_airframe(merged_params())
    trial = make_trials(mc, 2, 181, True, 6, hover_thrust_n=af.hover_thrust_n)[180]
    assert trial.fault["mode"] == "thrust_bias" and -1.3 < trial.fault["bias_n"] < -1.2
    no_min, r = run_batches([(merged_params(["config/presets/robust.yaml"],
                                            {"wind_ekf.backend": "vectorized",
                                             "controller.reconfigure_on_failure": True,
                                             "isolation.complete_failure_min_loss_n": min_loss}),
                              [trial], 8.0, mc.threshold_n_m) for min_loss in (0.0, 2.0)], workers=2)
    assert no_min["reconfigured_t"][0] - trial.fault["t_start_s"] < 0.05
    assert np.isnan(r["reconfigured_t"][0]) and r["det_kind"][0] == 1
    assert r["det_motor"][0] == trial.fault["motor"]


@pytest.mark.parametrize("loss", [0.3, 1.0])
def test_the_fraction_is_the_mean_loss_over_the_mean_thrust_of_the_same_window(loss):
    """Eq. 7's fraction once settled: the mean residual since the detection over the mean
    modelled thrust of the same window. Against the thrust of the moment, a 30 % loss on a
    motor whose command dips to 0.3 N for 60 ms every 0.3 s (a vehicle fighting for its
    attitude) read 0.3 * 5.6 / 0.3 = 5.6, a complete failure (seen in closed loop: a 30 %
    loss reported complete 4 s after the fault and its motor dropped). A complete failure
    still reads 1."""
    p = merged_params()
    af = build_airframe(p)
    cfg = FdiConfig.from_params(dict(p, **{"detector.arm_time_s": 0.0}))
    iso = IsolatorStage(af, cfg, 1, threshold_n_m=0.05)
    dt, f_lag = 0.002, 6.0
    kinds, fracs = [], []
    for k in range(1500):                                         # 3 s
        t = k * dt
        f_cmd = np.full((1, 6), af.hover_thrust_n)
        f_cmd[0, 0] = 0.3 if (t % 0.3) < 0.06 else 6.0
        f_lag += (f_cmd[0, 0] - f_lag) * (1 - np.exp(-dt / af.rotor_tau_s))
        d = (-af.mixer[:, 0] * loss * f_lag)[None]                # the lost thrust's moment (eq. 5)
        out = iso.step(t, d, np.zeros((1, 3)), f_cmd)
        if t > 1.5:                                               # settled, the window full
            kinds.append(int(out.fault_kind[0]))
            fracs.append(float(out.severity_fraction[0]))
    assert out.detected[0] and out.motor_idx[0] == 0
    if loss < 1.0:
        assert set(kinds) == {1}, sorted(set(kinds))
        assert min(fracs) > 0.25 and max(fracs) < 0.35, (min(fracs), max(fracs))
    else:
        assert set(kinds) == {3} and min(fracs) > 0.95, (set(kinds), min(fracs))
