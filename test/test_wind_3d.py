"""The robust preset's 3-D wind (``wind_ekf.measurement: body_3d``), its vertical freeze,
the weighted least-squares severity and the yaw-corrected thrust deficit of the sign test."""
import numpy as np
import pytest

from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.frames import euler_to_quat, quat_to_rotmat
from pifdi_estimators.isolation import severity, severity_projection
from pifdi_estimators.pipeline import FdiConfig, IsolatorStage, WindStage
from pifdi_estimators.wind_ekf import WindEKF
from pifdi_sim.plant.simulation import merged_params

K_DRAG = 0.5 / 2.0   # C_drag / m [1/s]
T_N = 19.62          # hover thrust [N]


def _imu(rng, wind_n, v_n, q, thrust_n, noise=0.05):
    """Specific force FRD [m/s^2] of eq. 1 with a 3-D wind: k R^T (w - v) + [0, 0, -T/m]."""
    RT = np.swapaxes(quat_to_rotmat(q), 1, 2)
    f = K_DRAG * (RT @ (wind_n - v_n)[:, :, None])[:, :, 0]
    f[:, 2] -= thrust_n / 2.0
    return f + noise * rng.standard_normal(f.shape)


def test_3d_ekf_filterpy_and_vectorized_agree_to_1e9_with_and_without_freeze():
    rng = np.random.default_rng(5)
    B = 4
    kw = dict(c_drag_n_s_m=0.5, mass_kg=2.0, dt_nominal_s=0.002, bandwidth_rad_s=50.0, accel_noise_m_s2=0.05,
              initial_std_m_s=5.0, dim=3, vertical_bandwidth_rad_s=10.0)
    a, b = WindEKF(B, backend="filterpy", **kw), WindEKF(B, backend="vectorized", **kw)
    wind = rng.normal(0, 4, (B, 3))
    for k in range(400):
        q = euler_to_quat(*rng.normal(0, 0.3, (3, B)))
        v = rng.normal(0, 1, (B, 3))
        RT = np.swapaxes(quat_to_rotmat(q), 1, 2)
        H = K_DRAG * RT
        off = -K_DRAG * (RT @ v[:, :, None])[:, :, 0]
        off[:, 2] -= T_N / 2.0
        z = _imu(rng, wind, v, q, T_N)
        frozen = np.array([False, k > 200, True, False])
        xa, xb = a.step(0.002, z, off, H, frozen), b.step(0.002, z, off, H, frozen)
    np.testing.assert_allclose(xb, xa, atol=1e-9, rtol=0)
    np.testing.assert_allclose(b.P, a.P, atol=1e-9, rtol=0)


@pytest.fixture
def stage():
    p = merged_params(["config/presets/robust.yaml"], {"wind_ekf.backend": "vectorized"})
    cfg = FdiConfig.from_params(p)
    assert cfg.wind_ekf.measurement == "body_3d"
    af = build_airframe(p)
    return WindStage(af, cfg, 1), af


def _run(stage, af, rng, wind, n, t0, thrust_n, frozen=False, lost_n=None):
    q = euler_to_quat(np.array([0.15]), np.array([-0.25]), np.array([0.4]))    # tilted, as in strong wind
    v = np.array([[0.3, -0.1, 0.05]])
    wrench = np.array([[T_N, 0.0, 0.0, 0.0]])        # commanded thrust; the truth may differ (a fault)
    out = []
    for k in range(n):
        f_b = _imu(rng, wind, v, q, thrust_n)
        w_est, d_wind = stage.step(t0 + 0.002 * k, f_b, q, v, wrench, fault_declared=np.array([frozen]),
                                   lost_thrust_n=None if lost_n is None else np.array([lost_n]))
        out.append(w_est[0].copy())
    return np.array(out), d_wind


def test_3d_stage_tracks_a_vertical_wind_that_the_paper_measurement_ignores(stage):
    st, af = stage
    rng = np.random.default_rng(1)
    wind = np.array([[8.0, -3.0, 2.0]])                 # 2 m/s downdraft (NED z down)
    est, d_wind = _run(st, af, rng, wind, 1000, 0.0, T_N)
    err = np.abs(est[-250:] - wind[0]).max(axis=0)
    assert err[2] < 0.3 and err[:2].max() < 0.2, err
    # the wind moment uses the full air-relative wind (paper_eq2 law: C (.) v_rel, all axes)
    v_rel = wind[0] - np.array([0.3, -0.1, 0.05])
    np.testing.assert_allclose(d_wind[0], af.c_moment_n_s * v_rel, atol=0.03)


def test_vertical_channel_is_frozen_while_a_fault_is_declared(stage):
    """A 2 N thrust loss with no updraft: unfrozen, the filter reads it as 4 m/s of vertical
    wind (T/c_drag); frozen, the vertical estimate stays put and the horizontal one is intact."""
    st, af = stage
    rng = np.random.default_rng(2)
    wind = np.array([[5.0, 1.0, 0.0]])
    est0, _ = _run(st, af, rng, wind, 500, 0.0, T_N)
    w_z_before = est0[-1, 2]
    frozen, _ = _run(st, af, rng, wind, 500, 1.0, T_N - 2.0, frozen=True)
    assert abs(frozen[-1, 2] - w_z_before) < 0.05      # moves only through its correlation with x, y
    assert np.abs(frozen[-100:, :2] - wind[0, :2]).max() < 0.2
    st.reset()
    _run(st, af, rng, wind, 500, 0.0, T_N)
    loose, _ = _run(st, af, rng, wind, 500, 1.0, T_N - 2.0, frozen=False)
    assert abs(loose[-1, 2] - w_z_before) > 2.5        # the loss leaks into the vertical wind


def test_weighted_projection_severity_is_unbiased_where_the_norm_is_not():
    af = build_airframe(merged_params())
    rng = np.random.default_rng(4)
    B, dF = 4000, 0.4
    d = -dF * af.mixer[:, 2][None] + rng.normal(0, 0.03, (B, 3))          # a 0.4 N loss on motor 3 + noise
    idx = np.full(B, 2)
    norm_n, _ = severity(d, af.mixer, idx)
    proj_n, _ = severity_projection(d, af.mixer, idx, weights=[1.0, 1.0, 0.25])
    assert abs(proj_n.mean() - dF) < 0.01
    assert norm_n.mean() - dF > 0.02                    # eq. 7's norm adds the noise's length


def test_sign_test_takes_the_vertical_wind_error_out_of_the_thrust_deficit():
    """Loss of 1 N on motor 1 while the vertical wind estimate is 3 m/s too high (error
    e = truth - estimate = -3 m/s): the raw deficit (1 N + c_drag e = -0.5 N) says "gain on
    motor 2"; the yaw residual's extra C_z e shows the error, and the corrected deficit says
    "loss on motor 1"."""
    p = merged_params(["config/presets/robust.yaml"], {"detector.arm_time_s": 0.0, "isolation.severity_delay_s": 0.0})
    af = build_airframe(p)
    cfg = FdiConfig.from_params(p)
    e_m_s = -3.0
    d = (-1.0 * af.mixer[:, 0] + np.array([0.0, 0.0, af.c_moment_n_s[2] * e_m_s]))[None]
    deficit = np.array([1.0 + af.c_drag_n_s_m * e_m_s])
    iso = IsolatorStage(af, cfg, 1, threshold_n_m=0.05)
    for k in range(50):
        out = iso.step(0.002 * k, d, np.zeros((1, 3)), np.full((1, 6), 3.27), airspeed_m_s=np.array([5.0]),
                       thrust_deficit_n=deficit)
    assert iso.deficit_sev[0] == pytest.approx(-0.5)
    assert iso.deficit_corrected(np.array([0]))[0] == pytest.approx(1.0, abs=1e-9)
    assert out.motor_idx[0] == 0 and out.fault_kind[0] == 1
    assert out.severity_n[0] == pytest.approx(1.0, abs=0.05)


def test_with_the_isolators_loss_the_vertical_channel_keeps_tracking(stage):
    """Declared 2 N loss, and the isolator's size of it: the thrust model is corrected, the
    vertical channel is not frozen and follows a 1.5 m/s downdraft that starts after the fault."""
    st, af = stage
    rng = np.random.default_rng(3)
    _run(st, af, rng, np.array([[5.0, 1.0, 0.0]]), 500, 0.0, T_N)
    est, _ = _run(st, af, rng, np.array([[5.0, 1.0, 1.5]]), 500, 1.0, T_N - 2.0, frozen=True, lost_n=2.0)
    assert np.abs(est[-100:, 2] - 1.5).max() < 0.3
    assert np.abs(est[-100:, :2] - [5.0, 1.0]).max() < 0.2
