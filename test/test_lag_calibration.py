"""Issue 16: the online rotor-lag calibration learns each motor's lag error from the residual."""
import numpy as np
import pytest

from detector_helpers import DT, make_cfg as _cfg
from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.isolator.lag_calibration import NoLagCalibration, OnlineLagCalibration, make_lag_calibration
from pifdi_estimators.isolator.whitened import ModelAwareWhitenedTest
from pifdi_estimators.params import ParameterError, config_dir
from pifdi_estimators.pipeline import FdiConfig, IsolatorStage

TAU_Q = 0.02
JOINT = config_dir() / "presets" / "realistic_joint.yaml"




def _commands(n: int, n_motors: int, seed: int) -> np.ndarray:
    """(n, N) [N] motor commands that move as a controller's do in gusts: a few sines per motor."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    f = np.full((n, n_motors), 5.0)
    for i in range(n_motors):
        for _ in range(3):
            f[:, i] += rng.uniform(0.2, 0.8) * np.sin(2 * np.pi * rng.uniform(0.5, 4.0) * t + rng.uniform(0, 6.3))
    return f


def _lagged(u: np.ndarray, tau_s) -> np.ndarray:
    """Thrusts (n, N) [N] of first-order rotors with time constants tau_s (N,) [s], the command
    held over each sample (the plant's and RotorLag's discretisation), from steady state."""
    a = np.exp(-DT / np.asarray(tau_s, dtype=float))
    f = np.empty_like(u)
    f[0] = u[0]
    for k in range(1, len(u)):
        f[k] = a * f[k - 1] + (1 - a) * u[k - 1]
    return f


def _lag_residual(u: np.ndarray, tau_true_s, tau_model_s: float, mixer: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the DOB's view of the moment rotors of tau_true leave against the model's, through its
    Q-filter (n, 3) [N m]; the model's thrusts (n, N) [N])."""
    f_model = _lagged(u, np.full(u.shape[1], tau_model_s))
    x = (_lagged(u, tau_true_s) - f_model) @ mixer.T
    y, a = np.zeros_like(x), np.exp(-DT / TAU_Q)
    for k in range(1, len(x)):
        y[k] = a * y[k - 1] + (1 - a) * 0.5 * (x[k] + x[k - 1])
    return y, f_model


def _run(lag, u, f_model, d, frozen=False, stat=0.0):
    """Feed the learner n samples of commands, model thrusts and DOB residual; the residual left."""
    B = lag.B
    left = np.zeros((len(u), B, 3))
    for k in range(len(u)):
        out = lag.remove(DT, np.broadcast_to(d[k], (B, 3)), np.broadcast_to(f_model[k], (B, u.shape[1])),
                         np.broadcast_to(u[k], (B, u.shape[1])))
        lag.learn(out, np.broadcast_to(frozen, (B,)), np.broadcast_to(stat, (B,)), np.ones(B), True)
        left[k] = out
    return left


def _learner(af, B=1, **overrides):
    cfg = _cfg(**{"lag_calibration.online": True, **overrides})
    return OnlineLagCalibration(cfg.lag_calibration, af.mixer, af.rotor_tau_s, TAU_Q, B)


def test_off_by_default_it_is_absent_and_widen_needs_it(af):
    cfg = _cfg()
    lag = make_lag_calibration(cfg.lag_calibration, af.mixer, af.rotor_tau_s, TAU_Q, 2)
    assert isinstance(lag, NoLagCalibration)
    d = np.ones((2, 3))
    assert lag.remove(DT, d, None, None) is d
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
        _learner(af).remove(DT, np.zeros((1, 3)), None, None)


def test_it_learns_each_motors_time_constant_and_removes_its_moment(af):
    tau = af.rotor_tau_s + np.resize([0.012, -0.004, 0.030, 0.005, 0.0, 0.009], af.n_motors)   # slower, faster ...
    u = _commands(10000, af.n_motors, seed=3)
    r, f_model = _lag_residual(u, tau, af.rotor_tau_s, af.mixer)
    noise = np.random.default_rng(4).normal(0.0, 0.01, r.shape)
    lag = _learner(af, **{"lag_calibration.prior_sd_s": 0.01})
    left = _run(lag, u, f_model, r + noise)[:, 0]
    np.testing.assert_allclose(af.rotor_tau_s + lag.theta[0], tau, atol=1e-3)
    half = len(u) // 2                                                 # the lag moment, before and after
    before = np.sqrt(np.mean(r[half:] ** 2, axis=0))
    after = np.sqrt(np.mean((left[half:] - noise[half:]) ** 2, axis=0))
    assert np.all(after < 0.05 * before), (before, after)


def test_frozen_or_suspected_samples_teach_it_nothing(af):
    u = _commands(500, af.n_motors, seed=5)
    r, f_model = _lag_residual(u, np.full(af.n_motors, af.rotor_tau_s + 0.01), af.rotor_tau_s, af.mixer)
    lag = _learner(af, B=3)
    P0 = lag.P.copy()
    # row 0 frozen (a detection or the direction test's suspicion), row 1 above the freeze
    # fraction of the threshold while armed, row 2 quiet
    _run(lag, u, f_model, r, frozen=np.array([True, False, False]), stat=np.array([0.0, 0.9, 0.0]))
    assert np.all(lag.theta[:2] == 0.0) and np.array_equal(lag.P[:2], P0[:2])
    assert np.all(lag.theta[2] > 0.0) and np.all(np.diag(lag.P[2]) < np.diag(P0[2]))
    assert lag.learning.tolist() == [False, False, True]


def test_its_uncertainty_starts_at_the_prior_and_narrows_as_it_learns(af):
    u = _commands(3000, af.n_motors, seed=6)
    r, f_model = _lag_residual(u, np.full(af.n_motors, af.rotor_tau_s), af.rotor_tau_s, af.mixer)
    lag = _learner(af, **{"lag_calibration.prior_sd_s": 0.02})
    for k in range(50):                          # before any learning: sd = prior x |h_a|
        lag.remove(DT, r[k][None], f_model[k][None], u[k][None])
    np.testing.assert_allclose(lag.sd_n_m()[0], 0.02 * np.linalg.norm(lag.H[0], axis=1), rtol=1e-12)
    _run(lag, u[50:], f_model[50:], r[50:])
    per_unit = lag.sd_n_m()[0] / np.linalg.norm(lag.H[0], axis=1)
    assert np.all(per_unit < 0.3 * 0.02)          # per unit regressor: well below the prior


def test_theta_stays_in_its_range(af):
    u = _commands(2000, af.n_motors, seed=7)
    r, f_model = _lag_residual(u, np.resize([0.2, 0.001], af.n_motors), af.rotor_tau_s, af.mixer)
    lag = _learner(af, **{"lag_calibration.prior_sd_s": 0.005})
    _run(lag, u, f_model, r)
    assert np.all(lag.theta <= 4.0 * 0.005 + 1e-15)
    assert np.all(af.rotor_tau_s + lag.theta >= 0.2 * af.rotor_tau_s - 1e-15)


def test_slow_rotors_in_a_simulated_flight_are_learnt_instead_of_declared():
    """A simulated flight in the case2_realistic world with the rotor lags at twice their range
    (tuning seed 5, faulty trial 2: motors 3 and 4 at 2.2x and 2.7x the model's 20 ms, a 29 %
    loss of motor 4 at 6.28 s, 12.9 m/s of wind): realistic_aware declares motor 4 at 4.27 s,
    two seconds before the loss, on the slow rotors' moment; realistic_lag learns those two
    rotors' lags (true +23 and +34 ms) and declares the loss itself, on motor 4, within 50 ms."""
    from pifdi_sim.experiments.montecarlo.draw import McScenario
    from pifdi_sim.experiments.robustness import Row, row_trials
    from pifdi_sim.plant.simulation import Simulation, merged_params

    from pifdi_estimators.pipeline import FdiPipeline
    sc = McScenario.load("case2_realistic")
    presets = config_dir() / "presets"
    p_aware = merged_params([str(presets / "realistic_aware.yaml")], {})
    p_lag = merged_params([str(presets / "realistic_lag.yaml")], {})
    af = build_airframe(p_aware)
    trials, _ = row_trials(sc, [Row("rotor_lags 2x", ("rotor_lags",), 2.0)], 5, 3, 0, af.n_motors, af.hover_thrust_n)
    trial = trials[2]
    fault_t = trial.fault["t_start_s"]
    assert trial.fault["motor"] == 4 and 6.0 < fault_t < 6.5
    scale = np.asarray(trial.overrides["truth.rotor_time_constant_scale"])
    assert np.all(scale[2:4] > 2.0)                                    # motors 3 and 4 slow
    sim = Simulation(p_aware, [trial])
    aware = FdiPipeline(sim.af_nominal, FdiConfig.from_params(p_aware), 1, sc.threshold_n_m)
    lag = FdiPipeline(sim.af_nominal, FdiConfig.from_params(p_lag), 1, sc.threshold_n_m)
    for _ in range(int(round(6.5 / sim.dt_imu_s)) + 1):
        s = sim.step(truth=False)
        aware.step(s.fdi)
        out_lag = lag.step(s.fdi)
    t_aware = aware.isolator.detector.detection_time_s[0]
    t_lag = lag.isolator.detector.detection_time_s[0]
    assert t_aware < fault_t - 1.0                                     # a false alarm, before the loss
    assert fault_t <= t_lag < fault_t + 0.05 and out_lag["iso"].motor_idx[0] == 3
    learnt_s = lag.isolator.lag_calibration.theta[0]
    true_s = (scale - 1.0) * af.rotor_tau_s
    assert np.all(learnt_s[2:4] > 0.5 * true_s[2:4]), (learnt_s, true_s)    # the slow rotors, learnt
    assert np.all(np.abs(learnt_s[[0, 1, 4, 5]]) < 0.5 * true_s[3])


def test_its_summary_reports_time_constants_their_sigma_and_the_limits(af):
    u = _commands(3000, af.n_motors, seed=8)
    tau = af.rotor_tau_s + np.resize([0.01, 0.0, 0.2, 0.005], af.n_motors)    # motor 3 far beyond the range
    r, f_model = _lag_residual(u, tau, af.rotor_tau_s, af.mixer)
    lag = _learner(af)
    before = lag.summary()
    np.testing.assert_allclose(before["tau_s"], af.rotor_tau_s)
    np.testing.assert_allclose(before["sd_s"], 0.01)
    assert not before["learnt"].any() and not before["at_limit"].any()
    _run(lag, u, f_model, r)
    after = lag.summary()
    assert after["learnt"].all() and after["learning"]
    assert after["at_limit"].tolist() == [i == 2 for i in range(af.n_motors)]
    assert after["tau_s"][2] == pytest.approx(af.rotor_tau_s + 0.04)           # clipped at 4 prior sigmas
