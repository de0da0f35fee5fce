"""Estimators: wind EKF (filterpy vs batched twin, convergence), DOB step response,
isolation for every motor of every geometry, severity, detector, bad input."""
import numpy as np
import pytest

from pifdi_estimators._checks import InputError
from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.detection import ThresholdDetector
from pifdi_estimators.dob import DisturbanceObserver
from pifdi_estimators.frames import euler_to_quat, quat_to_rotmat
from pifdi_estimators.isolation import isolate, isolation_scores, severity
from pifdi_estimators.params import default_param_files, load_params
from pifdi_estimators.pipeline import FdiConfig, FdiPipeline, FdiSample
from pifdi_estimators.wind_ekf import WindEKF

K_DRAG = 0.5 / 2.0   # C_drag / m of Table 1 [1/s]


def _ekf(backend, B, bw=50.0):
    return WindEKF(B, c_drag_n_s_m=0.5, mass_kg=2.0, dt_nominal_s=0.002, bandwidth_rad_s=bw,
                   accel_noise_m_s2=0.05, initial_std_m_s=5.0, backend=backend)


def _body_measurement(rng, wind_xy, v, q):
    """Synthetic IMU a_x, a_y for wind (B,2), velocity (B,3), attitude (B,4) (the body_xy model)."""
    R = quat_to_rotmat(q)
    RT = np.swapaxes(R, 1, 2)
    w = np.concatenate([wind_xy, np.zeros((wind_xy.shape[0], 1))], axis=1)
    z = K_DRAG * (RT @ (w - v)[:, :, None])[:, :2, 0] + 0.05 * rng.standard_normal((wind_xy.shape[0], 2))
    H = K_DRAG * RT[:, :2, :2]
    off = -K_DRAG * (RT[:, :2, :] @ v[:, :, None])[:, :, 0]
    return z, off, H


def test_vectorized_ekf_matches_filterpy_to_1e9():
    rng = np.random.default_rng(3)
    B = 5
    a, b = _ekf("filterpy", B), _ekf("vectorized", B)
    wind = rng.normal(0, 5, (B, 2))
    for k in range(600):
        v = rng.normal(0, 1, (B, 3))
        q = euler_to_quat(*rng.normal(0, 0.3, (3, B)))
        z, off, H = _body_measurement(rng, wind, v, q)
        dt = 0.002 * (1 + 0.2 * rng.random())       # stamps need not be regular
        xa, xb = a.step(dt, z, off, H), b.step(dt, z, off, H)
    np.testing.assert_allclose(xb, xa, atol=1e-9, rtol=0)
    np.testing.assert_allclose(b.P, a.P, atol=1e-9, rtol=0)


@pytest.mark.parametrize("backend", ["filterpy", "vectorized"])
def test_ekf_converges_to_a_constant_wind_within_0p1_s(backend):
    """From x = 0, and again after a 6 m/s step of the wind, the estimate settles to within
    10 % of the change in 5 / bandwidth = 0.1 s (bandwidth 50 rad/s, config/fdi.yaml)."""
    rng = np.random.default_rng(7)
    ekf = _ekf(backend, 1)
    v = np.array([[0.5, -0.2, 0.1]])
    q = euler_to_quat(np.array([0.1]), np.array([-0.2]), np.array([0.3]))

    def run(wind, n):
        errs = []
        for _ in range(n):
            z, off, H = _body_measurement(rng, wind, v, q)
            errs.append(np.linalg.norm(ekf.step(0.002, z, off, H) - wind))
        return np.array(errs)

    e1 = run(np.array([[6.0, -4.0]]), 250)            # 0.5 s from x = 0 (7.2 m/s away)
    assert e1[50:].max() < 0.72
    e2 = run(np.array([[6.0, 2.0]]), 250)             # wind steps by 6 m/s
    assert e2[0] > 3.0                                 # the step is really seen as an error first
    assert e2[50:].max() < 0.6                         # settled (10 % of the step) after 0.1 s
    assert e2[125:].mean() < 0.08                      # and then only noise is left


def test_dob_recovers_a_step_torque_with_its_q_filter_time_constant():
    J = np.diag([0.02, 0.02, 0.04])
    tau_q, dt = 0.02, 0.002
    dob = DisturbanceObserver(1, J, tau_q)
    d = np.array([0.12, -0.06, 0.03])
    u = np.array([0.01, 0.02, -0.01])       # known control torque
    w = np.array([0.1, -0.05, 0.02])
    t, t_step, out = 0.0, 0.2, []
    h = dt / 50
    for k in range(300):
        dob.step(dt, w[None], u[None])
        out.append((t, dob.d_total[0].copy()))
        for _ in range(50):                  # fine integration of J w_dot + w x J w = u + d
            dist = d if t >= t_step else np.zeros(3)
            w = w + h * np.linalg.solve(J, u + dist - np.cross(w, J @ w))
            t += h
    ts = np.array([o[0] for o in out])
    ds = np.array([o[1] for o in out])
    pre = ds[(ts > 0.1) & (ts < t_step)]
    np.testing.assert_allclose(pre, 0.0, atol=2e-4)     # no disturbance, no estimate
    k_tau = int(np.argmin(np.abs(ts - (t_step + tau_q))))
    np.testing.assert_allclose(ds[k_tau], d * (1 - np.exp(-1)), rtol=0.05)   # 63 % after tau_q
    np.testing.assert_allclose(ds[-1], d, rtol=0.01)                         # then all of it


@pytest.mark.parametrize("preset", ["hexa_x", "paper_eq5", "quad_x", "octo_x"])
def test_isolation_picks_the_right_motor_for_every_motor(preset):
    af = build_airframe(dict(load_params(default_param_files()), **{"airframe.geometry": preset}))
    rng = np.random.default_rng(11)
    N = af.n_motors
    for i in range(N):
        loss = 0.6 + 0.4 * rng.random()                          # N
        d = -loss * af.mixer[:, i] + rng.normal(0, 0.003, 3)      # eq. 5: a loss acts along -m_i
        s = isolation_scores(d[None], af.mixer)
        assert isolate(s)[0] == i, (preset, i, s)
        assert s[0, i] > 0.95
        f_cmd = np.full((1, N), 4.0)
        sev_n, frac = severity(d[None], af.mixer, np.array([i]), f_cmd)
        assert sev_n[0] == pytest.approx(loss, rel=0.06)
        assert frac[0] == pytest.approx(loss / 4.0, rel=0.06)


def test_opposite_motors_are_mirror_images_on_hexa_x():
    """Hexa-X pairs (1,2), (3,4), (5,6) sit 180 deg apart with opposite spins: m_2 = -m_1, so a
    loss on one looks like a gain on the other (isolation is sound under loss-only faults)."""
    af = build_airframe(load_params(default_param_files()))
    for a, b in ((0, 1), (2, 3), (4, 5)):
        np.testing.assert_allclose(af.mixer[:, b], -af.mixer[:, a], atol=1e-12)
        s = isolation_scores((-af.mixer[:, a])[None], af.mixer)[0]
        assert s[a] == pytest.approx(1.0) and s[b] == pytest.approx(-1.0)


def test_detector_declares_after_debounce_and_latches():
    det = ThresholdDetector(2, 0.1, debounce_samples=3)
    seq = [[0.2, 0.05], [0.05, 0.2], [0.2, 0.2], [0.2, 0.2], [0.2, 0.2], [0.0, 0.0]]
    new_at = []
    for k, r in enumerate(seq):
        new = det.step(float(k), np.array(r))
        new_at.append(new.copy())
    assert det.detected.tolist() == [True, True]
    assert det.detection_time_s.tolist() == [4.0, 3.0]      # 3 consecutive samples above
    assert sum(n[0] for n in new_at) == 1                    # declared once, then latched


def _sample(t, B=1, **over):
    s = dict(omega_b_rad_s=np.zeros((B, 3)), f_b_m_s2=np.tile([0, 0, -9.81], (B, 1)),
             q_nb=np.tile([1.0, 0, 0, 0], (B, 1)), v_n_m_s=np.zeros((B, 3)), f_cmd_n=np.full((B, 6), 3.27))
    s.update(over)
    return FdiSample(t, **s)


@pytest.fixture(scope="module")
def pipeline_parts():
    p = load_params(default_param_files())
    return build_airframe(p), FdiConfig.from_params(p)


@pytest.mark.parametrize("field, value, msg", [
    ("omega_b_rad_s", np.array([[np.nan, 0, 0]]), "omega_b_rad_s: contains NaN"),
    ("f_b_m_s2", np.array([[0, np.inf, -9.8]]), "f_b_m_s2: contains NaN or infinite"),
    ("q_nb", np.zeros((1, 3)), r"q_nb: expected shape \(1, 4\)"),
    ("f_cmd_n", np.zeros((1, 4)), r"f_cmd_n: expected shape \(1, 6\)"),
])
def test_bad_input_to_the_core_raises_a_clear_error(pipeline_parts, field, value, msg):
    af, cfg = pipeline_parts
    fdi = FdiPipeline(af, cfg, 1)
    fdi.step(_sample(0.0))
    with pytest.raises(InputError, match=msg):
        fdi.step(_sample(0.002, **{field: value}))


def test_out_of_order_stamps_raise(pipeline_parts):
    af, cfg = pipeline_parts
    fdi = FdiPipeline(af, cfg, 1)
    fdi.step(_sample(1.0))
    with pytest.raises(InputError, match="stamp"):
        fdi.step(_sample(0.998))


def test_invalid_estimator_parameters_are_refused():
    from pifdi_estimators.params import ParameterError
    p = load_params(default_param_files())
    with pytest.raises(ParameterError, match="dob.tau_s"):
        FdiConfig.from_params(dict(p, **{"dob.tau_s": -1.0}))
    with pytest.raises(ParameterError, match="wind_ekf.backend"):
        FdiConfig.from_params(dict(p, **{"wind_ekf.backend": "gpu"}))
    with pytest.raises(ParameterError, match="detector.debounce_samples"):
        FdiConfig.from_params(dict(p, **{"detector.debounce_samples": 0}))
    with pytest.raises(ParameterError, match="detector.threshold_n_m"):
        FdiConfig.from_params(dict(p, **{"detector.threshold_n_m": float("nan")}))


def test_the_filterpy_backend_starts_without_scipy_stats_and_leaves_filterpy_whole():
    """In a fresh interpreter (a node's start-up): building a filterpy EKF imports filterpy
    without scipy.stats (0.5-1 s), the EKF's logpdf still works (imported on its first
    call), and a later ``import filterpy.stats`` is the real module."""
    import subprocess
    import sys
    code = (
        "import sys, numpy as np\n"
        "from pifdi_estimators.wind_ekf import WindEKF\n"
        "WindEKF(1, c_drag_n_s_m=0.3, mass_kg=1.5, dt_nominal_s=0.002, backend='filterpy')\n"
        "assert 'filterpy.kalman' in sys.modules and 'scipy.stats' not in sys.modules, 'scipy.stats imported'\n"
        "import filterpy.kalman.EKF as m\n"
        "import filterpy.stats as real\n"
        "assert real.__file__.endswith('stats/__init__.py'), real\n"
        "x = np.array([0.1]); mu = np.array([0.0]); cov = np.eye(1)\n"
        "assert m.logpdf(x, mu, cov) == real.logpdf(x, mu, cov)\n"
        "assert abs(m.logpdf(x, mu, cov) - (-0.5 * np.log(2 * np.pi) - 0.005)) < 1e-12\n"
        "print('ok')\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stdout + p.stderr
