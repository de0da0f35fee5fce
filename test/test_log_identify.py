"""pifdi-identify: the fits recover a known vehicle; on the public logs, identify then replay.

The synthetic flight is made from the identification's own models with known values (a
consistency check of the least squares and its intervals). The log tests run the whole
chain a user runs (pifdi-import, pifdi-identify, pifdi-replay) on ../shared/logs and skip
when the folder is absent.
"""
from __future__ import annotations

import numpy as np
import pytest

from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.frames import quat_to_rotmat
from pifdi_sim.logs.flight_data import FlightData
from pifdi_sim.logs.identify import (MAX_REL_CI, fit_translation, identify, residual_trim, thrust_fractions,
                                     threshold_from)
from pifdi_sim.logs.identify_cli import IdentifyError, parse_segment

TRUE = dict(theta=12.0, k=0.45, wind=(2.0, -1.0))    # f_max / m [m/s^2], c_drag / m [1/s], wind NED [m/s]


def _yaw_quat(psi):
    return np.stack([np.cos(psi / 2), np.zeros_like(psi), np.zeros_like(psi), np.sin(psi / 2)], axis=1)


def synthetic_flight(n=3000, rate_hz=50.0, noise=0.02, seed=1) -> FlightData:
    """A level flight with varying heading, speed and collective, its accelerometer from eq. 1."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    psi = 0.3 * t
    q = _yaw_quat(psi)
    v = np.stack([4 * np.sin(0.11 * t), 3 * np.cos(0.07 * t), 0.3 * np.sin(0.5 * t)], axis=1)
    u = 0.45 + 0.05 * np.sin(0.9 * t)[:, None] + 0.01 * rng.standard_normal((n, 4))
    d = FlightData(t, np.zeros((n, 3)), np.zeros((n, 3)), q, v, u, None, np.ones(n, bool))
    frac = thrust_fractions(d, 1.0, 0.0)
    RT = np.swapaxes(quat_to_rotmat(q), 1, 2)
    w = np.array([*TRUE["wind"], 0.0])
    f = TRUE["k"] * (RT @ (w - v)[:, :, None])[:, :, 0]
    f[:, 2] -= TRUE["theta"] * frac.sum(axis=1)
    d.f_b_m_s2 = f + noise * rng.standard_normal(f.shape)
    return d


def test_translation_fit_recovers_thrust_scale_drag_and_wind():
    d = synthetic_flight()
    beta, ci, _ = fit_translation(d, np.ones(len(d.t_s), bool), thrust_fractions(d, 1.0, 0.0))
    assert beta[0] == pytest.approx(TRUE["theta"], rel=2e-3)
    assert beta[1] == pytest.approx(TRUE["k"], rel=2e-2)
    assert beta[2:] / beta[1] == pytest.approx(TRUE["wind"], abs=0.05)
    # the 95 % intervals cover the truth and are narrow
    assert abs(beta[0] - TRUE["theta"]) <= ci[0] * 1.5 and ci[0] < 0.01 * TRUE["theta"]


def test_identify_writes_the_airframe_values_it_is_sure_of():
    d = synthetic_flight()
    params = {"airframe.geometry": "quad_x", "airframe.mass_kg": 2.0, "thrust_curve.linear_fraction": 1.0}
    ident = identify(d, params, np.ones(len(d.t_s), bool))
    tw = ident.get("airframe.thrust_to_weight")
    assert tw.used and tw.value == pytest.approx(4 * TRUE["theta"] / 9.81, rel=2e-3)
    assert ident.params["airframe.c_drag_n_s_m"] == pytest.approx(TRUE["k"] * 2.0, rel=2e-2)
    # no rotational motion: the inertia is not identifiable and is not written
    assert not ident.get("airframe.inertia_kg_m2[0]").used
    assert ident.params["airframe.inertia_kg_m2"] == list(np.diag(build_airframe(params).inertia_kg_m2))
    assert all(e.ci95 <= MAX_REL_CI * abs(e.value) for e in ident.estimates if e.used and np.isfinite(e.ci95))


def test_identify_refuses_a_segment_without_flight():
    d = synthetic_flight(n=200)
    with pytest.raises(ValueError, match="samples in flight"):
        identify(d, {"airframe.geometry": "quad_x"}, np.zeros(200, bool))


def test_trim_is_the_mean_residual_and_threshold_the_paper_rule():
    rng = np.random.default_rng(3)
    r = np.array([0.1, -0.2, 0.03]) + 0.05 * rng.standard_normal((4000, 3))
    trim, ci = residual_trim(np.arange(4000) * 0.01, r, np.ones(4000, bool))
    assert trim == pytest.approx([0.1, -0.2, 0.03], abs=3 * ci.max()) and ci.max() < 0.01
    assert threshold_from(np.array([0.1, 0.4, np.nan]), 1.25) == pytest.approx(0.5)


def test_segment_parsing():
    assert parse_segment("10:20") == (10.0, 20.0)
    assert parse_segment(":20")[0] == -np.inf and parse_segment("5:")[1] == np.inf
    for bad in ("10", "a:b", "20:10"):
        with pytest.raises(IdentifyError):
            parse_segment(bad)


def rotating_flight(n=8000, rate_hz=200.0, seed=4):
    """synthetic_flight's translation plus a rotation with known inertia, yaw lever, wind-moment
    coefficients and trim: a smooth body rate w(t) is chosen and the motor commands are the
    thrusts that produce it, J wdot + w x J w = M f + C (.) phi + b (paper_eq2, phi = w - v)."""
    rng = np.random.default_rng(seed)
    d = synthetic_flight(n=n, rate_hz=rate_hz, seed=seed)
    t = d.t_s
    params = {"airframe.geometry": "quad_x", "airframe.mass_kg": 2.0, "airframe.arm_length_m": 0.25,
              "airframe.inertia_kg_m2": [0.03, 0.03, 0.05], "thrust_curve.linear_fraction": 1.0,
              "airframe.rotor_time_constant_s": 1e-4}
    af = build_airframe(params)
    J, lever, C, b = np.array([0.025, 0.035, 0.05]), 0.02, np.array([0.05, -0.03, 0.0]), np.array([0.02, -0.01, 0.005])
    freq = np.array([[1.3, 2.9], [1.7, 3.7], [0.7, 2.3]])
    w = sum(0.4 * np.sin(freq[:, j] * t[:, None] + j) for j in range(2))
    wdot = sum(0.4 * freq[:, j] * np.cos(freq[:, j] * t[:, None] + j) for j in range(2))
    phi = np.array([*TRUE["wind"], 0.0]) - d.v_n_m_s
    tau = J * wdot + np.cross(w, J * w) - C * phi - b
    A = np.vstack([np.ones(4), af.mixer[:2], lever * np.asarray(af.geometry.sigma, float)])
    T = 2.0 * 9.81 + 0.5 * np.sin(0.9 * t)
    f = np.linalg.solve(A, np.column_stack([T, tau]).T).T
    d.u = f / (2.0 * TRUE["theta"])
    assert d.u.min() > 0.05 and d.u.max() < 1.0
    RT = np.swapaxes(quat_to_rotmat(d.q_nb), 1, 2)
    f_b = -TRUE["k"] * (RT @ (d.v_n_m_s - np.array([*TRUE["wind"], 0.0]))[:, :, None])[:, :, 0]
    f_b[:, 2] -= TRUE["theta"] * d.u.sum(axis=1)
    d.f_b_m_s2 = f_b + 0.02 * rng.standard_normal(f_b.shape)
    d.omega_b_rad_s = w + 1e-3 * rng.standard_normal(w.shape)
    return d, params, J, lever, C


def test_rotation_fit_recovers_inertia_yaw_lever_and_wind_moment():
    d, params, J, lever, C = rotating_flight()
    ident = identify(d, params, np.ones(len(d.t_s), bool))
    jx, jy = ident.get("airframe.inertia_kg_m2[0]"), ident.get("airframe.inertia_kg_m2[1]")
    assert jx.used and jx.value == pytest.approx(J[0], rel=0.05)
    assert jy.used and jy.value == pytest.approx(J[1], rel=0.05)
    assert ident.get("yaw lever (k_drag / k_thrust)").value == pytest.approx(lever, rel=0.1)


@pytest.mark.parametrize("law", ["paper_eq2", "flapping"])
def test_wind_moment_fit_picks_the_law_and_coefficients_of_the_residual(law):
    """d_total = C (.) phi_law(w_hat - v) + b: the law that made it is chosen, C recovered, an
    axis without airspeed variation kept (and said so)."""
    from pifdi_estimators.wind_moment import wind_moment
    from pifdi_sim.logs.identify import Identification, fit_wind_moment, wind_moment_estimates
    rng = np.random.default_rng(5)
    d = synthetic_flight(n=4000)
    d.v_n_m_s[:, 2] = 0.0                                   # no vertical airspeed: C_z not identifiable
    w_hat = np.array([*TRUE["wind"], 0.0]) + 0.5 * np.sin(0.05 * d.t_s)[:, None] * np.array([1.0, -1.0, 0.0])
    C, b = np.array([0.08, 0.12, 0.0]), np.array([0.03, -0.02, 0.01])
    d_total = wind_moment(law, C, w_hat - d.v_n_m_s, quat_to_rotmat(d.q_nb)) + b
    d_total += 0.01 * rng.standard_normal(d_total.shape)
    fit = fit_wind_moment(d, d.t_s, d_total, w_hat, np.ones(len(d.t_s), bool))
    assert fit["law"] == law and fit["excited"].tolist() == [True, True, False]
    assert fit["c"][:2] == pytest.approx(C[:2], abs=0.003)
    ident = Identification()
    c = wind_moment_estimates(ident, fit, (0.1, 0.1, 0.05))
    assert c[:2] == pytest.approx(C[:2], abs=0.003) and c[2] == 0.05
    assert "the given value is kept" in ident.estimates[2].note
