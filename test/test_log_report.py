"""The replay's output for flight logs (pifdi_sim.graph.log_report and pifdi-replay's log
options) on real rosidl FaultStatus / DiagnosticArray messages built here; no DDS."""
from __future__ import annotations

import pytest


def _status(t_s, detected=False, motor=0, kind=0, frac=0.0, sev_n=0.0, resid=0.1, thr=0.3, t_det=None,
            message=""):
    from pifdi_msgs.msg import FaultStatus
    from pifdi_estimators.ros.conversions import to_stamp
    s = FaultStatus()
    s.header.stamp = to_stamp(t_s)
    s.state = FaultStatus.STATE_FAULT if detected else FaultStatus.STATE_OK
    s.detected, s.faulty_motor, s.fault_kind = bool(detected), int(motor), int(kind)
    s.severity_fraction, s.severity_n = float(frac), float(sev_n)
    s.residual_norm_n_m, s.threshold_n_m = float(resid), float(thr)
    s.isolation_scores = [0.0] * 6
    if t_det is not None:
        s.detection_time = to_stamp(t_det)
    s.message = message
    return s


def test_the_isolator_line_says_n_a_not_nan_for_a_severity_that_is_not_finite():
    """The faulty motor commanded about 0 N gives eq. 7's fraction 0/0: the isolator's log line
    and FaultStatus.message read "n/a" (it printed "nan % (nan N) lost")."""
    from pifdi_estimators.nodes.fault_isolator_node import fault_message
    s = _status(84.48, True, 1, 1, float("nan"), float("nan"), t_det=84.48)
    text = fault_message(s, 84.48)
    assert "nan" not in text.lower()
    assert text == "thrust fault on motor 1: n/a (n/a) lost, declared at 84.480 s"
    s = _status(80.04, True, 1, 3, 1.0, 4.73, t_det=80.04)
    assert fault_message(s, 80.04) == "complete failure on motor 1: 100.0 % (4.73 N) lost, declared at 80.040 s"


def _series(declare_at=74.92, end=77.0, dt=0.04, motors=(2, 1), move_at=75.5, frac=0.2, t0=70.0):
    """{stamp_ns: FaultStatus} at 1/dt Hz from t0: declared at ``declare_at`` on motors[0], the
    isolation moved to motors[1] at ``move_at`` (what the settled severity's refinement does)."""
    from pifdi_estimators.ros.conversions import stamp_ns, to_stamp
    out = {}
    n = int(round((end - t0) / dt)) + 1
    for k in range(n):
        t = round(t0 + k * dt, 6)
        det = t >= declare_at - 1e-9
        m = (motors[1] if t >= move_at - 1e-9 else motors[0]) if det else 0
        s = _status(t, det, m, 1 if det else 0, frac + 0.01 * (t - declare_at) if det else 0.0,
                    5 * frac if det else 0.0, resid=0.5 if det else 0.1, t_det=declare_at if det else None)
        out[stamp_ns(to_stamp(t))] = s
    return out


def _events(*items):
    """DiagnosticArray messages, one status each: (t_s, level, name, text)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from pifdi_estimators.ros.conversions import to_stamp
    out = []
    for t, level, name, text in items:
        a = DiagnosticArray()
        a.header.stamp = to_stamp(t)
        a.status = [DiagnosticStatus(level=level, name=name, message=text, hardware_id="x.bin")]
        out.append(a)
    return out


def test_the_declaration_is_the_first_detected_status_with_its_motor_not_the_last():
    from pifdi_sim.graph.log_report import build_report, report_text
    rep = build_report({"fault_status": _series()})
    d = rep["declaration"]
    assert d["t_s"] == pytest.approx(74.92) and d["motor"] == 2 and d["kind"] == "LOSS"
    half, one = d["severity"]
    assert half["after_s"] == 0.5 and half["t_s"] == pytest.approx(75.40) and half["motor"] == 2
    assert half["fraction"] == pytest.approx(0.2 + 0.01 * 0.48)
    assert one["t_s"] == pytest.approx(75.92) and one["motor"] == 1          # moved at 75.5 s
    text = report_text(rep, "log")
    assert "declaration             74.920 s, motor 2, LOSS" in text
    assert "severity +1.0 s         21.0 % (1.00 N), motor 1, LOSS" in text


def test_replay_summary_reports_the_declaration_and_its_motor():
    """Without the Case 1 truth the replay's summary and JSON name the declaration: it said
    "detection 74.919 s, motor 1" (the last status' motor) for a declaration on motor 2."""
    from pifdi_estimators.params import load_params
    from pifdi_sim.config_paths import default_param_files
    from pifdi_sim.graph.replay import results
    m, text = results({"fault_status": _series()}, load_params(default_param_files()), {}, "log")
    assert m["detection_time_s"] == pytest.approx(74.92) and m["isolated_motor"] == 2
    assert m["declared_motor"] == 2 and m["motor_at_end"] == 1
    assert m["severity_fraction"] == pytest.approx(0.2 + 0.01 * 1.0)        # at +1 s
    assert "declared at 74.920 s, motor 2, LOSS" in text and "motor 1" not in text


def test_severity_not_reached_or_not_finite_reads_n_a():
    from pifdi_sim.graph.log_report import build_report, report_text
    rep = build_report({"fault_status": _series(declare_at=76.7, end=77.0)})    # ends 0.3 s after
    assert [s["t_s"] for s in rep["declaration"]["severity"]] == [None, None]
    assert "severity +0.5 s         n/a" in report_text(rep, "log")
    st = _series(frac=float("nan"))
    for s in st.values():
        s.severity_n = float("nan") if s.detected else 0.0
    rep = build_report({"fault_status": st})
    assert rep["declaration"]["severity"][0]["fraction"] is None
    text = report_text(rep, "log")
    assert "nan" not in text.lower() and "severity +0.5 s         n/a (n/a), motor 2" in text


def test_fault_time_counts_the_false_alarm_and_says_the_fault_is_not_observable():
    from pifdi_sim.graph.log_report import NOT_OBSERVABLE, build_report, report_text
    rep = build_report({"fault_status": _series()}, fault_time_s=76.0, fault_motor=1)
    f = rep["fault"]
    assert f["false_alarms"] == [{"t_s": pytest.approx(74.92), "motor": 2}]
    assert f["latency_s"] is None and f["note"] == NOT_OBSERVABLE and f["motor_correct"] is None
    assert f["max_residual_before_n_m"] == pytest.approx(0.5)
    text = report_text(rep, "log")
    assert "1 before the fault: 74.920 s motor 2 (-1.080 s)" in text and NOT_OBSERVABLE in text


def test_fault_time_gives_the_latency_and_checks_the_motor():
    from pifdi_sim.graph.log_report import build_report, report_text
    rep = build_report({"fault_status": _series()}, fault_time_s=74.8, fault_motor=2)
    f = rep["fault"]
    assert f["false_alarms"] == [] and f["latency_s"] == pytest.approx(0.12) and f["motor_correct"] is True
    assert f["max_residual_before_n_m"] == pytest.approx(0.1)
    assert "latency                 +0.120 s (declared at 74.920 s, motor 2, LOSS, the right motor)" in \
        report_text(rep, "log")
    wrong = build_report({"fault_status": _series()}, fault_time_s=74.8, fault_motor=1)["fault"]
    assert wrong["motor_correct"] is False
    none = build_report({"fault_status": _series(declare_at=99.0)}, fault_time_s=74.8)["fault"]
    assert none["latency_s"] is None and none["note"] == "not declared at or after the fault time"


def test_log_events_all_listed_with_those_near_the_declaration_marked():
    from pifdi_sim.graph.log_report import build_report, report_text
    ev = _events((72.0, 0, "ardupilot: EV", "NOT_LANDED"), (74.0, 1, "ardupilot: PARM", "SERVO1_FUNCTION set to 1"),
                 (76.5, 2, "ardupilot: ERR", "THRUST_LOSS_CHECK code 1"))
    rep = build_report({"fault_status": _series()}, ev, window_s=1.0)
    assert [(e["t_s"], e["level"], e["near_declaration"]) for e in rep["events"]] == [
        (72.0, "OK", False), (74.0, "WARN", True), (76.5, "ERROR", False)]
    text = report_text(rep, "log")
    assert "*    74.000 s    -0.920 s  WARN   ardupilot: PARM: SERVO1_FUNCTION set to 1" in text
    assert "     76.500 s    +1.580 s  ERROR  ardupilot: ERR: THRUST_LOSS_CHECK code 1" in text


def test_airborne_is_reported_only_when_the_status_carries_it():
    from pifdi_msgs.msg import FaultStatus
    from pifdi_sim.graph.log_report import build_report, report_text
    rep = build_report({"fault_status": _series()})
    if hasattr(FaultStatus(), "airborne"):
        assert rep["airborne"] is not None
    else:
        assert rep["airborne"] is None and "airborne                not reported by the isolator" in \
            report_text(rep, "log")


def test_png_has_the_residual_threshold_and_event_lines(tmp_path):
    import matplotlib.image as mpimg
    from pifdi_sim.graph.log_report import build_report, write_png
    msgs = {"fault_status": _series()}
    rep = build_report(msgs, _events((74.0, 1, "ardupilot: PARM", "SERVO1_FUNCTION set to 1")), fault_time_s=76.0)
    path = write_png(tmp_path / "f" / "log.png", msgs, rep, "log")
    img = mpimg.imread(path)
    assert img.shape[:2] == (605, 1320)
    assert (img[..., :3].std(axis=(0, 1)) > 0.05).all()                 # not a blank canvas


@pytest.fixture
def imu_only_bag(tmp_path):
    """A bag with /imu and /odom but no command topic."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    from pifdi_estimators.ros.conversions import to_stamp
    from pifdi_sim.graph.bags import write_bag
    recs = []
    for k in range(3):
        for topic, cls in (("/imu", Imu), ("/odom", Odometry)):
            m = cls()
            m.header.stamp = to_stamp(1.0 + 0.04 * k)
            recs.append((topic, f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}", int(1e9 + 4e7 * k),
                         serialize_message(m)))
    write_bag(tmp_path / "bag", recs)
    return tmp_path / "bag"


@pytest.mark.parametrize("extra, says", [
    ([], "the bag has no /cmd_wrench, /motor_commands, which the estimators read with command_source=wrench"),
    (["--set", "command_source=motors"], "the bag has no /motor_commands, which"),
    (["--fault-motor", "1"], "--fault-motor N (N >= 1) goes with --fault-time T"),
    (["--fault-time", "nan"], "--fault-time must be a finite time"),
    (["--fault-time", "3", "--event-window", "-1"], "--event-window must be >= 0 s"),
])
def test_bad_replay_input_is_one_error_line_and_exit_2(imu_only_bag, caplog, extra, says):
    from pifdi_sim.graph.replay import main
    assert main([str(imu_only_bag), "--in-process", *extra]) == 2
    err = [r.getMessage() for r in caplog.records if r.name == "pifdi.replay"]
    assert len(err) == 1 and says in err[0] and "\n" not in err[0], err


def test_latest_pairing_takes_the_held_value_of_the_set_not_a_newer_one():
    """sync_mode latest (every imported log): in the graph the motor commands come straight from
    the bag player and reach the isolator before the DOB's disturbance of the same IMU sample,
    so a command stamped after the sample was held when the set completed; the set takes the
    one at or before its stamp, as the in-process replay (bag order) does. Taking the newest
    made the graph's severity differ (hexa-x_m1 at the declaration: 0.1483 in the graph, 0.1486 in-process)."""
    from pifdi_estimators.ros.sync import StampSync
    got = []
    sync = StampSync(["dist", "motors"], lambda ns, v: got.append((ns, v["motors"])), mode="latest",
                     max_age_ns=160_000_000)
    sync.add("motors", 1_000_000_000, "u(1.00)")
    sync.add("motors", 1_100_000_000, "u(1.10)")      # newer than the next set: arrived first
    sync.add("dist", 1_040_000_000, "d(1.04)")
    sync.add("dist", 1_120_000_000, "d(1.12)")
    assert got == [(1_040_000_000, "u(1.00)"), (1_120_000_000, "u(1.10)")]
    late = StampSync(["dist", "motors"], lambda ns, v: got.append((ns, v["motors"])), mode="latest",
                     max_age_ns=160_000_000)
    late.add("motors", 1_100_000_000, "u(1.10)")       # only later values: the earliest of them
    late.add("motors", 1_200_000_000, "u(1.20)")
    late.add("dist", 1_040_000_000, "d(1.04)")
    assert got[-1] == (1_040_000_000, "u(1.10)")


def test_recorded_injections_are_listed_not_taken_as_the_fault_time():
    from pifdi_sim.graph.log_report import build_report, report_text
    inj = [{"t_s": 34.248, "earliest_s": 34.144, "motors": [1], "source": "rfly_ctrl_lxl",
            "text": "rfly_ctrl_lxl mode 1"}]
    rep = build_report({"fault_status": _series()}, injections=inj)
    assert rep["injections"] == inj and rep["fault"] is None
    assert "recorded injection      34.144-34.248 s, motor 1 (rfly_ctrl_lxl mode 1)" in report_text(rep, "log")
