"""Issue 16 part 3: the step test, an abrupt change along a motor's loss signature
(isolator/step_test.py), beside the direction test's CUSUMs."""
import numpy as np
import pytest

from detector_helpers import DT, fly_faulty_trial, make_cfg as _cfg
from pifdi_estimators.isolator.direction_test import DirectionTest, StepDirectionTest, SteadyAirDirectionTest
from pifdi_estimators.isolator.step_test import StepTest, make_step_test
from pifdi_estimators.params import ParameterError, config_dir
from pifdi_estimators.pipeline import IsolatorStage

STEADY = config_dir() / "presets" / "realistic_steady.yaml"
STEP = config_dir() / "presets" / "realistic_step.yaml"


def _step_test(limit=2.4, fast=0.05, slow=1.0, freeze=1.0, B=1, N=6):
    cfg = _cfg([STEADY], **{"direction_test.step_limit": limit, "direction_test.step_fast_s": fast,
                            "direction_test.step_slow_s": slow, "direction_test.step_freeze_fraction": freeze})
    return StepTest(cfg.direction_test, B, N)


def _run(test, z_of_t, t_end_s, enabled=lambda t: True):
    """Steps ``test`` with z = z_of_t(t) (N,) from t = DT to t_end_s; the first (t, motor) it fires, or None."""
    for k in range(1, int(round(t_end_s / DT)) + 1):
        t = k * DT
        fired, motor = test.step(DT, np.asarray(z_of_t(t), float)[None, :], np.array([bool(enabled(t))]))
        if fired[0]:
            return t, int(motor[0])
    return None


def test_off_by_default_it_is_absent_and_its_parameters_are_checked(af):
    assert make_step_test(_cfg([STEADY]).direction_test, 1, af.n_motors) is None
    stage = IsolatorStage(af, _cfg([STEADY]), 1)
    assert isinstance(stage.direction, SteadyAirDirectionTest)             # no wrapper when off
    stage = IsolatorStage(af, _cfg([STEADY], **{"direction_test.step_limit": 2.4}), 1)
    assert isinstance(stage.direction, StepDirectionTest)
    assert isinstance(stage.direction.inner, SteadyAirDirectionTest)
    assert isinstance(IsolatorStage(af, _cfg([STEP]), 1).direction, StepDirectionTest)
    with pytest.raises(ParameterError, match="direction_test.step_limit.*direction_test.drift"):
        _cfg(**{"direction_test.step_limit": 2.4})
    with pytest.raises(ParameterError, match="direction_test.step_slow_s"):
        _cfg([STEADY], **{"direction_test.step_limit": 2.4, "direction_test.step_slow_s": 0.05})
    with pytest.raises(ParameterError, match="direction_test.step_limit"):
        _cfg([STEADY], **{"direction_test.step_limit": -1.0})


def test_a_step_fires_its_motor_a_ramp_of_the_same_size_does_not():
    """A step of 4 (noise sds) on motor 3 at 3 s fires within the fast mean's rise (D = 4 (1 -
    exp(-t/0.05)) less the slow mean's share: above 2.4 after about 50 ms); a ramp up to 4 over
    2 s (2/s, a gust's pace) settles at D = 2 (1.0 - 0.05) = 1.9 and never fires."""
    step = _run(_step_test(), lambda t: [0, 0, 4.0 if t >= 3.0 else 0.0, 0, 0, 0], 6.0)
    assert step is not None and step[1] == 2
    assert 3.03 < step[0] < 3.08, step
    ramp = _run(_step_test(), lambda t: [0, 0, float(np.clip(2.0 * (t - 3.0), 0.0, 4.0)), 0, 0, 0], 8.0)
    assert ramp is None
    # a smaller step, 2 noise sds, stays under the limit
    assert _run(_step_test(), lambda t: [0, 0, 2.0 if t >= 3.0 else 0.0, 0, 0, 0], 6.0) is None


def test_it_is_silent_for_slow_s_after_arming_and_after_a_break():
    """While disabled both means follow z, and for step_slow_s after it is enabled it neither fires
    nor suspects: z = 4 from the start, enabled at 2 s, and a step of 4 during a break (4-4.5 s)."""
    test = _step_test()
    assert _run(test, lambda t: [0, 4.0, 0, 0, 0, 0], 5.0, enabled=lambda t: t >= 2.0) is None
    assert not test.suspects()[0]
    test = _step_test()

    def z(t):
        return [0, 0, 0, 0, 4.0 if t >= 4.2 else 0.0, 0]
    assert _run(test, z, 7.0, enabled=lambda t: not (4.0 <= t < 4.5)) is None
    # the same step with no break fires on motor 5
    hit = _run(_step_test(), z, 7.0)
    assert hit is not None and hit[1] == 4 and hit[0] < 4.3


def test_white_noise_does_not_fire_and_suspicion_freezes_below_the_limit():
    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, 1.0, (5000, 6))
    test = _step_test()
    fired, change = [], []
    for k in range(5000):
        fired.append(test.step(DT, noise[k][None, :], np.array([True]))[0][0])
        change.append(test.change[0].copy())
    assert not any(fired)
    # D's spread: a 50 ms mean of unit white noise (sd sqrt(a / (2 - a)) = 0.14, a = 1 - exp(-DT / 0.05)),
    # less the slow mean; far below the limit of 2.4
    sd = np.std(change[1000:])
    assert 0.11 < sd < 0.15 and np.max(np.abs(change)) < 1.0, sd
    half = _step_test(freeze=0.5)
    for k in range(1, 601):                        # 1.2 s enabled, then a step of 2 for 80 ms: D = 1.4
        half.step(DT, np.array([[0, 2.0 if k > 560 else 0.0, 0, 0, 0, 0]]), np.array([True]))
    assert half.suspects()[0] and half.change.max() < half.limit


def test_in_the_stage_a_suspected_step_freezes_the_learners(af):
    stage = IsolatorStage(af, _cfg([STEADY], **{"direction_test.step_limit": 2.4,
                                                 "direction_test.step_freeze_fraction": 0.5}), 1)
    d = stage.direction
    assert not d.frozen(np.array([False]))[0]
    for k in range(1, 601):                        # 1.2 s enabled, then a step of 2 on motor 4 for 80 ms: D = 1.4
        d.step_test.step(DT, np.array([[0, 0, 0, 2.0 if k > 560 else 0.0, 0, 0]]), np.array([True]))
    assert d.step_test.change.max() < d.step_test.limit      # above half the limit, below the limit
    assert d.frozen(np.array([False]))[0]
    assert d.frozen(np.array([True]))[0]


def test_the_step_test_declares_a_small_loss_the_steady_preset_misses():
    """case2_realistic, tuning seed 5, faulty trial 107: a 6.2 % loss of motor 1 at 5.91 s in a
    4.3 m/s wind (a 2.7 m/s gust). realistic_steady declares nothing by 1 s after it (its CUSUMs
    add up too little of the step before the learners take it in); realistic_step's step test
    declares motor 1 (measured in the Monte Carlo: 106 ms after the loss). Neither declares before."""
    trial, runs = fly_faulty_trial(("realistic_steady", "realistic_step"), 5, 107, lambda fault_t: fault_t + 1.0)
    fault_t = trial.fault["t_start_s"]
    assert trial.fault["motor"] == 1 and 0.05 < trial.fault["fraction"] < 0.07 and 5.9 < fault_t < 5.95
    assert isinstance(runs["realistic_step"].isolator.direction, StepDirectionTest)
    assert not isinstance(runs["realistic_steady"].isolator.direction, StepDirectionTest)
    det = {name: fdi.isolator.detector.detection_time_s[0] for name, fdi in runs.items()}
    assert not np.isfinite(det["realistic_steady"]), det
    assert fault_t < det["realistic_step"] < fault_t + 0.2, det
    assert runs["realistic_step"].isolator.latched_motor[0] == 0            # motor 1


def test_step_direction_test_fires_when_either_does(af):
    cfg = _cfg([STEADY], **{"direction_test.step_limit": 2.4})
    inner = DirectionTest(cfg.direction_test, af.mixer, 1)
    both = StepDirectionTest(inner, StepTest(cfg.direction_test, 1, af.n_motors))
    sigma = np.array([[0.01, 0.01, 0.04]])
    a = -af.mixer[:, 1] / sigma[0]
    r = 6.0 * (-af.mixer[:, 1]) / np.linalg.norm(a)     # z_1 = 6: a step the step test sees at once
    for _ in range(600):
        fired, _ = both.step(DT, np.zeros((1, 3)), sigma, True)
        assert not fired[0]
    first = None
    for k in range(100):
        fired, motor = both.step(DT, r[None, :], sigma, True)
        if fired[0]:
            first = (k, int(motor[0]))
            break
    assert first is not None and first[1] == 1
    assert inner.g[0, 1] < inner.h_s          # the CUSUM (drift 3.5, limit 0.1 s) had not fired: the step test did
