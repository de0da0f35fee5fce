"""pifdi-import on the public logs of ../shared/logs (skipped, saying why, when absent).

What is checked on real logs: message counts and rates, the geometry and motor order
chosen from the log's parameters, normalised commands within [0, 1], the SITL
passthrough injection found at the README's times, the log's events, the params file
validating, and the bag's frames read back the way the estimators read them.
"""
from pathlib import Path

import numpy as np
import pytest

from pifdi_sim.logs import importer
from pifdi_sim.logs.common import LogImportError
from pifdi_sim.logs.passthrough import find_passthrough, rebuild_command

LOGS = Path(__file__).resolve().parents[1].parent / "shared" / "logs"
SITL = LOGS / "ardupilot_sitl"
REAL = LOGS / "ardupilot_real_quad"
PX4 = LOGS / "px4_rflymad"


def need(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"public log {path} not found (the logs live outside the repository in ../shared/logs)")
    return path


@pytest.fixture(scope="module")
def hexa1(tmp_path_factory):
    """hexa-x_m1.bin imported once: (Imported, bag, params file, message count)."""
    log = need(SITL / "hexa-x_m1.bin")
    out = tmp_path_factory.mktemp("hexa1")
    imp = importer.import_log(log)
    bag, params = out / "hexa1", out / "hexa1_vehicle.yaml"
    n = importer.write_outputs(imp, bag, params)
    return imp, bag, params, n


def test_hexa_log_counts_rates_geometry_and_order(hexa1):
    imp, _, _, _ = hexa1
    log, cmap = imp.log, imp.cmap
    r = log.rates_hz()
    assert len(log.imu_t_us) == 883 and r["imu"] == pytest.approx(25.0, abs=0.1)
    assert len(log.vel_t_us) == 354 and r["velocity"] == pytest.approx(10.0, abs=0.05)
    assert len(log.out_t_us) == 354 and r["outputs"] == pytest.approx(10.0, abs=0.05)
    assert log.sources == {"imu": "IMU[I=0]", "attitude": "XKQ[C=0]", "velocity": "XKF1[C=0]", "outputs": "RCOU",
                           "battery": "BAT"}
    assert cmap.geometry == "hexa_cw_x"                 # FRAME_CLASS 2, FRAME_TYPE 14
    assert cmap.channels == [0, 1, 2, 3, 4, 5]          # SERVOn_FUNCTION 33..38
    assert (cmap.pwm_min[0], cmap.pwm_max[0]) == (1000.0, 2000.0)
    assert cmap.linear_fraction == pytest.approx(0.35, abs=1e-6)   # 1 - MOT_THST_EXPO 0.65
    assert imp.u.shape == (354, 6) and imp.u.min() >= 0.0 and imp.u.max() <= 1.0
    hover = imp.u[(log.out_t_us > 78.8e6) & (log.out_t_us < 79.0e6)]
    assert np.ptp(hover) < 0.01 and 0.55 < hover.mean() < 0.65     # six equal commands in steady flight


def test_hexa_cw_x_preset_is_arducopters_layout():
    from pifdi_estimators.airframe import get_geometry
    g = get_geometry("hexa_cw_x")
    np.testing.assert_allclose(np.rad2deg(g.azimuth_rad), [30.0, 90.0, 150.0, -150.0, -90.0, -30.0])
    assert g.sigma.tolist() == [1.0, -1.0, 1.0, -1.0, 1.0, -1.0]   # CCW, CW, ... from motor 1


def test_every_ardupilot_frame_preset_is_a_layout_of_its_class():
    """Each FRAME_CLASS / FRAME_TYPE preset: the class's motor count, arms evenly spaced, half
    the rotors each way; the X-like quad orders (X, BF_X, DJI_X, CW_X) the same rotors as
    QUAD/X renumbered; H, PLUSREV and BF_X_REV their base layout with every spin reversed;
    a balanced mixer (no net moment at equal thrusts)."""
    from pifdi_estimators.airframe import build_airframe, get_geometry
    from pifdi_sim.logs.vehicle import AP_FRAMES
    count = {1: 4, 2: 6, 3: 8}

    def rotors(name):
        g = get_geometry(name)
        return sorted(zip(np.round(np.rad2deg(g.azimuth_rad) % 360, 6), g.sigma))

    for (c, t), name in AP_FRAMES.items():
        g = get_geometry(name)
        assert len(g.sigma) == count[c], name
        assert sorted(np.round(np.rad2deg(g.azimuth_rad) % 360 - np.rad2deg(g.azimuth_rad[0]) % 360, 6) % 360) == \
            pytest.approx(np.arange(count[c]) * 360.0 / count[c]), name
        assert g.sigma.sum() == 0, name
        af = build_airframe({"airframe.geometry": name})
        np.testing.assert_allclose(af.mixer.sum(axis=1), 0.0, atol=1e-12, err_msg=name)
    for name in ("quad_bf_x", "quad_dji_x", "quad_cw_x"):
        assert rotors(name) == rotors("quad_x"), name
    for rev, base in (("quad_h", "quad_x"), ("quad_plusrev", "quad_plus"), ("quad_bf_x_rev", "quad_bf_x")):
        a, b = get_geometry(rev), get_geometry(base)
        np.testing.assert_allclose(a.azimuth_rad, b.azimuth_rad)
        assert (a.sigma == -b.sigma).all(), rev
    assert rotors("octo_dji_x") == rotors("octo_cw_x") and rotors("hexa_dji_x") == rotors("hexa_cw_x")


def test_hexa_passthrough_found_at_the_readme_time_and_rebuilt(hexa1):
    imp, _, _, _ = hexa1
    assert len(imp.passthrough) == 1
    pt = imp.passthrough[0]
    assert (pt.motor, pt.channel, pt.t_off_us) == (1, 1, None)
    assert pt.t_on_us * 1e-6 == pytest.approx(79.847, abs=0.1)
    logged = imp.cmap.normalize(imp.log.outputs)[:, 0]
    after = imp.log.out_t_us > 81.0e6                   # the motor is off (1000 PWM) in the log ...
    assert np.all(logged[after] == 0.0)
    assert np.median(imp.u[after, 0]) > 0.5             # ... while the mixer asks for more
    before = imp.log.out_t_us < pt.t_on_us
    assert np.array_equal(imp.u[before, 0], logged[before])
    assert any("passthrough: SERVO1_FUNCTION set to 1" in s and "motor 1" in s for s in imp.lines)


def test_hexa_events_hold_the_thrust_loss_message(hexa1):
    imp, _, _, _ = hexa1
    texts = {(round(t * 1e-6, 3), src, text) for t, _, src, text in imp.log.events}
    assert (83.564, "MSG", "Potential Thrust Loss (1)") in texts
    assert (83.564, "ERR", "THRUST_LOSS_CHECK code 1") in texts
    assert (79.847, "PARM", "SERVO1_FUNCTION set to 1") in texts
    assert any(src == "MODE" and "GUIDED" in text for _, src, text in texts)


def test_hexa_bag_topics_counts_and_frames(hexa1):
    from pifdi_estimators.ros.conversions import imu_from_msg, stamp_ns, velocity_ned_from_odom
    from pifdi_sim.graph.bags import bag_run_info, bag_topics, decode_bag
    imp, bag, _, n = hexa1
    assert bag_topics(bag) == {"/imu": "sensor_msgs/msg/Imu", "/odom": "nav_msgs/msg/Odometry",
                               "/motor_commands": "pifdi_msgs/msg/MotorCommands",
                               "/log_events": "diagnostic_msgs/msg/DiagnosticArray",
                               "/battery": "sensor_msgs/msg/BatteryState"}
    msgs = decode_bag(bag)
    assert {t: len(v) for t, v in msgs.items()} == {"/imu": 883, "/odom": 354, "/motor_commands": 354,
                                                    "/log_events": 26, "/battery": 354}
    assert n == 883 + 354 + 354 + 26 + 354
    assert stamp_ns(msgs["/imu"][0].header.stamp) == imp.log.imu_t_us[0] * 1000      # the log's own stamps
    _, f, q = imu_from_msg(msgs["/imu"][0])
    assert f[0, 2] == pytest.approx(-9.81, abs=0.05)    # on the ground: specific force -g along FRD z
    assert np.linalg.norm(q) == pytest.approx(1.0)
    k = 200
    v = velocity_ned_from_odom(msgs["/odom"][k])       # body-frame twist, rotated back as wind_ekf does
    np.testing.assert_allclose(v[0], imp.log.vel_ned[k], atol=1e-6)
    assert list(msgs["/motor_commands"][0].normalized) == pytest.approx(list(imp.u[0]))
    assert bag_run_info(bag)["params"]["airframe.geometry"] == "hexa_cw_x"


def test_hexa_params_file_validates_with_the_replay_options(hexa1):
    from pifdi_estimators.params import load_params
    from pifdi_sim.parameters import validate_file
    imp, _, params_file, _ = hexa1
    validate_file(str(params_file))
    p = load_params([params_file])
    assert p["airframe.geometry"] == "hexa_cw_x"
    assert (p["command_source"], p["motor_command_units"], p["sync_mode"]) == ("motors", "normalized", "latest")
    assert 0.1 < p["sync_max_age_s"] <= 0.2             # the 10 Hz odometry and commands
    assert p["fdi.rate_hz"] == pytest.approx(25.0, abs=0.1)
    assert p["thrust_curve.linear_fraction"] == pytest.approx(0.35)
    assert p["airframe.mass_kg"] == 3.0 and p["airframe.arm_length_m"] == 0.35     # stated guesses
    assert set(imp.guessed) == {"airframe.mass_kg", "airframe.arm_length_m", "airframe.inertia_kg_m2"}
    assert imp.guess_source == "ardupilot_sitl"         # SIM_* parameters: ArduPilot SITL's default copter
    assert 1.5 < p["airframe.thrust_to_weight"] < 3.0


def test_hexa_m5_and_quad_passthrough_times():
    for name, motor, t_on, geometry in (("hexa-x_m5.bin", 5, 72.951, "hexa_cw_x"),
                                        ("quad-x_m1.bin", 1, 70.768, "quad_x")):
        imp = importer.import_log(need(SITL / name))
        assert imp.cmap.geometry == geometry
        assert [p.motor for p in imp.passthrough] == [motor]
        assert imp.passthrough[0].t_on_us * 1e-6 == pytest.approx(t_on, abs=0.1)
        assert any(f"Potential Thrust Loss ({motor})" in e[3] for e in imp.log.events)
        assert imp.u.min() >= 0.0 and imp.u.max() <= 1.0


def test_real_quad_uses_rc3_range_when_mot_pwm_is_zero():
    imp = importer.import_log(need(REAL / "hover_good_1.bin"))
    c = imp.cmap
    assert c.geometry == "quad_x" and c.channels == [0, 1, 2, 3]
    assert (c.pwm_min[0], c.pwm_max[0]) == (999.0, 2000.0)
    assert (c.spin_min, c.spin_max) == pytest.approx((0.15, 0.95))
    assert imp.passthrough == []
    assert imp.log.rates_hz()["outputs"] == pytest.approx(9.8, abs=0.1)
    assert any("RC3_MIN/MAX" in s for s in c.notes)


def test_px4_log_rates_order_and_events(tmp_path):
    imp = importer.import_log(need(PX4 / "TestCase_1_1000000000.ulg"))
    log, c = imp.log, imp.cmap
    r = log.rates_hz()
    assert r["imu"] == pytest.approx(250.0, abs=1.0) and len(log.imu_t_us) > 5900
    assert r["attitude"] == pytest.approx(20.0, abs=1.0) and r["outputs"] == pytest.approx(10.0, abs=0.1)
    assert c.geometry == "quad_x" and c.channels == [0, 1, 2, 3]   # no CA_ROTOR*: PX4's quad-X order
    assert c.kind == "pwm" and c.linear_fraction == 1.0           # 1 - THR_MDL_FAC (0)
    assert imp.u.min() >= 0.0 and imp.u.max() <= 1.0
    texts = [(t * 1e-6, text) for t, _, _, text in log.events]
    assert any("Takeoff detected" in x for _, x in texts)
    inj = [t for t, x in texts if x.startswith("fault injection: index=1000000000")]
    assert inj and inj[0] == pytest.approx(34.25, abs=0.05)
    params = tmp_path / "px4_vehicle.yaml"
    importer.write_outputs(imp, tmp_path / "px4", params)
    from pifdi_sim.parameters import validate_file
    validate_file(str(params))


def test_vehicle_file_replaces_the_guesses(tmp_path):
    own = tmp_path / "mine.yaml"
    own.write_text("/**:\n  ros__parameters:\n    airframe:\n      mass_kg: 2.5\n      arm_length_m: 0.3\n")
    imp = importer.import_log(need(REAL / "hover_good_1.bin"), own)
    assert imp.params["airframe.mass_kg"] == 2.5 and imp.params["airframe.arm_length_m"] == 0.3
    assert imp.guessed == ["airframe.inertia_kg_m2"]
    assert imp.guess_source == "generic" and imp.params["airframe.inertia_kg_m2"] == [0.02, 0.02, 0.04]


# ------------------------------------------------------------------ errors: one line, exit 2
def test_unsupported_file_is_one_line_exit_2(tmp_path, capsys):
    f = tmp_path / "flight.tlog"
    f.write_bytes(b"\xfe\x09not a dataflash log")
    assert importer.main([str(f), "-o", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "not an ArduPilot DataFlash (.bin) or PX4 ULog (.ulg) log" in err


def test_missing_message_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    from pifdi_sim.logs import ardupilot
    real = ardupilot._collect

    def without_rcou(path):
        rows = real(path)
        rows["RCOU"] = []
        return rows
    monkeypatch.setattr(ardupilot, "_collect", without_rcou)
    assert importer.main([str(need(REAL / "hover_good_1.bin")), "-o", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no RCOU messages (motor outputs)" in err


def test_unsupported_frame_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    from pifdi_sim.logs import ardupilot
    real = ardupilot._params

    def v_frame(parm):
        params, changes = real(parm)
        params["FRAME_TYPE"] = 2.0                      # QUAD/V: no preset (its yaw factors are not +-1)
        return params, changes
    monkeypatch.setattr(ardupilot, "_params", v_frame)
    assert importer.main([str(need(REAL / "hover_good_1.bin")), "-o", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "frame QUAD/V (FRAME_CLASS 1, FRAME_TYPE 2) is not supported" in err


def test_existing_bag_is_refused_without_force(hexa1, capsys):
    _, bag, _, _ = hexa1
    assert importer.main([str(need(SITL / "hexa-x_m1.bin")), "-o", str(bag)]) == 2
    assert "exists (use --force" in capsys.readouterr().err


# ------------------------------------------------------------------ the rebuild, on synthetic commands
@pytest.mark.parametrize("geometry", ["hexa_cw_x", "quad_x", "octo_x"])
def test_rebuild_recovers_a_mixer_command_from_the_other_motors(geometry):
    from pifdi_estimators.airframe import build_airframe
    alloc = build_airframe({"airframe.geometry": geometry}).allocation
    p = np.linalg.pinv(alloc)
    rng = np.random.default_rng(3)
    n = 50
    n_m = alloc.shape[1]                                # w: collective [N] and moments [N m]; yaw steady
    w = np.column_stack([np.full(n, 0.5 * n_m), rng.normal(0, 0.01, (n, 2)), np.full(n, 0.003)])
    frac = w @ p.T
    assert 0.1 < frac.min() and frac.max() < 0.9
    t_us = np.arange(n) * 100_000
    broken = frac.copy()
    broken[20:, 0] = 0.0                                # the log holds what the motor did
    out, mask = rebuild_command(t_us, broken, 1, int(t_us[20]), None, alloc)
    assert mask.sum() == 30
    np.testing.assert_allclose(out[:, 0], frac[:, 0], atol=1e-9)


def test_passthrough_interval_ends_when_the_motor_function_is_restored():
    params = {"SERVO2_FUNCTION": 34.0}
    changes = [(5_000_000, "SERVO2_FUNCTION", 1.0), (9_000_000, "SERVO2_FUNCTION", 34.0),
               (9_500_000, "SERVO7_FUNCTION", 1.0)]      # not a motor channel
    pts = find_passthrough(params, changes, [0, 1, 2, 3])
    assert [(p.motor, p.channel, p.t_on_us, p.t_off_us) for p in pts] == [(2, 2, 5_000_000, 9_000_000)]


def test_a_frame_without_preset_raises():
    from pifdi_sim.logs.vehicle import ardupilot_geometry
    with pytest.raises(LogImportError, match="HEXA/H"):
        ardupilot_geometry({"FRAME_CLASS": 2.0, "FRAME_TYPE": 3.0})
    assert ardupilot_geometry({"FRAME_CLASS": 3.0, "FRAME_TYPE": 0.0}) == "octo_plus"


def test_px4_ca_rotor_layout_picks_a_preset_or_writes_a_geometry_file(tmp_path):
    """PX4 >= 1.13 logs CA_ROTOR*: a layout matching a preset uses it, another one is written to a file."""
    from types import SimpleNamespace

    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.params import load_params
    from pifdi_sim.logs.vehicle import px4_map

    def ca(pos, km):
        p = {"CA_ROTOR_COUNT": float(len(pos)), "THR_MDL_FAC": 0.3}
        for i, ((x, y), k) in enumerate(zip(pos, km)):
            p.update({f"CA_ROTOR{i}_PX": x, f"CA_ROTOR{i}_PY": y, f"CA_ROTOR{i}_KM": k})
        return SimpleNamespace(params=p, outputs=np.zeros((3, 8)), output_kind="normalized")
    d = 0.2 / np.sqrt(2)
    quad = ca([(d, d), (-d, -d), (d, -d), (-d, d)], [0.05, 0.05, -0.05, -0.05])    # PX4 quad-X
    m = px4_map(quad)
    assert (m.geometry, m.azimuth_deg, m.linear_fraction) == ("quad_x", None, 1.0)  # actuator_motors: a = 1
    assert m.logged["arm_length_m"] == pytest.approx(0.2)
    wide = ca([(0.13, 0.22), (-0.13, -0.22), (0.13, -0.22), (-0.13, 0.22)], [0.05, 0.05, -0.05, -0.05])
    m = px4_map(wide)
    assert m.geometry == "px4_ca_rotors" and m.azimuth_deg[0] == pytest.approx(59.42, abs=0.01)
    assert m.spin == ["CCW", "CCW", "CW", "CW"]
    imp = importer.Imported(log=SimpleNamespace(path=Path("x.ulg"), version="PX4 test", autopilot="px4"),
                            cmap=m, u=np.zeros((3, 4)), params={"airframe.geometry": m.geometry}, guessed=[])
    importer.write_params(imp, tmp_path / "v.yaml")
    p = load_params([tmp_path / "v.yaml"])
    assert Path(p["airframe.geometry_file"]).is_file()
    af = build_airframe(p)
    np.testing.assert_allclose(np.rad2deg(af.geometry.azimuth_rad), [59.42, -120.58, -59.42, 120.58], atol=0.01)


def test_no_rebuild_keeps_the_logged_output_and_says_so():
    imp = importer.import_log(need(SITL / "quad-x_m1.bin"), rebuild=False)
    np.testing.assert_array_equal(imp.u, imp.cmap.normalize(imp.log.outputs))
    assert [p.motor for p in imp.passthrough] == [1]
    assert any("kept as logged (--no-rebuild)" in s for s in imp.lines)


# ------------------------------------------------------------------ the battery voltage
def _bat_records(path):
    """BAT (instance 0) TimeUS and Volt read with pymavlink directly, not through the importer."""
    from pymavlink import DFReader
    log = DFReader.DFReader_binary(str(path), zero_time_base=False)
    out = []
    while (m := log.recv_match(type=["BAT"])) is not None:
        if int(getattr(m, "Instance", getattr(m, "Inst", 0))) == 0:
            out.append((int(m.TimeUS), float(m.Volt)))
    return np.array(out)


def test_real_quad_battery_is_in_the_bag_with_the_logs_voltages(tmp_path):
    from pifdi_estimators.params import load_params
    from pifdi_estimators.ros.conversions import stamp_ns
    from pifdi_estimators.thrust_curve import battery_thrust_scale
    from pifdi_sim.graph.bags import decode_bag
    path = need(REAL / "hover_good_1.bin")
    imp = importer.import_log(path)
    bag, params = tmp_path / "q", tmp_path / "q_vehicle.yaml"
    importer.write_outputs(imp, bag, params)
    msgs = decode_bag(bag, ["/battery", "/motor_commands"])
    bat = _bat_records(path)
    assert len(msgs["/battery"]) == len(bat) == 947
    np.testing.assert_array_equal([stamp_ns(m.header.stamp) for m in msgs["/battery"]], bat[:, 0] * 1000)
    np.testing.assert_array_equal([m.voltage for m in msgs["/battery"]], bat[:, 1].astype(np.float32))
    assert bat[0, 1] == pytest.approx(12.52, abs=0.01) and bat[:, 1].min() == pytest.approx(11.03, abs=0.01)
    # no compensation (MOT_BAT_VOLT_MAX 0): the median of the first 5 s of flight, to 0.01 V
    t, u = imp.log.out_t_us, imp.u
    t0 = t[np.argmax(np.all(u > 0.05, axis=1))]
    first = bat[(bat[:, 0] >= t0) & (bat[:, 0] <= t0 + 5e6), 1]
    v_ref = load_params([params])["thrust_curve.reference_voltage_v"]
    assert v_ref == round(float(np.median(first)), 2) == 11.54
    # thrust_n: f_max s(V) c(u), V the latest voltage at or before the command
    k = 500
    v = bat[np.searchsorted(bat[:, 0], t[k], side="right") - 1, 1]
    f_max = importer.max_thrust_n(imp.params)
    expect = f_max * battery_thrust_scale(v, v_ref, 0.35) * imp.cmap.thrust_fraction(u[k])
    np.testing.assert_allclose(msgs["/motor_commands"][k].thrust_n, expect, rtol=1e-6)
    line = next(s for s in importer.summary(imp, bag, params, 0) if "reference_voltage_v" in s)
    assert "11.54 V: median of the first 5 s of flight" in line


def _hover_ratio_drift(imp, scale):
    """Last over first 10 s of flight of the median N (-a_z) / (g s sum t_i), minus 1."""
    log, t, u = imp.log, imp.log.out_t_us, imp.u
    fly = np.all(u > 0.05, axis=1)
    k = np.clip(np.searchsorted(log.imu_t_us, t), 0, len(log.imu_t_us) - 1)
    ratio = np.where(fly, -log.accel[k, 2], np.nan) / np.sum(imp.cmap.thrust_fraction(u), axis=1) / scale
    tf = t[fly]
    first = np.nanmedian(ratio[fly & (t <= tf[0] + 10e6)])
    last = np.nanmedian(ratio[fly & (t >= tf[-1] - 10e6)])
    return last / first - 1.0


def test_voltage_scaling_steadies_the_real_quads_hover_thrust_ratio():
    """Without battery compensation the same command gives less thrust as the voltage falls:
    with s(V) divided out the hover thrust ratio stays (hover_good_1: -7.9 % -> -2.1 % over the
    flight) and thrust_to_weight is the thrust at the reference voltage (2.64 -> 2.76)."""
    imp = importer.import_log(need(REAL / "hover_good_1.bin"))
    s = imp.thrust_scale
    assert s.min() < 0.95 < 1.1 < s.max()               # 12.52 V on the ground, 11.0 V at the end
    without, with_s = _hover_ratio_drift(imp, 1.0), _hover_ratio_drift(imp, s)
    assert without < -0.06 and abs(with_s) < 0.03, (without, with_s)
    tw0 = importer.thrust_to_weight(imp.log, imp.cmap, imp.u, None)
    assert imp.params["airframe.thrust_to_weight"] == pytest.approx(
        importer.thrust_to_weight(imp.log, imp.cmap, imp.u, None, s), abs=1e-4)
    assert imp.params["airframe.thrust_to_weight"] > tw0 * 1.03


def test_sitl_reference_is_mot_bat_volt_max_and_no_warning_is_left():
    imp = importer.import_log(need(SITL / "hexa-x_m1.bin"))
    assert imp.log.params["MOT_BAT_VOLT_MAX"] == pytest.approx(12.8)
    assert imp.params["thrust_curve.reference_voltage_v"] == 12.8
    assert not any("MOT_BAT_VOLT_MAX" in s and "not undone" in s for s in imp.cmap.notes + imp.lines)
    assert "MOT_BAT_VOLT_MAX 12.8 V" in imp.battery_line
    np.testing.assert_allclose(imp.thrust_scale, 0.9729, atol=1e-4)        # SITL's 12.588 V throughout


def test_px4_battery_status_voltage_is_imported(tmp_path):
    from pifdi_sim.graph.bags import decode_bag
    imp = importer.import_log(need(PX4 / "TestCase_1_1000000000.ulg"))
    log = imp.log
    assert log.sources["battery"] == "battery_status voltage_v" and len(log.bat_t_us) == 182
    assert log.bat_voltage_v.max() == pytest.approx(16.2, abs=0.01)
    assert 15.3 < imp.params["thrust_curve.reference_voltage_v"] < 16.2
    importer.write_outputs(imp, tmp_path / "px4", tmp_path / "px4_vehicle.yaml")
    got = decode_bag(tmp_path / "px4", ["/battery"])["/battery"]
    np.testing.assert_array_equal([m.voltage for m in got], log.bat_voltage_v.astype(np.float32))


def test_a_log_without_voltage_gets_no_battery_input_and_says_so(tmp_path, monkeypatch):
    from pifdi_sim.graph.bags import bag_topics
    from pifdi_sim.logs import ardupilot
    monkeypatch.setattr(ardupilot, "_battery", lambda recs, log: None)    # as a log without BAT
    imp = importer.import_log(need(REAL / "hover_good_1.bin"))
    assert imp.params["thrust_curve.reference_voltage_v"] == 0.0
    np.testing.assert_array_equal(imp.thrust_scale, 1.0)
    assert imp.params["airframe.thrust_to_weight"] == round(
        importer.thrust_to_weight(imp.log, imp.cmap, imp.u, None), 4)
    bag = tmp_path / "nob"
    importer.write_outputs(imp, bag, tmp_path / "nob_vehicle.yaml")
    assert "/battery" not in bag_topics(bag)
    assert any("reference_voltage_v 0: no battery voltage in the log" in s
               for s in importer.summary(imp, bag, tmp_path / "nob_vehicle.yaml", 0))


def test_injections_are_recorded_with_their_motor_and_window():
    """The run info's injections: a SITL passthrough exactly, RflySim's efficiency topic with the
    interval between its previous sample and the one that shows it (logged after the effect)."""
    px4 = importer.injections(importer.import_log(need(PX4 / "TestCase_3_1000000002.ulg")))
    assert len(px4) == 1 and px4[0]["motors"] == [1] and px4[0]["source"] == "rfly_ctrl_lxl"
    assert px4[0]["t_s"] == pytest.approx(35.365, abs=1e-3) and px4[0]["earliest_s"] == pytest.approx(35.265, abs=1e-3)
    hexa = importer.injections(importer.import_log(need(SITL / "hexa-x_m5.bin")))
    assert [(i["motors"], round(i["t_s"], 3), round(i["earliest_s"], 3)) for i in hexa] == [([5], 72.951, 72.951)]
    real = importer.injections(importer.import_log(need(REAL / "hover_good_1.bin")))
    assert real == []


def test_the_debounce_follows_the_rate_and_spans_an_observer_longer_than_its_cap():
    """rates.py: the rate rule (at most 0.1 s, 2-5 samples) for a rate-matched observer; one
    time constant for the longer observers pifdi-identify chooses for a noisy vehicle."""
    from pifdi_sim.logs.rates import DEBOUNCE_MAX_S, observer_settings, rate_matched
    assert rate_matched(500.0)["detector.debounce_samples"] == 5            # the paper's default back
    assert rate_matched(250.0)["detector.debounce_samples"] == 5
    assert rate_matched(25.0)["detector.debounce_samples"] == 2             # 0.08 s: the observer's two samples
    assert rate_matched(9.8)["detector.debounce_samples"] == 2
    assert observer_settings(2.0, 25.0)["detector.debounce_samples"] == 50  # 2 s at 25 Hz
    assert observer_settings(0.25, 24.84)["detector.debounce_samples"] == 7  # ceil(6.21)
    assert observer_settings(DEBOUNCE_MAX_S, 25.0)["detector.debounce_samples"] == 2
    assert "detector.debounce_samples" not in observer_settings(2.0)        # no rate: the params' own kept


def _declared_after(settings, size_x_thr: float, hold_s: float, thr: float = 0.2, rate_hz: float = 25.0):
    """Seconds from a step of the residual to ``size_x_thr`` x the threshold, held ``hold_s``, to
    the declaration (None: none) of the isolator stage configured with ``settings``."""
    from detector_helpers import make_cfg
    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.isolator.stage import IsolatorStage
    cfg = make_cfg(**{**settings, "fdi.rate_hz": rate_hz, "detector.threshold_n_m": thr,
                      "detector.arm_time_s": 0.0})
    af = build_airframe({})
    stage = IsolatorStage(af, cfg, 1)
    m = af.mixer[:, 0]
    step = (-m / np.linalg.norm(m) * size_x_thr * thr)[None]       # a loss on motor 1, |d| = size x thr
    dt, t0 = 1.0 / rate_hz, 2.0
    for k in range(int(6.0 * rate_hz)):
        t = k * dt
        d = step if t0 <= t < t0 + hold_s else np.zeros((1, 3))
        out = stage.step(t, d, np.zeros((1, 3)))
        if out.new_detection[0]:
            return t - t0
    return None


def test_a_long_observer_declares_a_large_fault_fast_and_outlasts_a_marginal_excursion():
    """rates.py, a 2 s observer at 25 Hz: the CUSUM on the excess over the threshold declares a
    residual at ten times it at its third sample (g = 3 x 9 x 0.04 s > 0.5 tau = 1 s: 0.08 s
    after the step), where the debounce alone (50 samples) waits 1.96 s; an excursion to 1.64 x
    for 1.44 s (the real quad's largest, on a good flight) is not declared; one at 1.3 x held
    3 s is, by the debounce, after 1.96 s."""
    from pifdi_sim.logs.rates import observer_settings
    s = observer_settings(2.0, 25.0)
    assert s["detector.sequential"] == "cusum" and s["detector.cusum_limit_s"] == 1.0
    assert _declared_after(s, 10.0, 3.0) == pytest.approx(0.08, abs=1e-9)     # the third sample above (g 1.08 s)
    plain = {k: v for k, v in s.items() if not k.startswith("detector.") or k == "detector.debounce_samples"}
    assert _declared_after(plain, 10.0, 3.0) == pytest.approx(49 / 25.0)       # the debounce alone: 50 samples
    assert _declared_after(s, 1.64, 1.44) is None
    assert _declared_after(s, 1.3, 3.0) == pytest.approx(49 / 25.0)
    assert "detector.sequential" not in observer_settings(0.08, 25.0)          # a rate-matched observer: none
