"""Online calibration of the wind-moment coefficients (RLS), and its effect in the loop."""
import numpy as np

from pifdi_estimators.calibration import MomentCoefficientRLS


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
