"""The in-process replay's fast path (graph/replay.py ``analyse_bag``: only the estimators'
topics, decoded from their CDR bytes, light outputs between the stages) gives what the
message path (every message through rclpy) gives: every output field to 1e-9, on a bag
written by the project's writer with NaN, implausible and foreign-frame samples, a
duplicate, out-of-order and stray stamps, a forward stamp gap (re-arm, the latched fault)
and a thrust fault, in the exact and the latest pairing and with normalised motor
commands scaled by /battery."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bad_input_helpers as bi  # noqa: E402

TYPES = {"imu": ("/imu", "sensor_msgs/msg/Imu"), "odom": ("/odom", "nav_msgs/msg/Odometry"),
         "cmd": ("/cmd_wrench", "geometry_msgs/msg/WrenchStamped"),
         "motors": ("/motor_commands", "pifdi_msgs/msg/MotorCommands")}
BAD = {200: "imu", 201: "imu", 250: "cmd", 260: "motors", 270: "huge_torque", 280: "frame", 290: "odom"}
GAP = range(900, 1200)            # 0.6 s of every input cut (> stamp_gap_reset_s): the estimators re-arm
FAULT_T_S = 1.3                   # the roll torque the vehicle does not follow (declared before the gap)


def _records():
    """(topic, type, bag time [ns], CDR) of 3 s at 500 Hz (the gap cut) with the bad samples."""
    from pifdi_msgs.msg import FaultTruth
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import BatteryState
    stream, recs = bi.Stream(1.0, fault_t_s=FAULT_T_S), []
    for k in (k for k in range(1500) if k not in GAP):
        ns = int(round(k * bi.DT * 1e9))
        msgs = stream.msgs(k * bi.DT, BAD.get(k))
        if k in (401, 700):       # stamped as an earlier sample: out of order (401), a duplicate (700)
            msgs["imu"] = stream.msgs((k - 3 if k == 401 else k - 1) * bi.DT)["imu"]
        for key, (topic, typ) in TYPES.items():
            recs.append((topic, typ, ns, serialize_message(msgs[key])))
        if k == 600:              # a wall-clock stamp among the simulation stamps
            recs.append(("/imu", TYPES["imu"][1], ns, serialize_message(bi.stray_imu(1.7e9, nan=False))))
        if k % 25 == 0:
            b = BatteryState(voltage=float("nan") if k == 500 else 16.0 - 1e-3 * k)
            b.header = msgs["imu"].header
            recs.append(("/battery", "sensor_msgs/msg/BatteryState", ns, serialize_message(b)))
            f = FaultTruth(mode=1, active=k * bi.DT >= FAULT_T_S, motor=1, loss_fraction=0.3)
            f.header = msgs["imu"].header
            f.start_time.nanosec = int(FAULT_T_S * 1e9)
            recs.append(("/truth/fault", "pifdi_msgs/msg/FaultTruth", ns, serialize_message(f)))
    return recs


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    from pifdi_sim.graph.bags import write_bag
    path = tmp_path_factory.mktemp("fast_replay") / "bad_bag"
    write_bag(path, _records())
    return path


def _same(fast, ref, path: str) -> int:
    """Assert ``fast`` has every field of the rclpy message ``ref`` with its value (numbers to
    1e-9, NaN where NaN); returns the count of numbers compared."""
    n = 0
    for name in ref.get_fields_and_field_types():
        a, b = getattr(fast, name), getattr(ref, name)
        where = f"{path}.{name}"
        if hasattr(b, "get_fields_and_field_types"):
            n += _same(a, b, where)
        elif isinstance(b, str):
            assert a == b, where
        else:
            pairs = list(zip(a, b)) if hasattr(b, "__len__") else [(a, b)]
            assert not hasattr(b, "__len__") or len(a) == len(b), where
            for x, y in pairs:
                assert x == y or abs(x - y) <= 1e-9 or (math.isnan(x) and math.isnan(y)), (where, x, y)
                n += 1
    return n


def _compare(bag, opts, case: str, params=None) -> dict:
    """The message path and the fast path on ``bag``: every output field equal (see
    :func:`_same`), nothing decoded by rclpy on the fast path; the message path's outputs."""
    import logging
    from pifdi_estimators.schema import ESTIMATOR_SCHEMA
    from pifdi_sim.graph.replay import analyse_bag
    params = ESTIMATOR_SCHEMA.defaults() if params is None else params
    ref = analyse_bag(bag, params, opts=opts, fast=False)
    seen = []
    handler = logging.Handler()
    handler.emit = lambda rec: seen.append(rec.getMessage())
    logging.getLogger("pifdi.replay").addHandler(handler)
    try:
        fast = analyse_bag(bag, params, opts=opts)
    finally:
        logging.getLogger("pifdi.replay").removeHandler(handler)
    assert not [m for m in seen if "decoded by rclpy" in m]          # every message read from its bytes
    counts = {}
    for topic, msgs in ref.items():
        assert fast[topic].keys() == msgs.keys(), topic
        counts[topic] = sum(_same(fast[topic][k], m, f"{topic}[{k}]") for k, m in msgs.items())
    st = ref["fault_status"]
    print(f"[fast replay {case}] {len(st)} statuses, {sum(s.detected for s in st.values())} detected; "
          f"numbers compared: { {t: n for t, n in counts.items() if n} }")
    assert counts["fault_status"] and counts["disturbance"] and counts["wind_moment"] and counts["truth/fault"]
    return ref


def _declared_and_latched(ref) -> None:
    st = ref["fault_status"]
    detected = [k for k, s in st.items() if s.detected]
    assert detected and FAULT_T_S * 1e9 < detected[0] < GAP.start * bi.DT * 1e9   # the fault, before the gap
    assert any(s.message.endswith("latched until ~/reset, detector re-arming") for s in st.values())
    assert len(st) < 1500 - len(GAP)                        # bad samples (exact pairing) and the re-arm left out


def test_the_fast_path_gives_every_output_of_the_message_path(bag):
    """Exact pairing, the command wrench: the bad samples, the gap, the declared and latched fault."""
    _declared_and_latched(_compare(bag, {}, "exact"))


def test_the_fast_path_equals_the_message_path_in_latest_pairing_and_with_battery(bag):
    """The latest pairing (held odometry and commands); normalised motor commands through the
    thrust curve scaled by /battery (a NaN voltage among them): MotorCommands and
    BatteryState read from their bytes."""
    _declared_and_latched(_compare(bag, {"sync_mode": "latest", "sync_max_age_s": 0.01}, "latest"))
    ref = _compare(bag, {"command_source": "motors", "motor_command_units": "normalized",
                         "thrust_curve.max_thrust_n": bi.F_MAX, "thrust_curve.reference_voltage_v": 16.0}, "battery")
    assert ref["fault_status"] and not any(s.detected for s in ref["fault_status"].values())  # no motor fault


def test_the_case1_bag_replays_the_same_on_both_paths(case1_recorded):
    """The Case 1 bag recorded through the graph (conftest): every output and truth topic."""
    from pifdi_sim.graph.replay import edge_options, replay_params
    bag, _ = case1_recorded
    params = replay_params(bag)
    ref = _compare(bag, edge_options(params), "case1", params)
    assert any(s.detected and s.faulty_motor == 1 for s in ref["fault_status"].values())
    assert all(len(ref[t]) == len(ref["fault_status"]) for t in ("truth/odometry", "attitude_setpoint", "truth/wind"))


def test_the_replay_pauses_the_cyclic_collector_and_restores_it_as_it_was():
    """analyse_bag runs its feed with the cyclic garbage collector off (its passes over the
    kept messages cost a third of the fast path) and gives it back as it found it, also when
    the feed raises and when the caller had it off already."""
    import gc
    from pifdi_sim.graph.replay import cyclic_gc_paused
    assert gc.isenabled()
    with cyclic_gc_paused():
        assert not gc.isenabled()
    assert gc.isenabled()
    with pytest.raises(RuntimeError, match="feed failed"), cyclic_gc_paused():
        raise RuntimeError("feed failed")
    assert gc.isenabled()
    gc.disable()
    try:
        with cyclic_gc_paused():
            pass
        assert not gc.isenabled()
    finally:
        gc.enable()
