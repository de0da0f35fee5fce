"""Issue 16: the online rotor-lag calibration learns each motor's lag error from the residual."""
import numpy as np
import pytest

from detector_helpers import DT, make_cfg as _cfg
from pifdi_estimators.isolator.lag_calibration import NoLagCalibration, OnlineLagCalibration, make_lag_calibration
from pifdi_estimators.isolator.whitened import ModelAwareWhitenedTest
from pifdi_estimators.params import ParameterError, config_dir
from pifdi_estimators.pipeline import IsolatorStage

TAU_Q = 0.02
JOINT = config_dir() / "presets" / "realistic_joint.yaml"




def _thrusts(n: int, n_motors: int, seed: int) -> np.ndarray:
    """(n, N) [N] modelled thrusts that move as a controller's do in gusts: a few sines per motor."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    f = np.full((n, n_motors), 5.0)
    for i in range(n_motors):
        for _ in range(3):
            f[:, i] += rng.uniform(0.2, 0.8) * np.sin(2 * np.pi * rng.uniform(0.5, 4.0) * t + rng.uniform(0, 6.3))
    return f


def _lag_residual(f: np.ndarray, delta_s: np.ndarray, mixer: np.ndarray) -> np.ndarray:
    """The DOB's view (its Q-filter) of the moment that thrusts delayed by delta_s (N,) [s] leave
    against the model's: M (f(t - delta) - f(t)), with the delay by interpolation, not the
    learner's first-order form."""
    t = np.arange(len(f)) * DT
    late = np.stack([np.interp(t - d, t, f[:, i]) for i, d in enumerate(delta_s)], axis=1)
    x = (late - f) @ mixer.T
    y, a = np.zeros_like(x), np.exp(-DT / TAU_Q)
    for k in range(1, len(x)):
        y[k] = a * y[k - 1] + (1 - a) * 0.5 * (x[k] + x[k - 1])
    return y


def _learner(af, B=1, **overrides):
    cfg = _cfg(**{"lag_calibration.online": True, **overrides})
    return OnlineLagCalibration(cfg.lag_calibration, af.mixer, TAU_Q, B)


def test_off_by_default_it_is_absent_and_widen_needs_it(af):
    cfg = _cfg()
    lag = make_lag_calibration(cfg.lag_calibration, af.mixer, TAU_Q, 2)
    assert isinstance(lag, NoLagCalibration)
    d = np.ones((2, 3))
    assert lag.remove(DT, d, None) is d
    assert IsolatorStage(af, cfg, 1).whitened is None
    with pytest.raises(ParameterError, match="lag_calibration.widen"):
        _cfg([JOINT], **{"lag_calibration.widen": True})
    with pytest.raises(ParameterError, match="lag_calibration.widen"):
        _cfg(**{"lag_calibration.online": True, "lag_calibration.widen": True})
    stage = IsolatorStage(af, _cfg([JOINT], **{"lag_calibration.online": True, "lag_calibration.widen": True}), 1)
    assert isinstance(stage.lag_calibration, OnlineLagCalibration)
    assert isinstance(stage.whitened, ModelAwareWhitenedTest)


def test_it_needs_the_motor_commands(af):
    with pytest.raises(ValueError, match="needs the motor commands"):
        _learner(af).remove(DT, np.zeros((1, 3)), None)


def test_it_learns_each_motors_lag_and_removes_its_moment(af):
    delta = np.resize([0.012, -0.004, 0.020, 0.005, 0.0, 0.009], af.n_motors)   # slower, faster, late ...
    f = _thrusts(10000, af.n_motors, seed=3)
    r = _lag_residual(f, delta, af.mixer)
    rng = np.random.default_rng(4)
    noisy = r + rng.normal(0.0, 0.01, r.shape)
    lag = _learner(af)
    left = np.zeros_like(r)
    for k in range(len(f)):
        d = lag.remove(DT, noisy[k][None], f[k][None])
        lag.learn(d, np.array([False]), np.array([0.0]), np.array([1.0]), True)
        left[k] = d[0]
    np.testing.assert_allclose(lag.theta[0], delta, atol=1.5e-3)
    half = len(f) // 2                                                 # the lag moment, before and after
    before = np.sqrt(np.mean(r[half:] ** 2, axis=0))
    after = np.sqrt(np.mean((left[half:] - (noisy - r)[half:]) ** 2, axis=0))
    # 5x smaller: what is left is mostly the second-order term delta^2 f_ddot / 2 (up to a
    # quarter of the first-order one for 20 ms at 4 Hz), which the first-order law leaves
    assert np.all(after < 0.2 * before), (before, after)


def test_frozen_or_suspected_samples_teach_it_nothing(af):
    f = _thrusts(500, af.n_motors, seed=5)
    r = _lag_residual(f, np.full(af.n_motors, 0.01), af.mixer)
    lag = _learner(af, B=3)
    P0 = lag.P.copy()
    for k in range(len(f)):
        d = lag.remove(DT, np.repeat(r[k][None], 3, axis=0), np.repeat(f[k][None], 3, axis=0))
        # row 0 frozen (a detection or the direction test's suspicion), row 1 above the freeze
        # fraction of the threshold while armed, row 2 quiet
        lag.learn(d, np.array([True, False, False]), np.array([0.0, 0.9, 0.0]), np.ones(3), True)
    assert np.all(lag.theta[:2] == 0.0) and np.array_equal(lag.P[:2], P0[:2])
    assert np.all(lag.theta[2] > 0.0) and np.all(np.diag(lag.P[2]) < np.diag(P0[2]))
    assert lag.learning.tolist() == [False, False, True]


def test_its_uncertainty_starts_at_the_prior_and_narrows_as_it_learns(af):
    f = _thrusts(3000, af.n_motors, seed=6)
    r = _lag_residual(f, np.zeros(af.n_motors), af.mixer)
    lag = _learner(af, **{"lag_calibration.prior_sd_s": 0.02})
    for k in range(50):                          # before any learning: sd = prior x |h_a|
        lag.remove(DT, r[k][None], f[k][None])
    np.testing.assert_allclose(lag.sd_n_m()[0], 0.02 * np.linalg.norm(lag.H[0], axis=1), rtol=1e-12)
    sds = []
    for k in range(50, len(f)):
        d = lag.remove(DT, r[k][None], f[k][None])
        lag.learn(d, np.array([False]), np.array([0.0]), np.array([1.0]), True)
        sds.append(lag.sd_n_m()[0] / np.maximum(np.linalg.norm(lag.H[0], axis=1), 1e-12))
    sds = np.array(sds)
    assert np.all(sds[-1] < 0.3 * 0.02)           # per unit regressor: well below the prior


def test_theta_is_clipped_to_a_few_prior_sigmas(af):
    f = _thrusts(2000, af.n_motors, seed=7)
    r = _lag_residual(f, np.full(af.n_motors, 0.2), af.mixer)            # far beyond first order
    lag = _learner(af, **{"lag_calibration.prior_sd_s": 0.005})
    for k in range(len(f)):
        d = lag.remove(DT, r[k][None], f[k][None])
        lag.learn(d, np.array([False]), np.array([0.0]), np.array([1.0]), True)
    assert np.all(np.abs(lag.theta) <= 4.0 * 0.005 + 1e-15)
