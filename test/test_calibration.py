"""Online calibration of the wind-moment coefficients (RLS), and its effect in the loop."""
import numpy as np

from pifdi_estimators.moment_rls import MomentCoefficientRLS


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
