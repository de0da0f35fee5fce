"""A truth world that is not the model (issue 16): each imperfection of the truth plant and the
sensors does what it declares, the defaults change nothing, case2_realistic draws within its
ranges, and pifdi-robustness runs."""
import json

import numpy as np
import pytest

from pifdi_estimators.params import ParameterError
from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
from pifdi_sim.experiments.scenario import TrialSpec
from pifdi_sim.plant.actuators import Actuators
from pifdi_sim.plant.dynamics import MultirotorPlant
from pifdi_sim.plant.sensor_errors import rotation_matrices
from pifdi_sim.plant.simulation import Simulation, merged_params
from pifdi_sim.plant.variation import PER_TRIAL, TrialValues, TruthVariation
from pifdi_sim.schema import SIM_SCHEMA


@pytest.fixture(scope="module")
def params():
    return merged_params()


def _trial(overrides=None, speed=0.0, seed=7):
    return TrialSpec(seed=seed, mean_speed_m_s=speed, mean_dir_rad=0.4, turbulence=False, w20_m_s=0.0,
                     altitude_m=10.0, overrides=dict(overrides or {}))


def _run(params, trials, n=300):
    """n IMU samples of a batch: the estimators' inputs and the truth, stacked (K, B, ...)."""
    sim = Simulation(params, trials)
    out = {k: [] for k in ("omega", "accel", "f_cmd", "f_n", "p", "q")}
    for _ in range(n):
        s = sim.step()
        for k, v in (("omega", s.fdi.omega_b_rad_s), ("accel", s.fdi.f_b_m_s2), ("f_cmd", s.fdi.f_cmd_n),
                     ("f_n", s.f_n), ("p", s.p_n_m), ("q", s.fdi.q_nb)):
            out[k].append(np.array(v, copy=True))
    return sim, {k: np.asarray(v) for k, v in out.items()}


NEUTRAL = {n: SIM_SCHEMA[n].default for n in PER_TRIAL
           if n not in ("sensors.gyro_noise_rad_s", "sensors.accel_noise_m_s2", "sensors.velocity_noise_m_s",
                        "sensors.attitude_noise_rad")}


# ------------------------------------------------------------------ defaults change nothing
def test_with_no_imperfection_there_is_no_component(params):
    sim = Simulation(params, [_trial(), _trial(speed=8.0)])
    assert sim.variation is None and sim.sensor_errors is None and sim.actuators is None


def test_every_imperfection_at_its_neutral_value_gives_the_same_numbers(params):
    """Trials that carry every per-trial parameter at its default give the very numbers of
    trials that carry none (the per-trial columns hold the same values)."""
    plain = _run(params, [_trial(speed=6.0), _trial(speed=12.0, seed=8)], 200)[1]
    sim, neutral = _run(params, [_trial(NEUTRAL, speed=6.0), _trial(NEUTRAL, speed=12.0, seed=8)], 200)
    assert sim.variation is not None                    # the scales were given per trial: the array path ran
    for k in plain:
        np.testing.assert_array_equal(plain[k], neutral[k], err_msg=k)


def test_a_trial_without_imperfections_is_unchanged_beside_one_with_them(params):
    imperfect = {"truth.motor_latency_s": 0.004, "truth.thrust_scale": [1.04, 0.97, 1, 1, 1, 1],
                 "truth.cog_offset_m": [0.01, -0.005], "truth.mass_scale": 1.03, "truth.throttle_resolution": 0.001,
                 "sensors.accel_vibration_m_s2": [0.3, 0.3, 0.3], "sensors.gyro_bias_walk_rad_s_sqrt_s": 0.001,
                 "sensors.accel_misalignment_rad": [0.01, 0.0, 0.0]}
    base = _run(params, [_trial(speed=6.0), _trial(speed=6.0, seed=8)], 200)[1]
    sim, mixed = _run(params, [_trial(speed=6.0), _trial(imperfect, speed=6.0, seed=8)], 200)
    assert sim.variation is not None and sim.sensor_errors is not None and sim.actuators is not None
    for k in base:
        np.testing.assert_array_equal(base[k][:, 0], mixed[k][:, 0], err_msg=k)
        assert not np.array_equal(base[k][:, 1], mixed[k][:, 1]), k


# ------------------------------------------------------------------ sensors
def test_an_accelerometer_bias_and_its_random_walk_show_in_the_imu_output(params):
    b, walk = np.array([0.1, -0.1, 0.2]), 0.02
    base = _run(params, [_trial()], 500)[1]
    sim, biased = _run(params, [_trial({"sensors.accel_bias_m_s2": list(b),
                                        "sensors.accel_bias_walk_m_s2_sqrt_s": walk})], 500)
    d = biased["accel"][:, 0] - base["accel"][:, 0]      # the same noise draws: the errors alone
    np.testing.assert_allclose(d[0], b, atol=1e-12)      # the walk starts at 0
    steps = np.diff(d, axis=0)
    assert steps.std() == pytest.approx(walk * np.sqrt(sim.dt_imu_s), rel=0.08)
    np.testing.assert_array_equal(biased["omega"], base["omega"])    # the controller does not use the accelerometer


def test_scale_factor_and_misalignment_multiply_the_truth():
    R = rotation_matrices(np.array([[0.0, 0.0, np.pi / 2], [0.0, 0.0, 0.0], [0.01, -0.02, 0.005]]))
    np.testing.assert_allclose(R[0] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_array_equal(R[1], np.eye(3))
    np.testing.assert_allclose(R[2] @ R[2].T, np.eye(3), atol=1e-15)
    from pifdi_sim.plant.sensor_errors import SensorErrors

    vals = TrialValues({"sensors.accel_scale_error": [0.01, -0.02, 0.0],
                        "sensors.gyro_misalignment_rad": [0.0, 0.0, 0.01]}, [_trial()], 6)
    se = SensorErrors.build(vals, 1e-5, 0.002, lambda: None)
    w, f = se.apply(np.array([[1.0, 0.0, 0.0]]), np.array([[1.0, 2.0, -9.8]]), np.full((1, 6), 3.0))
    np.testing.assert_allclose(f, [[1.01, 1.96, -9.8]], rtol=1e-15)
    # the gyro triad turned +0.01 rad about z reads a body x rate partly on its -y axis
    np.testing.assert_allclose(w, [[np.cos(0.01), -np.sin(0.01), 0.0]], atol=1e-15)


def test_the_vibration_line_is_at_the_mean_rotor_speed(params):
    A = np.array([0.5, 0.3, 0.2])
    base = _run(params, [_trial()], 500)[1]
    sim, vib = _run(params, [_trial({"sensors.accel_vibration_m_s2": list(A)})], 500)
    d = vib["accel"][:, 0] - base["accel"][:, 0]
    np.testing.assert_allclose(np.abs(d).max(axis=0), A, rtol=2e-3)
    rotor_hz = np.sqrt(base["f_n"][:, 0] / sim.af_truth.k_thrust_n_s2).mean() / (2 * np.pi)
    spec = np.abs(np.fft.rfft(d[:, 0]))
    freq = np.fft.rfftfreq(d.shape[0], sim.dt_imu_s)
    assert abs(freq[np.argmax(spec)] - rotor_hz) < 2 * (freq[1] - freq[0])
    assert 80.0 < rotor_hz < 100.0                         # ~91 Hz in hover (k_thrust 1e-5 N s^2)


def test_per_trial_noise_and_bias_are_that_trials_own(params):
    base = _run(params, [_trial(), _trial(seed=8)], 300)[1]
    noisy = _run(params, [_trial(), _trial({"sensors.gyro_noise_rad_s": 0.012}, seed=8)], 300)[1]
    np.testing.assert_array_equal(noisy["omega"][:, 0], base["omega"][:, 0])
    ratio = np.std(np.diff(noisy["omega"][:, 1], axis=0)) / np.std(np.diff(base["omega"][:, 1], axis=0))
    assert 3.0 < ratio < 4.5          # 4x the default 0.003 rad/s, less the controller's share of the rates


# ------------------------------------------------------------------ actuators
def test_latency_delays_the_command_by_whole_integration_steps():
    f0, f1 = np.full((2, 6), 3.0), np.full((2, 6), 4.0)
    act = Actuators(np.array([0, 5]), None, None, 6.54, substeps=2, f_target0=f0)
    got = []
    for k in range(6):
        act.push(f0 if k < 2 else f1)           # the step is issued at sample 2 (sub-step 4)
        got += [act.command(j)[:, 0].copy() for j in range(2)]
    got = np.array(got)
    np.testing.assert_array_equal(got[:, 0], [3, 3, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4])     # no latency
    np.testing.assert_array_equal(got[:, 1], [3, 3, 3, 3, 3, 3, 3, 3, 3, 4, 4, 4])     # 5 steps later


def test_latency_in_the_simulation_delays_what_the_rotors_follow(params):
    sim, out = _run(params, [_trial({"truth.motor_latency_s": 0.01}, speed=5.0)], 50)
    assert sim.actuators.delay.tolist() == [10]
    act = sim.actuators        # the rotors now follow the command of 5 IMU samples ago
    np.testing.assert_array_equal(act.command(0), out["f_cmd"][-1 - 5])


def test_thrust_coefficients_change_the_motors_thrust(params):
    k = np.array([1.05, 0.95, 1.0, 1.0, 1.0, 1.0])
    sim, out = _run(params, [_trial({"truth.thrust_scale": list(k)})], 500)
    ratio = out["f_n"][250:, 0] / out["f_cmd"][250:, 0]          # rotor lag 20 ms: settled hover
    np.testing.assert_allclose(ratio.mean(axis=0), k, rtol=2e-3)
    # the trim starts the rotors at the thrusts that hover, and the commands at f / k
    fresh = Simulation(params, [_trial({"truth.thrust_scale": list(k)})])
    np.testing.assert_allclose(fresh.plant.state.f_n[0] / fresh.f_cmd[0], k, rtol=1e-12)
    np.testing.assert_allclose(fresh.controller.f_cmd_prev[0], fresh.f_cmd[0], rtol=1e-15)


def test_pwm_quantisation_puts_the_throttle_on_its_steps():
    act = Actuators(np.zeros(1, int), np.array([[0.001]]), None, 6.54, 2, np.full((1, 6), 3.0))
    f = np.array([[3.2712, 3.3, 0.7, 6.54, 0.0, 5.123456]])
    u = np.sqrt(act.target(f) / 6.54) / 0.001
    np.testing.assert_allclose(u, np.rint(u), atol=1e-9)
    assert np.abs(act.target(f) - f).max() < 2 * 6.54 * 0.001       # at most one step of throttle


# ------------------------------------------------------------------ truth plant
@pytest.fixture(scope="module")
def varied(params):
    vals = TrialValues(params, [_trial({"truth.cog_offset_m": [0.01, -0.02], "truth.mass_scale": 1.05,
                                        "truth.rotor_time_constant_scale": [2, 1, 1, 1, 1, 0.75],
                                        "truth.c_moment_scale": 1.3, "truth.c_drag_scale": 0.7}), _trial()], 6)
    from pifdi_sim.plant.truth import truth_airframe
    from pifdi_estimators.airframe import build_airframe
    af = truth_airframe(params)
    return af, TruthVariation.build(vals, build_airframe(params), params)


def test_cog_offset_mass_and_rotor_lags_enter_the_dynamics(varied):
    af, var = varied
    plant = MultirotorPlant(af, 2, var)
    f = np.full((2, 6), af.hover_thrust_n)
    f_cmd = f + 1.0
    dx = plant.derivatives(plant.state.x, f_cmd, np.zeros((2, 3)), 1.0, 0.0)
    T, J = f.sum(axis=1), np.diag(af.inertia_kg_m2)
    np.testing.assert_allclose(dx[0, 10:13], [T[0] * -0.02 / J[0], -T[0] * 0.01 / J[1], 0.0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dx[0, 5], af.gravity_m_s2 - T[0] / (1.05 * 2.0), rtol=1e-12)
    np.testing.assert_allclose(dx[0, 13:], 1.0 / (0.02 * np.array([2, 1, 1, 1, 1, 0.75])), rtol=1e-12)
    np.testing.assert_allclose(dx[1], np.r_[np.zeros(13), np.full(6, 1.0 / 0.02)], atol=1e-9)   # the other trial


def test_the_fast_step_gives_the_generic_derivatives_numbers_with_a_variation(varied):
    af, var = varied
    rng = np.random.default_rng(3)
    fast, ref = MultirotorPlant(af, 2, var), MultirotorPlant(af, 2, var)
    x = fast.state.x
    x[:, 3:6], x[:, 10:13] = rng.standard_normal((2, 3)), rng.standard_normal((2, 3))
    ref.state = fast.state.copy()
    h = 0.001
    for _ in range(20):
        f, wind = af.hover_thrust_n + rng.standard_normal((2, 6)), 5.0 * rng.standard_normal((2, 3))
        fast.step(h, f, wind)
        d, x0 = ref.derivatives, ref.state.x
        k1 = d(x0, f, wind, None, None)
        k2 = d(x0 + (h / 2) * k1, f, wind, None, None)
        k3 = d(x0 + (h / 2) * k2, f, wind, None, None)
        k4 = d(x0 + h * k3, f, wind, None, None)
        x1 = x0 + (h / 6) * (k1 + 2 * (k2 + k3) + k4)
        x1[:, 6:10] /= np.linalg.norm(x1[:, 6:10], axis=1, keepdims=True)
        ref.state.x = x1
        np.testing.assert_allclose(fast.state.x, ref.state.x, rtol=1e-12, atol=1e-12)


def test_the_trim_balances_cog_mass_drag_c_moment_and_thrust_coefficients(params):
    ov = {"truth.cog_offset_m": [0.01, 0.008], "truth.mass_scale": 1.05, "truth.c_drag_scale": 1.3,
          "truth.c_moment_scale": 0.7, "truth.thrust_scale": [1.05, 0.95, 1.02, 0.98, 1.0, 1.0]}
    sim = Simulation(params, [_trial(ov, speed=8.0)])
    target = sim.actuators.hist[0]            # what the rotors follow before the first command: the trim's thrusts
    dx = sim.plant.derivatives(sim.plant.state.x, target, sim.wind.mean_ned_m_s, None, None)
    np.testing.assert_allclose(dx[:, 3:6], 0.0, atol=1e-9)       # no acceleration
    np.testing.assert_allclose(dx[:, 10:], 0.0, atol=1e-9)       # no angular acceleration, rotors settled


def test_bad_per_trial_values_are_refused_clearly(params):
    with pytest.raises(ParameterError, match="cannot be given per trial.*did you mean 'truth.mass_scale'"):
        Simulation(params, [_trial({"truth.mass_scal": 1.1})])
    with pytest.raises(ParameterError, match="expected 1 or 6 values"):
        Simulation(params, [_trial({"truth.thrust_scale": [1.0, 1.0]})])
    with pytest.raises(ParameterError, match="truth.motor_latency_s"):
        Simulation(params, [_trial({"truth.motor_latency_s": -0.01})])


# ------------------------------------------------------------------ the scenario
def test_case2_realistic_draws_case2s_trials_and_the_imperfections_within_their_ranges():
    sc, c2 = McScenario.load("case2_realistic"), McScenario.load("case2")
    trials = make_trials(sc, 21, 80, True, 6, hover_thrust_n=3.27) + make_trials(sc, 21, 80, False, 6)
    base = make_trials(c2, 21, 80, True, 6, hover_thrust_n=3.27) + make_trials(c2, 21, 80, False, 6)
    for t, b in zip(trials, base):
        assert (t.mean_speed_m_s, t.fault, t.gusts, t.seed) == (b.mean_speed_m_s, b.fault, b.gusts, b.seed)
    col = {n: np.array([t.overrides[n] for t in trials]) for n in trials[0].overrides}
    ranges = {"sensors.accel_bias_m_s2": (-0.2, 0.2), "sensors.gyro_bias_rad_s": (-0.005, 0.005),
              "sensors.accel_noise_m_s2": (0.05, 0.3), "sensors.gyro_noise_rad_s": (0.003, 0.015),
              "sensors.accel_vibration_m_s2": (0.0, 0.5), "sensors.accel_scale_error": (-0.01, 0.01),
              "sensors.accel_misalignment_rad": (-np.deg2rad(1), np.deg2rad(1)), "truth.thrust_scale": (0.95, 1.05),
              "truth.rotor_time_constant_scale": (0.75, 2.0), "truth.cog_offset_m": (-0.01, 0.01),
              "truth.mass_scale": (0.95, 1.05), "truth.c_drag_scale": (0.7, 1.3), "truth.c_moment_scale": (0.7, 1.3),
              "truth.motor_latency_s": (0.0, 0.01)}
    for n, (lo, hi) in ranges.items():
        v = col[n]
        assert v.min() >= lo and v.max() <= hi, n
        assert v.max() - v.min() > 0.8 * (hi - lo), n           # the draws span the range
    assert col["truth.thrust_scale"].shape == (160, 6) and col["truth.cog_offset_m"].shape == (160, 2)
    assert set(col["sensors.accel_bias_walk_m_s2_sqrt_s"]) == {0.002}
    assert set(col["truth.throttle_resolution"]) == {0.001}


def test_a_group_alone_and_at_twice_its_range_draws_the_same_numbers_scaled():
    sc = McScenario.load("case2_realistic")
    full = make_trials(sc, 21, 5, True, 6, hover_thrust_n=3.27)
    alone = make_trials(sc.with_imperfections(["rotor_lags"], 2.0), 21, 5, True, 6, hover_thrust_n=3.27)
    for f, a in zip(full, alone):
        assert set(a.overrides) == {"truth.rotor_time_constant_scale"}
        np.testing.assert_allclose(np.array(a.overrides["truth.rotor_time_constant_scale"]) - 1.0,
                                   2.0 * (np.array(f.overrides["truth.rotor_time_constant_scale"]) - 1.0), rtol=1e-12)
    assert make_trials(sc.with_imperfections([]), 21, 1, False, 6)[0].overrides == {}
    with pytest.raises(ValueError, match="unknown imperfection group"):
        sc.with_imperfections(["wobble"])


def test_a_bad_imperfections_section_is_refused(tmp_path):
    from pathlib import Path
    text = Path(McScenario.load("case2").path).read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text + "imperfections:\n  g:\n    truth.inertia_scale: {uniform: [0.9, 1.1]}\n")
    with pytest.raises(ValueError, match="not a per-trial parameter"):
        McScenario.load(str(bad))
    bad.write_text(text + "imperfections:\n  g:\n    truth.mass_scale: {uniform: [1.1, 0.9]}\n")
    with pytest.raises(ValueError, match="lo <= hi"):
        McScenario.load(str(bad))


# ------------------------------------------------------------------ pifdi-robustness
def test_pifdi_robustness_quick_writes_its_table_json_and_figure(tmp_path, capsys):
    from pifdi_sim.experiments.robustness import main
    assert main(["--quick", "--workers", "1", "--out", str(tmp_path), "--quiet"]) == 0
    rep = json.loads((tmp_path / "robustness.json").read_text())
    assert [r["row"] for r in rep["rows"]] == ["today's world (none)", "accel_bias 1x", "combined 1x"]
    assert set(rep["presets"]) == {"paper-faithful", "robust"}
    for r in rep["rows"]:
        for res in r["results"].values():
            assert res["n_faulty"] == 1 and res["n_fault_free"] == 1
    md = (tmp_path / "robustness.md").read_text()
    assert "| combined 1x |" in md and "robust: false alarms fault-free" in md
    assert (tmp_path / "robustness.png").stat().st_size > 10_000
    assert "| accel_bias 1x |" in capsys.readouterr().out


@pytest.mark.parametrize("argv, msg", [(["--groups", "wobble"], "unknown imperfection group"),
                                       (["--scenario", "case2"], "has no imperfections"),
                                       (["--preset", "x"], "LABEL=FILE"),
                                       (["--scales", "1,a"], "--scales expects numbers")])
def test_pifdi_robustness_refuses_bad_arguments_with_exit_code_2(tmp_path, caplog, argv, msg):
    from pifdi_sim.experiments.robustness import main
    assert main([*argv, "--quick", "--out", str(tmp_path)]) == 2
    assert msg in caplog.text
