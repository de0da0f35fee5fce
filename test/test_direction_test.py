"""Issue 16 part 3: the direction test, a CUSUM along each motor's loss signature."""
import numpy as np
import pytest

from detector_helpers import DT, make_cfg as _cfg
from pifdi_estimators.isolator.direction_test import DirectionTest, NoDirectionTest, make_direction_test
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
