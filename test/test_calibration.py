"""Online calibration of the wind-moment coefficients (RLS), and its effect in the loop."""
import numpy as np
import pytest

from pifdi_estimators.moment_rls import MomentCoefficientRLS, MomentTrimRLS


def test_rls_converges_to_the_true_coefficients_and_freezes_when_told():
    rng = np.random.default_rng(2)
    c_true = np.array([[0.12, 0.08, 0.06], [0.1, 0.1, 0.05]])
    rls = MomentCoefficientRLS(2, [0.1, 0.1, 0.05], forgetting=0.999)
    for k in range(3000):                                    # 6 s at 500 Hz
        phi = np.array([10.0, -8.0, 1.0]) + rng.normal(0, 1.5, (2, 3))
        y = c_true * phi + rng.normal(0, 0.01, (2, 3))
        rls.update(phi, y, np.array([True, True]))
    np.testing.assert_allclose(rls.C, c_true, atol=2e-3)
    assert np.all(rls.std < 2e-3)
    frozen = rls.C.copy()
    for k in range(500):                                     # a fault: y jumps, learning frozen
        phi = np.array([10.0, -8.0, 1.0]) + rng.normal(0, 1.5, (2, 3))
        rls.update(phi, c_true * phi + 0.3, np.array([False, False]))
    np.testing.assert_array_equal(rls.C, frozen)


def test_the_trim_rls_separates_an_offset_from_the_coefficient_where_the_coefficient_rls_cannot():
    """y = C phi + b: learnt with the trim, C and b come out; without it, b is read as C."""
    rng = np.random.default_rng(4)
    c_true, b_true = np.array([[0.12, 0.08, 0.0]]), np.array([[0.15, -0.2, 0.05]])
    both = MomentTrimRLS(1, [0.1, 0.1, 0.0], forgetting=0.999)
    c_only = MomentCoefficientRLS(1, [0.1, 0.1, 0.0], forgetting=0.999)
    for k in range(3000):                                    # 6 s at 500 Hz, gusty airspeed
        phi = np.array([[6.0, -4.0, 0.0]]) + rng.normal(0, 2.0, (1, 3)) * [1, 1, 0]
        y = c_true * phi + b_true + rng.normal(0, 0.01, (1, 3))
        both.update(phi, y, np.array([True]))
        c_only.update(phi, y, np.array([True]))
    np.testing.assert_allclose(both.C[0, :2], c_true[0, :2], atol=3e-3)
    np.testing.assert_allclose(both.trim_n_m, b_true, atol=0.02)
    assert np.all(np.abs(c_only.C[0, :2] - c_true[0, :2]) > 0.01)      # the offset leaks into C
    phi = np.array([[3.0, 2.0, 0.0]])
    np.testing.assert_allclose(both.predict(phi), c_true * phi + b_true, atol=0.03)
    frozen = both.theta.copy()
    both.update(phi, c_true * phi + 1.0, np.array([False]))              # frozen: nothing moves
    np.testing.assert_array_equal(both.theta, frozen)


def test_the_trim_rls_without_a_trim_prior_is_the_coefficient_rls():
    rng = np.random.default_rng(5)
    a = MomentTrimRLS(2, [0.1, 0.1, 0.05], p0_trim=0.0)
    b = MomentCoefficientRLS(2, [0.1, 0.1, 0.05])
    for k in range(500):
        phi = rng.normal(5.0, 2.0, (2, 3))
        y = 0.11 * phi + rng.normal(0, 0.01, (2, 3))
        on = rng.random(2) > 0.2
        a.update(phi, y, on)
        b.update(phi, y, on)
    np.testing.assert_allclose(a.C, b.C, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-12)
    np.testing.assert_array_equal(a.trim_n_m, 0.0)


def test_learn_trim_without_online_calibration_is_refused():
    from types import SimpleNamespace
    from pifdi_estimators.isolator.residual import make_wind_moment
    with pytest.raises(ValueError, match="learn_trim needs calibration.online"):
        make_wind_moment(SimpleNamespace(online=False, learn_trim=True), [0.1, 0.1, 0.05], 1)


def test_rls_convergence_needs_excitation_and_one_time_constant_of_data():
    rng = np.random.default_rng(3)
    rls = MomentCoefficientRLS(1, [0.1, 0.1, 0.05], forgetting=0.999)
    assert rls.min_updates == 1000
    excited, converged = rls.convergence(0.05)
    assert not excited.any() and not converged.any()                 # nothing learnt yet
    c_true = np.array([[0.12, 0.12, 0.06]])
    for k in range(1200):                        # x and y excited, no regressor on z
        phi = np.array([[10.0, -8.0, 0.0]]) + np.array([[1.0, 1.0, 0.0]]) * rng.normal(0, 1.5, (1, 3))
        rls.update(phi, c_true * phi + rng.normal(0, 0.01, (1, 3)), np.array([True]))
        if k == 10:   # excited, std already small, but too few samples to call it converged
            excited, converged = rls.convergence(0.05)
            assert excited[0, :2].all() and not converged.any()
    excited, converged = rls.convergence(0.05)
    assert excited[0].tolist() == [True, True, False]                # P of z only grew (P / lambda)
    assert converged[0].tolist() == [True, True, False]
    assert not rls.convergence(1e-4)[1].any()                        # a stricter tolerance is not met
