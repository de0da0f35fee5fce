"""Rigid-body plant: hover equilibrium, RK4 order, conservation, trim, faults."""
import numpy as np
import pytest

from pifdi_estimators.frames import quat_to_rotmat
from pifdi_estimators.params import load_params
from pifdi_sim.config_paths import default_param_files
from pifdi_sim.plant.dynamics import MultirotorPlant
from pifdi_sim.plant.faults import FaultSet
from pifdi_sim.plant.truth import truth_airframe


@pytest.fixture(scope="module")
def airframe():
    return truth_airframe(load_params(default_param_files()))


def test_hover_is_an_equilibrium(airframe):
    plant = MultirotorPlant(airframe, 1)
    f = np.full((1, 6), airframe.hover_thrust_n)
    dx = plant.derivatives(plant.state.x, f, np.zeros((1, 3)), 1.0, 0.0)
    np.testing.assert_allclose(dx, 0.0, atol=1e-12)
    for _ in range(1000):
        plant.step(0.001, f, np.zeros((1, 3)))
    np.testing.assert_allclose(plant.state.p_n_m, 0.0, atol=1e-9)
    np.testing.assert_allclose(plant.state.omega_b_rad_s, 0.0, atol=1e-12)


def _run(airframe, dt, T=0.4):
    plant = MultirotorPlant(airframe, 1)
    st = plant.state
    st.omega_b_rad_s[:] = [0.8, -0.5, 0.3]
    st.v_n_m_s[:] = [1.0, -2.0, 0.5]
    f_cmd = np.array([[3.0, 3.6, 2.9, 3.4, 3.1, 3.5]])
    wind = np.array([[6.0, -3.0, 0.5]])
    for _ in range(int(round(T / dt))):
        plant.step(dt, f_cmd, wind)
    return plant.state.x.copy()


def test_rk4_global_error_is_fourth_order(airframe):
    ref = _run(airframe, 0.4 / 3200)
    errs = [np.abs(_run(airframe, dt) - ref).max() for dt in (0.02, 0.01, 0.005)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    # halving dt divides the global error by 2^4 = 16 for a 4th-order method
    assert all(11.0 < r < 22.0 for r in ratios), (errs, ratios)


def test_torque_free_rotation_conserves_angular_momentum(airframe):
    af = airframe.with_changes(c_drag_n_s_m=0.0, c_moment_n_s=np.zeros(3),
                               inertia_kg_m2=np.diag([0.02, 0.03, 0.045]))
    plant = MultirotorPlant(af, 1)
    plant.state.f_n[:] = 0.0
    plant.state.omega_b_rad_s[:] = [3.0, 0.2, 2.0]
    J = af.inertia_kg_m2

    def momentum():
        R = quat_to_rotmat(plant.state.q_nb)[0]
        w = plant.state.omega_b_rad_s[0]
        return R @ J @ w, 0.5 * w @ J @ w

    H0, E0 = momentum()
    zero = np.zeros((1, 6))
    for _ in range(2000):
        plant.step(0.001, zero, np.zeros((1, 3)))
    H1, E1 = momentum()
    assert np.linalg.norm(plant.state.omega_b_rad_s[0] - [3.0, 0.2, 2.0]) > 0.1   # it did tumble
    np.testing.assert_allclose(H1, H0, atol=1e-8)
    assert E1 == pytest.approx(E0, rel=1e-8)


def test_rotor_lag_is_first_order(airframe):
    plant = MultirotorPlant(airframe, 1)
    plant.state.f_n[:] = 0.0
    cmd = np.full((1, 6), 4.0)
    tau = airframe.rotor_tau_s
    for _ in range(int(round(tau / 0.001))):
        plant.step(0.001, cmd, np.zeros((1, 3)))
    np.testing.assert_allclose(plant.state.f_n, 4.0 * (1 - np.exp(-1)), rtol=1e-6)


def test_faults_scale_and_bias_the_produced_thrust():
    fs = FaultSet.build([{"mode": "partial_loss", "motor": 2, "fraction": 0.25, "t_start_s": 1.0},
                         {"mode": "complete_failure", "motor": 6, "t_start_s": 0.0},
                         {"mode": "thrust_bias", "motor": 1, "bias_n": -0.5, "t_start_s": 0.5},
                         {"mode": "none"}], 6)
    s, b = fs.apply(0.9, 6)
    assert s[0, 1] == 1.0 and s[1, 5] == 0.0 and b[2, 0] == -0.5
    s, b = fs.apply(1.0, 6)
    assert s[0, 1] == pytest.approx(0.75) and np.all(s[3] == 1.0) and np.all(b[3] == 0.0)
    f = MultirotorPlant.effective_thrust(np.full((4, 6), 3.0), s, b)
    assert f[0, 1] == pytest.approx(2.25) and f[1, 5] == 0.0 and f[2, 0] == pytest.approx(2.5)


@pytest.mark.parametrize("spec, msg", [
    ({"mode": "partial_loss", "motor": 1, "fraction": -0.2, "t_start_s": 1.0}, r"within \[0, 1\]"),
    ({"mode": "partial_loss", "motor": 1, "fraction": 1.5, "t_start_s": 1.0}, r"within \[0, 1\]"),
    ({"mode": "partial_loss", "motor": 7, "fraction": 0.2, "t_start_s": 1.0}, "motor must be an integer in 1..6"),
    ({"mode": "explode", "motor": 1}, "unknown mode"),
    ({"mode": "thrust_bias", "motor": 1, "bias_n": float("nan")}, "bias_n must be finite"),
])
def test_bad_fault_specs_raise_clear_errors(spec, msg):
    with pytest.raises(ValueError, match=msg):
        FaultSet.build([spec], 6)


@pytest.mark.parametrize("B", [1, 3, 150])
def test_fast_rk4_step_gives_the_numbers_of_the_generic_derivatives(airframe, B):
    """step() runs on the component-major state; it must reproduce, bit for bit, RK4 on
    derivatives() (the documented equations), with and without active faults."""
    rng = np.random.default_rng(B)
    fast, ref = MultirotorPlant(airframe, B), MultirotorPlant(airframe, B)
    x = fast.state.x
    x[:, 3:6], x[:, 10:13] = rng.standard_normal((B, 3)), rng.standard_normal((B, 3))
    q = rng.standard_normal((B, 4))
    x[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    ref.state = fast.state.copy()
    h = 0.001
    for k in range(60):
        f = airframe.hover_thrust_n + rng.standard_normal((B, 6))
        wind = 5.0 * rng.standard_normal((B, 3))
        scale, bias = ((None, None), (1 - 0.3 * rng.random((B, 6)), 0.1 * rng.standard_normal((B, 6))),
                       (1.0, 0.0))[k % 3]
        fast.step(h, f, wind, scale, bias)
        x0, d = ref.state.x, ref.derivatives
        k1 = d(x0, f, wind, scale, bias)
        k2 = d(x0 + (h / 2) * k1, f, wind, scale, bias)
        k3 = d(x0 + (h / 2) * k2, f, wind, scale, bias)
        k4 = d(x0 + h * k3, f, wind, scale, bias)
        x1 = x0 + (h / 6) * (k1 + 2 * (k2 + k3) + k4)
        x1[:, 6:10] /= np.linalg.norm(x1[:, 6:10], axis=1, keepdims=True)
        ref.state.x = x1
        np.testing.assert_array_equal(fast.state.x, ref.state.x)
