"""Airframe model: geometry presets as data, the mixer of eq. (5), allocation, params."""
import numpy as np
import pytest

from pifdi_estimators.airframe import build_airframe, build_mixer, get_geometry, load_geometries
from pifdi_estimators.params import ParameterError, load_params
from pifdi_sim.config_paths import default_param_files
from pifdi_sim.plant.truth import truth_airframe

PRESETS = ("hexa_x", "paper_eq5", "quad_x", "octo_x")

# ArduPilot AP_MotorsMatrix Hexa-X table (AP_MotorsHexa): add_motor(angle_deg, yaw_factor),
# roll factor = cos(angle + 90 deg), pitch factor = cos(angle), CW yaw factor -1, CCW +1.
ARDUPILOT_HEXA_X = [(90, -1), (-90, +1), (-30, -1), (150, +1), (30, +1), (-150, -1)]


@pytest.fixture(scope="module")
def params():
    return load_params(default_param_files())


def test_hexa_x_columns_equal_ardupilot_table(params):
    af = build_airframe(params)
    assert af.geometry.name == "hexa_x"
    L, kappa = af.arm_length_m, af.yaw_lever_m
    for i, (ang, yaw) in enumerate(ARDUPILOT_HEXA_X):
        roll = np.cos(np.deg2rad(ang + 90.0))
        pitch = np.cos(np.deg2rad(ang))
        np.testing.assert_allclose(af.mixer[:, i], [L * roll, L * pitch, kappa * yaw], atol=1e-12,
                                   err_msg=f"motor {i + 1}")
    # motor 1 (right arm): a thrust loss acts along -m_1 = +roll, i.e. the roll axis (paper text)
    assert abs(af.mixer[0, 0]) == pytest.approx(L) and abs(af.mixer[1, 0]) < 1e-12


def test_paper_eq5_columns_follow_the_equation(params):
    geom = get_geometry("paper_eq5")
    M = build_mixer(geom, 0.25, 0.1)
    for i in range(6):
        beta = i * np.pi / 3
        np.testing.assert_allclose(M[:, i], [-0.25 * np.sin(beta), 0.25 * np.cos(beta), geom.sigma[i] * 0.1],
                                   atol=1e-12)
    # motor 1 on the nose: its column is a pure pitch moment (the contradiction of the notes)
    assert abs(M[0, 0]) < 1e-12 and M[1, 0] == pytest.approx(0.25)


@pytest.mark.parametrize("preset", PRESETS)
def test_every_preset_is_a_balanced_full_rank_geometry(params, preset):
    p = dict(params, **{"airframe.geometry": preset})
    af = build_airframe(p)
    N = af.n_motors
    assert af.mixer.shape == (3, N) and af.allocation.shape == (4, N)
    assert np.linalg.matrix_rank(af.allocation) == 4
    assert af.geometry.sigma.sum() == 0            # as many CW as CCW rotors
    f = af.allocation_pinv @ np.array([af.mass_kg * af.gravity_m_s2, 0, 0, 0])
    np.testing.assert_allclose(f, af.hover_thrust_n, rtol=1e-12)   # hover: equal thrusts
    np.testing.assert_allclose(af.mixer @ f, 0.0, atol=1e-12)


def test_truth_airframe_has_the_inertia_mismatch(params):
    nominal, truth = build_airframe(params), truth_airframe(params)
    np.testing.assert_allclose(truth.inertia_kg_m2, 1.1 * nominal.inertia_kg_m2)
    np.testing.assert_allclose(truth.mixer, nominal.mixer)     # same geometry, one builder
    assert truth.f_max_n == pytest.approx(2.0 * 2.0 * 9.81 / 6)  # thrust-to-weight 2


def test_unknown_preset_and_bad_values_name_the_parameter(params):
    with pytest.raises(ParameterError, match="airframe.geometry.*unknown geometry preset 'hexa_plus'"):
        build_airframe(dict(params, **{"airframe.geometry": "hexa_plus"}))
    with pytest.raises(ParameterError, match="airframe.mass_kg.*> 0"):
        build_airframe(dict(params, **{"airframe.mass_kg": -2.0}))
    with pytest.raises(ParameterError, match="airframe.inertia_kg_m2"):
        build_airframe(dict(params, **{"airframe.inertia_kg_m2": [0.02, 0.02]}))
    with pytest.raises(ParameterError, match="airframe.wind_moment_law"):
        build_airframe(dict(params, **{"airframe.wind_moment_law": "magic"}))


def test_params_loader_merges_wildcard_and_node_sections(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    a: {b: 1.0, c: 2}\n"
                 "my_node:\n  ros__parameters:\n    a: {b: 5.0}\n")
    assert load_params([f]) == {"a.b": 1.0, "a.c": 2}
    assert load_params([f], "my_node") == {"a.b": 5.0, "a.c": 2}
    assert load_params([f], "/my_node")["a.b"] == 5.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("node: {x: 1}\n")
    with pytest.raises(ParameterError, match="ros__parameters"):
        load_params([bad])


def test_geometry_file_is_data():
    presets = load_geometries()
    assert set(PRESETS) <= set(presets)
    assert presets["octo_x"].n_motors == 8 and presets["quad_x"].n_motors == 4
