"""Tests for pifdi_sim.plant.wind: Dryden turbulence, eq. (8) gust, WindField.

Expected turbulence statistics are computed here from the MIL-F-8785C
low-altitude formulas (in feet) independently of the implementation.
"""

import math

import numpy as np
import pytest

from pifdi_sim.plant.wind import (DiscreteGust, DrydenTurbulence, WindField, gust_direction_ned,
                            one_minus_cosine_gust, w20_from_intensity)

FT = 0.3048          # m per ft
KT = 1852.0 / 3600.0  # m/s per kt


def standard_params(h_m, w20_m_s):
    """(L_u, L_v, L_w) [m] and (sigma_u, sigma_v, sigma_w) [m/s], MIL-F-8785C low altitude."""
    h = h_m / FT
    L_w = h
    L_u = L_v = h / (0.177 + 0.000823 * h) ** 1.2
    s_w = 0.1 * w20_m_s
    s_u = s_v = s_w / (0.177 + 0.000823 * h) ** 0.4
    return np.array([L_u, L_v, L_w]) * FT, np.array([s_u, s_v, s_w])


# Short time constants keep the long samples cheap: h = 5 m, V = 20 m/s
# -> L_u = 36.6 m, tau_u = 1.83 s; L_w = 5 m, tau_w = 0.25 s.
H_M, V_M_S, W20 = 5.0, 20.0, 30.0 * KT


def measured_sigma(dt_s, batch, seed):
    """Sample std of (north, east, down) after a burn-in of 3 tau_u, pooled over batch and time."""
    L, _ = standard_params(H_M, W20)
    tau_u = L[0] / V_M_S
    turb = DrydenTurbulence(batch, dt_s, V_M_S, H_M, W20, mean_dir_rad=0.0, seed=seed)
    n_burn = int(math.ceil(3.0 * tau_u / dt_s))
    n_meas = int(math.ceil(2.0 / dt_s))
    stride = max(1, int(round(0.02 / dt_s)))
    for _ in range(n_burn):
        turb.step()
    acc = []
    for k in range(n_meas):
        y = turb.step()
        if k % stride == 0:
            acc.append(y)
    y = np.asarray(acc)                      # (T, B, 3)
    return np.sqrt(np.mean(y ** 2, axis=(0, 1))), turb


@pytest.mark.parametrize("dt_s, batch", [(0.001, 2000), (0.02, 2000)])
def test_dryden_sigma_matches_standard_at_both_dt(dt_s, batch):
    _, sigma_expected = standard_params(H_M, W20)
    sig, turb = measured_sigma(dt_s, batch, seed=12345)
    ratio = sig / sigma_expected
    print(f"dt={dt_s}: sigma ratio (u,v,w) = {np.round(ratio, 4)}")
    assert np.all(np.abs(ratio - 1.0) < 0.10), ratio
    # attribute agrees with the independent formula too
    np.testing.assert_allclose(turb.sigma_m_s, np.broadcast_to(sigma_expected, (batch, 3)), rtol=1e-12)


def test_stationary_covariance_is_exact_and_dt_independent():
    """C P_inf C^T = diag(sigma^2), and P_inf is a fixed point of the discrete step at any dt."""
    L, sigma = standard_params(H_M, W20)
    for dt in (1e-4, 1e-3, 0.02, 0.5, 5.0):   # 5 s >> tau_w = 0.25 s (Van Loan sub-stepping)
        t = DrydenTurbulence(1, dt, V_M_S, H_M, W20, seed=0)
        P = t.P_inf[0]
        Y = t.C[0] @ P @ t.C[0].T
        np.testing.assert_allclose(np.diag(Y), sigma ** 2, rtol=1e-9)
        np.testing.assert_allclose(Y - np.diag(np.diag(Y)), 0.0, atol=1e-12)
        Pn = t.Ad[0] @ P @ t.Ad[0].T + t.Sd[0] @ t.Sd[0].T
        np.testing.assert_allclose(Pn, P, rtol=1e-8, atol=1e-12 * np.abs(P).max())
        np.testing.assert_allclose(t.L_m[0], L, rtol=1e-12)
    # a step much longer than the time constants still yields the right variance
    t = DrydenTurbulence(20000, 5.0, V_M_S, H_M, W20, seed=1)
    y = np.asarray([t.step() for _ in range(5)])
    np.testing.assert_allclose(np.sqrt(np.mean(y ** 2, axis=(0, 1))), sigma, rtol=0.05)


def test_autocorrelation_time_scale():
    """u is first-order Markov: rho_u(L_u/V) = e^-1; Dryden v: rho_v(L_v/V) = e^-1/2."""
    dt, B = 0.02, 2000
    L, _ = standard_params(H_M, W20)
    tau_u = L[0] / V_M_S
    k = int(round(tau_u / dt))
    turb = DrydenTurbulence(B, dt, V_M_S, H_M, W20, mean_dir_rad=0.0, seed=7)
    n = k + 300
    y = np.asarray([turb.step() for _ in range(n)])  # (n, B, 3)

    def rho(x, lag):
        a, b = x[:-lag], x[lag:]
        return np.mean(a * b) / math.sqrt(np.mean(a ** 2) * np.mean(b ** 2))

    r_u = rho(y[:, :, 0], k)
    r_v = rho(y[:, :, 1], k)
    print(f"rho_u(L_u/V) = {r_u:.4f} (e^-1 = {math.exp(-1):.4f}); "
          f"rho_v = {r_v:.4f} (0.5 e^-1 = {0.5*math.exp(-1):.4f})")
    assert abs(r_u - math.exp(-1.0)) < 0.05
    # v (L_v = L_u at low altitude): R(xi)/sigma^2 = (1 - xi/(2L)) exp(-xi/L)
    assert abs(r_v - 0.5 * math.exp(-1.0)) < 0.05
    # short lag is strongly correlated (smooth signal), long lag is not
    assert rho(y[:, :, 0], 1) > 0.98
    assert abs(rho(y[:, :, 2], int(round(10 * L[2] / V_M_S / dt)))) < 0.05


def test_same_seed_same_sequence_and_streams_independent():
    args = (400, 0.02, V_M_S, H_M, W20)
    a = DrydenTurbulence(*args, seed=99)
    b = DrydenTurbulence(*args, seed=np.random.default_rng(99))
    c = DrydenTurbulence(*args, seed=100)
    ya = np.asarray([a.step() for _ in range(300)])
    yb = np.asarray([b.step() for _ in range(300)])
    yc = np.asarray([c.step() for _ in range(300)])
    np.testing.assert_array_equal(ya, yb)
    assert not np.allclose(ya, yc)
    # different batch elements: pooled correlation between even and odd streams ~ 0
    for comp in range(3):
        x0, x1 = ya[:, 0::2, comp].ravel(), ya[:, 1::2, comp].ravel()
        r = np.corrcoef(x0, x1)[0, 1]
        assert abs(r) < 0.1, (comp, r)
    # components of one stream are uncorrelated with each other
    flat = ya.reshape(-1, 3)
    cc = np.corrcoef(flat.T)
    assert np.all(np.abs(cc[np.triu_indices(3, 1)]) < 0.1), cc
    # streams are not copies of each other
    assert np.std(ya[:, 0, 0] - ya[:, 1, 0]) > 0.5 * np.std(ya[:, 0, 0])


def test_mean_direction_rotates_u_v_into_ned():
    args = (3, 0.02, V_M_S, H_M, W20)
    t0 = DrydenTurbulence(*args, mean_dir_rad=0.0, seed=5)
    t90 = DrydenTurbulence(*args, mean_dir_rad=math.pi / 2, seed=5)
    for _ in range(20):
        y0, y90 = t0.step(), t90.step()
        # psi = 0: u -> north, v -> east.  psi = 90 deg (blowing east): u -> east, v -> south.
        np.testing.assert_allclose(y90[:, 1], y0[:, 0], atol=1e-12)
        np.testing.assert_allclose(y90[:, 0], -y0[:, 1], atol=1e-12)
        np.testing.assert_allclose(y90[:, 2], y0[:, 2], atol=1e-12)


def test_hdbk_1797_variant_and_presets_and_clamps():
    f = DrydenTurbulence(2, 0.01, V_M_S, H_M, W20, seed=3)
    h = DrydenTurbulence(2, 0.01, V_M_S, H_M, W20, variant="mil_hdbk_1797", seed=3)
    np.testing.assert_allclose(h.L_m[:, 0], f.L_m[:, 0])
    np.testing.assert_allclose(h.L_m[:, 1:], 0.5 * f.L_m[:, 1:])   # L_u = 2 L_v, 2 L_w = h
    np.testing.assert_allclose(h.tau_s, f.tau_s)                    # 2 L_v, 2 L_w in H_v, H_w
    np.testing.assert_allclose(h.sigma_m_s, f.sigma_m_s)
    np.testing.assert_allclose(h.step(), f.step(), rtol=1e-9, atol=1e-12)

    assert w20_from_intensity("light") == pytest.approx(15 * KT)
    assert w20_from_intensity("Moderate") == pytest.approx(30 * KT)
    assert w20_from_intensity("severe") == pytest.approx(45 * KT)
    p = DrydenTurbulence.from_intensity("severe", 1, 0.01, V_M_S, H_M)
    assert p.sigma_m_s[0, 2] == pytest.approx(0.1 * 45 * KT)
    q = DrydenTurbulence(1, 0.01, V_M_S, H_M, "light")
    assert q.sigma_m_s[0, 2] == pytest.approx(0.1 * 15 * KT)

    # per-element parameters and clamps: h -> >= 10 ft, V -> >= 1 m/s
    g = DrydenTurbulence(3, 0.01, np.array([0.0, 5.0, 20.0]), np.array([0.0, 50.0, 1000.0]), W20)
    np.testing.assert_allclose(g.airspeed_used_m_s, [1.0, 5.0, 20.0])
    np.testing.assert_allclose(g.altitude_used_m, [10 * FT, 50.0, 1000 * FT])
    L10, s10 = standard_params(10 * FT, W20)
    np.testing.assert_allclose(g.L_m[0], L10)
    np.testing.assert_allclose(g.sigma_m_s[0], s10)
    np.testing.assert_allclose(g.tau_s[0], L10 / 1.0)
    assert g.step().shape == (3, 3)

    z = DrydenTurbulence(2, 0.01, V_M_S, H_M, 0.0)
    np.testing.assert_array_equal(z.step(), 0.0)


@pytest.mark.parametrize("kwargs", [
    dict(airspeed_m_s=float("nan")),
    dict(airspeed_m_s=-1.0),
    dict(altitude_m=-5.0),
    dict(altitude_m=np.array([1.0, 2.0, 3.0])),   # wrong shape for B=2
    dict(w20_m_s=-1.0),
    dict(w20_m_s="hurricane"),
    dict(variant="von_karman"),
    dict(dt_s=0.0),
    dict(dt_s=float("nan")),
    dict(batch_size=0),
    dict(mean_dir_rad=float("inf")),
])
def test_dryden_bad_input_raises(kwargs):
    base = dict(batch_size=2, dt_s=0.01, airspeed_m_s=10.0, altitude_m=20.0, w20_m_s=5.0)
    base.update(kwargs)
    with pytest.raises(ValueError):
        DrydenTurbulence(**base)


# --------------------------------------------------------------------- gusts
def test_one_minus_cosine_gust_shape_eq8():
    t0, d, vm = 5.0, 2.0, 8.0
    assert one_minus_cosine_gust(4.999, t0, d, vm) == 0.0
    assert one_minus_cosine_gust(0.0, t0, d, vm) == 0.0
    assert one_minus_cosine_gust(7.001, t0, d, vm) == 0.0
    assert one_minus_cosine_gust(100.0, t0, d, vm) == 0.0
    assert one_minus_cosine_gust(t0, t0, d, vm) == pytest.approx(0.0, abs=1e-12)
    assert one_minus_cosine_gust(t0 + d, t0, d, vm) == pytest.approx(0.0, abs=1e-12)
    assert one_minus_cosine_gust(t0 + d / 2, t0, d, vm) == pytest.approx(vm)
    assert one_minus_cosine_gust(t0 + d / 4, t0, d, vm) == pytest.approx(vm / 2)
    assert one_minus_cosine_gust(t0 + 3 * d / 4, t0, d, vm) == pytest.approx(vm / 2)
    t = np.linspace(t0 - 1, t0 + d + 1, 2001)
    v = one_minus_cosine_gust(t, t0, d, vm)
    assert v.shape == t.shape
    assert v.max() == pytest.approx(vm) and t[np.argmax(v)] == pytest.approx(t0 + d / 2)
    assert np.all(v >= 0.0) and np.all(v <= vm)
    s = np.linspace(0.0, d / 2, 101)
    np.testing.assert_allclose(one_minus_cosine_gust(t0 + d / 2 - s, t0, d, vm),
                               one_minus_cosine_gust(t0 + d / 2 + s, t0, d, vm), atol=1e-12)
    # broadcasting over parameters
    out = one_minus_cosine_gust(np.array([[6.0], [6.5]]), np.array([5.0, 6.0]), 2.0, np.array([1.0, 2.0]))
    assert out.shape == (2, 2)
    np.testing.assert_allclose(out, [[1.0, 0.0], [0.5, 2 * 0.5 * (1 - math.cos(math.pi / 2))]])


def test_one_minus_cosine_gust_bad_input():
    for args in [(1.0, 0.0, 0.0, 1.0), (1.0, 0.0, -1.0, 1.0), (1.0, 0.0, 1.0, -2.0),
                 (float("nan"), 0.0, 1.0, 1.0), (1.0, float("nan"), 1.0, 1.0)]:
        with pytest.raises(ValueError):
            one_minus_cosine_gust(*args)


def test_discrete_gust_velocity():
    dirs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    g = DiscreteGust(t_start_s=np.array([1.0, 2.0]), duration_s=2.0, magnitude_m_s=np.array([4.0, 6.0]),
                     direction=dirs)
    assert g.batch_size == 2
    np.testing.assert_allclose(g.velocity(0.5), 0.0)
    np.testing.assert_allclose(g.velocity(2.0), [[4.0, 0.0, 0.0], [0.0, 0.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(g.velocity(3.0), [[0.0, 0.0, 0.0], [0.0, 6.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(g.t_peak_s, [2.0, 3.0])
    # azimuth/elevation helper: toward east, 30 deg up -> negative NED z
    h = DiscreteGust.from_azimuth_elevation(0.0, 1.0, 2.0, math.pi / 2, math.radians(30.0))
    np.testing.assert_allclose(h.direction_ned[0], [0.0, math.cos(math.radians(30)), -0.5], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(h.velocity(0.5), axis=1), 2.0)
    np.testing.assert_allclose(gust_direction_ned(0.0), [1.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        DiscreteGust(0.0, 1.0, 1.0, [1.0, 1.0, 0.0])              # not a unit vector
    with pytest.raises(ValueError):
        DiscreteGust(0.0, -1.0, 1.0, [1.0, 0.0, 0.0])             # negative duration
    with pytest.raises(ValueError):
        DiscreteGust(0.0, 1.0, 1.0, np.ones((2, 2)))              # wrong shape
    with pytest.raises(ValueError):
        DiscreteGust(np.zeros(3), 1.0, 1.0, np.tile([1.0, 0, 0], (2, 1)))  # inconsistent B


# ---------------------------------------------------------------- wind field
def test_wind_field_sums_components():
    B, dt = 4, 0.01
    psi = np.array([0.0, 0.5, 1.0, -2.0])
    gusts = [DiscreteGust(0.1, 0.2, 3.0, [1.0, 0.0, 0.0]),
             DiscreteGust.from_azimuth_elevation(0.15, 0.1, np.arange(B, dtype=float), psi, 0.2)]
    field = WindField.with_dryden(B, dt, mean_speed_m_s=10.0, mean_dir_rad=psi, airspeed_m_s=10.0,
                                  altitude_m=20.0, w20_m_s="moderate", mean_vertical_m_s=0.5,
                                  gusts=gusts, seed=42)
    ref_turb = DrydenTurbulence(B, dt, 10.0, 20.0, w20_from_intensity("moderate"), mean_dir_rad=psi, seed=42)
    mean = np.stack([10 * np.cos(psi), 10 * np.sin(psi), 0.5 * np.ones(B)], axis=1)
    for k in range(1, 40):
        t = k * dt
        total = field.step(t)
        c = field.components()
        turb = ref_turb.step()
        gust = gusts[0].velocity(t) + gusts[1].velocity(t)
        np.testing.assert_allclose(c.mean, mean, atol=1e-12)
        np.testing.assert_allclose(c.turbulence, turb, atol=1e-12)
        np.testing.assert_allclose(c.gust, gust, atol=1e-12)
        np.testing.assert_allclose(total, mean + turb + gust, atol=1e-12)
        np.testing.assert_allclose(c.total, total)
    # without turbulence: deterministic mean + gust
    f2 = WindField(1, mean_speed_m_s=5.0, mean_dir_rad=math.pi, gusts=[DiscreteGust(1.0, 2.0, 4.0, [0, 0, 1.0])])
    np.testing.assert_allclose(f2.step(2.0), [[-5.0, 0.0, 4.0]], atol=1e-12)
    np.testing.assert_allclose(f2.components().turbulence, 0.0)


def test_wind_field_bad_input_raises():
    turb = DrydenTurbulence(2, 0.01, 10.0, 20.0, 5.0)
    bad = [
        dict(batch_size=2, mean_speed_m_s=-1.0),
        dict(batch_size=2, mean_speed_m_s=float("nan")),
        dict(batch_size=2, mean_dir_rad=np.zeros(3)),
        dict(batch_size=2, mean_vertical_m_s=float("inf")),
        dict(batch_size=3, turbulence=turb),                    # batch mismatch
        dict(batch_size=2, mean_dir_rad=1.0, turbulence=turb),  # frame mismatch
        dict(batch_size=2, turbulence="dryden"),
        dict(batch_size=2, gusts=[DiscreteGust(np.zeros(3), 1.0, 1.0, [1.0, 0, 0])]),
        dict(batch_size=2, gusts=["gust"]),
        dict(batch_size=-1),
    ]
    for kw in bad:
        with pytest.raises(ValueError):
            WindField(**kw)
    f = WindField(2, 1.0)
    with pytest.raises(RuntimeError):
        f.components()
    with pytest.raises(ValueError):
        f.step(float("nan"))
    with pytest.raises(ValueError):
        WindField.with_dryden(1, 0.01, 1.0, 0.0, 5.0, 10.0, "extreme")
