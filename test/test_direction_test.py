"""Issue 16 part 3: the direction test, a CUSUM along each motor's loss signature."""
import numpy as np
import pytest

from detector_helpers import DT, fly_faulty_trial, make_cfg as _cfg
from pifdi_estimators.isolator.direction_test import (DirectionTest, NoDirectionTest, SteadyAirDirectionTest,
                                                      make_direction_test)
from pifdi_estimators.params import ParameterError, config_dir
from pifdi_estimators.pipeline import IsolatorStage

JOINT = config_dir() / "presets" / "realistic_joint.yaml"





def _test(af, drift=2.0, limit=0.2, freeze=0.1, B=1):
    cfg = _cfg([JOINT], **{"direction_test.drift": drift, "direction_test.limit_s": limit,
                           "direction_test.freeze_fraction": freeze})
    return DirectionTest(cfg.direction_test, af.mixer, B)


def test_off_by_default_it_is_absent_and_needs_the_whitened_test(af):
    cfg = _cfg()
    test = make_direction_test(cfg.direction_test, af.mixer, 2)
    assert isinstance(test, NoDirectionTest)
    det = np.array([True, False])
    assert test.frozen(det) is det
    fired, _ = test.step(DT, np.ones((2, 3)), np.ones((2, 3)), True)
    assert not fired.any()
    with pytest.raises(ParameterError, match="direction_test.drift.*whitened_test.sigmas"):
        _cfg(**{"direction_test.drift": 2.0})
    with pytest.raises(ParameterError, match="direction_test.drift"):
        _cfg([JOINT], **{"direction_test.drift": 2.0, "whitened_test.full_covariance": True})
    assert isinstance(IsolatorStage(af, _cfg([JOINT], **{"direction_test.drift": 2.0}), 1).direction, DirectionTest)


def test_z_is_the_residual_along_each_whitened_loss_signature(af):
    test = _test(af)
    sigma = np.array([[0.01, 0.02, 0.05]])
    for i in range(af.n_motors):
        r = -0.03 * af.mixer[:, i][None, :]                   # a loss of 0.03 N... of motor i's moment
        z = test.z(r, sigma)[0]
        a = -af.mixer[:, i] / sigma[0]
        np.testing.assert_allclose(z[i], np.dot(a, r[0] / sigma[0]) / np.linalg.norm(a), rtol=1e-12)
        assert np.argmax(z) == i                              # its own signature scores highest
    inf = np.array([[0.01, 0.02, np.inf]])                    # an axis of weight 0 is left out
    r = np.array([[0.0, 0.0, 5.0]])
    np.testing.assert_allclose(test.z(r, inf), 0.0, atol=1e-12)


def test_a_small_persistent_loss_fires_its_motor_and_noise_does_not(af):
    rng = np.random.default_rng(7)
    sigma = np.array([[0.01, 0.01, 0.04]])
    quiet, loss = _test(af), _test(af)
    i = 2
    a = -af.mixer[:, i] / sigma[0]
    step = 3.0 * (-af.mixer[:, i]) / np.linalg.norm(a)        # 3 sigma along motor 3's signature: z_i = 3
    fired_at = None
    for k in range(5000):                                     # 10 s of white noise
        n = rng.normal(size=(1, 3)) * sigma
        f_q, _ = quiet.step(DT, n, sigma, True)
        assert not f_q[0], f"fired on noise at {k * DT:.3f} s"
        f_l, motor = loss.step(DT, n + step, sigma, True)
        if f_l[0] and fired_at is None:
            fired_at, fired_motor = k * DT, motor[0]
    assert fired_motor == i
    assert 0.1 < fired_at < 0.4                               # h / (z - nu) = 0.2 s, noise aside


def test_the_cusum_restarts_where_detection_is_not_enabled_and_suspicion_freezes(af):
    test = _test(af, B=2)
    sigma = np.ones((2, 3))
    r = np.tile(-af.mixer[:, 0] * 10.0, (2, 1))               # far along motor 1's signature
    test.step(DT, r, sigma, np.array([True, False]))
    assert test.g[0, 0] > 0 and np.all(test.g[1] == 0)
    frozen = test.frozen(np.array([False, False]))
    assert frozen[0] == (test.g[0].max() > 0.1 * 0.2) and not frozen[1]
    assert test.frozen(np.array([False, True]))[1]            # a detection freezes as before


def _stage_run(af, cfg, fault_n, motor, seconds=4.5, t_fault=3.0, seed=3):
    """An isolator stage on a hovering vehicle with white residual noise and a loss of
    ``fault_n`` N on ``motor`` (0-based) from t_fault: (declaration time or None, motor)."""
    rng = np.random.default_rng(seed)
    stage = IsolatorStage(af, cfg, 1)
    f_cmd = np.full((1, af.n_motors), af.hover_thrust_n)
    noise = np.array([0.01, 0.01, 0.02])
    for k in range(int(seconds / DT)):
        t = k * DT
        d = rng.normal(size=(1, 3)) * noise
        if t >= t_fault:
            d = d - fault_n * af.mixer[:, motor][None, :]
        out = stage.step(t, d, np.zeros((1, 3)), f_cmd, np.zeros(1), np.zeros(1))
        if out.new_detection[0]:
            return t, int(out.motor_idx[0])
    return None, None


def test_in_the_stage_it_declares_a_loss_the_whitened_test_misses_and_names_the_motor(af):
    joint = _cfg([JOINT])
    with_dir = _cfg([JOINT], **{"direction_test.drift": 2.0, "direction_test.limit_s": 0.2})
    assert _stage_run(af, joint, 0.0, 0)[0] is None           # noise alone: neither declares
    assert _stage_run(af, with_dir, 0.0, 0)[0] is None
    loss_n = 0.25                                             # about 5 % of a motor's hover thrust
    t_w, _ = _stage_run(af, joint, loss_n, 1)
    t_d, m_d = _stage_run(af, with_dir, loss_n, 1)
    assert t_w is None, f"the whitened test alone declared the small loss at {t_w}"
    assert t_d is not None and 3.0 <= t_d < 4.0 and m_d == 1


class _Share:
    """The whitened test's noise_share, as the steady-air CUSUM reads it."""

    def __init__(self, share):
        self.noise_share = np.array([share])


def test_steady_air_cusum_adds_up_a_small_step_in_steady_air_not_in_a_gust(af):
    cfg = _cfg([JOINT], **{"direction_test.drift": 3.5, "direction_test.limit_s": 0.1,
                           "direction_test.steady_drift": 1.5, "direction_test.steady_limit_s": 0.05,
                           "direction_test.steady_noise_share": 0.8,
                           "direction_test.steady_freeze_fraction": 0.1})
    sigma = np.array([[0.01, 0.01, 0.04]])
    i = 4
    a = -af.mixer[:, i] / sigma[0]
    step = 2.5 * (-af.mixer[:, i]) / np.linalg.norm(a)        # z_i = 2.5: under the first drift (3.5)
    steady, gust = _Share(1.0), _Share(0.5)
    tests = {name: SteadyAirDirectionTest(cfg.direction_test, af.mixer, 1, share)
             for name, share in (("steady", steady), ("gust", gust))}
    plain = DirectionTest(cfg.direction_test, af.mixer, 1)
    fired_at = {}
    for k in range(500):
        r = step[None, :] if k >= 100 else np.zeros((1, 3))
        for name, test in tests.items():
            fired, motor = test.step(DT, r, sigma, True)
            if fired[0] and name not in fired_at:
                fired_at[name] = (k, motor[0])
        assert not plain.step(DT, r, sigma, True)[0][0]       # the first CUSUM alone never fires
    k, motor = fired_at["steady"]
    assert motor == i
    assert (k - 100) * DT == pytest.approx(0.05 / (2.5 - 1.5), abs=2 * DT)   # h2 / (z - nu2)
    assert "gust" not in fired_at                             # the model terms were half the variance
    assert tests["gust"].g2.max() == 0.0 and tests["gust"].frozen(np.array([False]))[0] == (
        tests["gust"].g.max() > 0.01)
    assert tests["steady"].frozen(np.array([False]))[0]     # suspected once g2 > 10 % of h2


def test_steady_air_cusum_needs_the_model_aware_whitened_test(af):
    cfg = _cfg([JOINT], **{"direction_test.drift": 3.5, "direction_test.steady_drift": 1.5})
    with pytest.raises(ValueError, match="steady_drift.*wind_moment_uncertainty"):
        IsolatorStage(af, cfg, 1)
    aware = config_dir() / "presets" / "realistic_lag.yaml"
    stage = IsolatorStage(af, _cfg([aware], **{"direction_test.steady_drift": 1.5}), 1)
    assert isinstance(stage.direction, SteadyAirDirectionTest) and stage.direction.whitened is stage.whitened
    assert isinstance(IsolatorStage(af, _cfg([aware]), 1).direction, DirectionTest)
    assert not isinstance(IsolatorStage(af, _cfg([aware]), 1).direction, SteadyAirDirectionTest)


def test_the_steady_air_cusum_declares_a_six_percent_loss_the_first_one_misses():
    """case2_realistic, tuning seed 5, faulty trial 83: a 6.1 % loss of motor 5 at 4.75 s in a
    4.1 m/s wind (a 0.9 m/s gust). The residual steps by 3-4 noise standard deviations along
    motor 5's signature: realistic_lag's CUSUM (drift 3.5) barely adds it up before the learners
    take it in, and nothing is declared by 6 s; realistic_steady's second CUSUM (drift 2.75, in
    steady air) declares motor 5 (measured: 114 ms after the loss). Neither declares before it."""
    trial, runs = fly_faulty_trial(("realistic_lag", "realistic_steady"), 5, 83, 6.0)
    fault_t = trial.fault["t_start_s"]
    assert trial.fault["motor"] == 5 and 0.05 < trial.fault["fraction"] < 0.07 and 4.7 < fault_t < 4.8
    assert isinstance(runs["realistic_steady"].isolator.direction, SteadyAirDirectionTest)
    assert not isinstance(runs["realistic_lag"].isolator.direction, SteadyAirDirectionTest)
    det = {name: fdi.isolator.detector.detection_time_s[0] for name, fdi in runs.items()}
    assert not np.isfinite(det["realistic_lag"])
    assert fault_t < det["realistic_steady"] < fault_t + 0.2
    assert runs["realistic_steady"].isolator.latched_motor[0] == 4          # motor 5


def test_at_a_low_imu_rate_a_limit_of_a_few_samples_is_refused_by_name():
    """A CUSUM limit (or the step test's fast mean) shorter than five samples would declare on
    one or two noisy samples: refused with the rate and the value that would do, as the DOB's
    time constant is; at 500 and 250 Hz the realistic presets pass."""
    step = str(config_dir() / "presets" / "realistic_step.yaml")
    for rate in (500.0, 250.0, 100.0):
        assert _cfg([step], **{"fdi.rate_hz": rate}).direction_test.limit_s == 0.1
    with pytest.raises(ParameterError, match=r"direction_test.limit_s.*2.5 samples at fdi.rate_hz 25 Hz.*>= 0.2 s"):
        _cfg([step], **{"fdi.rate_hz": 25.0})
    with pytest.raises(ParameterError, match=r"direction_test.steady_limit_s.*fewer than 5"):
        _cfg([step], **{"fdi.rate_hz": 25.0, "direction_test.limit_s": 0.2})
    with pytest.raises(ParameterError, match=r"direction_test.step_fast_s.*1.25 samples"):
        _cfg([step], **{"fdi.rate_hz": 25.0, "direction_test.limit_s": 0.2, "direction_test.steady_limit_s": 0.2})
    ok = _cfg([step], **{"fdi.rate_hz": 25.0, "direction_test.limit_s": 0.2, "direction_test.steady_limit_s": 0.2,
                         "direction_test.step_fast_s": 0.2, "dob.tau_s": 0.08})
    assert ok.direction_test.step_fast_s == 0.2
    assert _cfg(**{"fdi.rate_hz": 25.0, "dob.tau_s": 0.08}).direction_test.drift == 0    # off: nothing to check
