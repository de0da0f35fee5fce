"""Thrust that follows the battery voltage: s(V) = a v + (1 - a) v^2, v = V / V_ref (ArduPilot's
lift_max model), the held ``battery`` input of the nodes that turn normalised motor commands
into thrust, and its absence when ``thrust_curve.reference_voltage_v`` is 0.

The estimator classes here are the ones the nodes wrap (same edge, same core stages), fed
real rosidl messages; the node tests build the real rclpy nodes (discovery off)."""
import logging
import math
import time

import numpy as np
import pytest

from pifdi_estimators.thrust_curve import BatteryScale, ThrustCurve, battery_thrust_scale

EXPO = 0.65                                   # MOT_THST_EXPO of the public ArduPilot logs
A = 1.0 - EXPO                                # thrust_curve.linear_fraction
V_HALF = (-A + math.sqrt(A * A + 4.0 * (1.0 - A) * 0.5)) / (2.0 * (1.0 - A))    # s(v) = 0.5


# ------------------------------------------------------------------ the scale
def test_scale_is_ardupilots_lift_max():
    for v_ref, v in ((12.8, 12.588), (12.5, 9.9), (16.2, 15.3), (12.0, 13.0)):
        x = v / v_ref
        lift_max = x * (1.0 - EXPO) + EXPO * x * x           # AP_MotorsMulticopter::update_lift_max_from_batt_voltage
        assert battery_thrust_scale(v, v_ref, A) == pytest.approx(lift_max, rel=1e-12)
    assert battery_thrust_scale(12.5, 12.5, A) == 1.0
    assert battery_thrust_scale(6.0, 12.0, 1.0) == 0.5       # linear curve: s = v
    assert battery_thrust_scale(6.0, 12.0, 0.0) == 0.25      # quadratic curve: s = v^2
    assert battery_thrust_scale(12.0 * V_HALF, 12.0, A) == pytest.approx(0.5, rel=1e-12)
    # the real quad's 12.5 V -> 9.9 V: about 30 % less thrust at the same command
    assert battery_thrust_scale(9.9, 12.5, A) == pytest.approx(0.685, abs=0.001)


def test_invalid_voltages_keep_the_last_valid_scale():
    v = np.array([np.nan, 0.0, 12.0, 6.0, np.nan, -1.0, np.inf, 9.0])
    s = battery_thrust_scale(v, 12.0, 1.0)
    np.testing.assert_array_equal(s, [1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.5, 0.75])
    np.testing.assert_array_equal(battery_thrust_scale(v[:2], 12.0, 1.0, last_scale=0.9), [0.9, 0.9])
    assert battery_thrust_scale(float("nan"), 12.0, A, last_scale=0.8) == 0.8
    assert isinstance(battery_thrust_scale(11.0, 12.0, A), float)
    np.testing.assert_array_equal(battery_thrust_scale(v, 0.0, A), np.ones(8))      # 0: no battery input


@pytest.mark.parametrize("ref,a", [(-1.0, A), (float("nan"), A), (12.0, 1.5), (12.0, -0.1)])
def test_bad_reference_or_fraction_is_refused(ref, a):
    with pytest.raises(ValueError):
        battery_thrust_scale(11.0, ref, a)


def test_held_scale_starts_at_one_and_ignores_invalid_voltages():
    b = BatteryScale(12.0, 1.0)
    assert (b.scale, b.valid) == (1.0, False)
    assert b.update(0.0) == 1.0 and b.invalid == 1 and not b.valid
    assert b.update(9.0) == 0.75 and b.valid and b.voltage_v == 9.0
    assert b.update(float("nan")) == 0.75 and b.invalid == 2
    b.reset()
    assert (b.scale, b.valid, b.invalid) == (1.0, False, 0)
    with pytest.raises(ValueError):
        BatteryScale(0.0, A)


# ------------------------------------------------------------------ the estimators' edge
def _params():
    from pifdi_estimators.schema import ESTIMATOR_SCHEMA
    return {p.name: p.default for p in ESTIMATOR_SCHEMA}


def _opts(v_ref=12.0, **kw):
    from pifdi_estimators.ros.parameters import edge_defaults
    o = edge_defaults(("imu", "odom", "motor_commands", "battery"))
    o.update({"command_source": "motors", "motor_command_units": "normalized", "thrust_curve.linear_fraction": A,
              "thrust_curve.reference_voltage_v": v_ref}, **kw)
    return o


def _battery(t_s, volts):
    from pifdi_estimators.ros.conversions import header
    from sensor_msgs.msg import BatteryState
    return BatteryState(header=header(t_s, "base_link_frd"), voltage=float(volts))


def _motors(t_s, u):
    from pifdi_estimators.ros.conversions import header
    from pifdi_msgs.msg import MotorCommands
    return MotorCommands(header=header(t_s, "base_link_frd"), normalized=[float(x) for x in u],
                         thrust_n=[0.0] * len(u))


def _imu(t_s):
    from pifdi_estimators.ros.conversions import header
    from sensor_msgs.msg import Imu
    m = Imu(header=header(t_s, "base_link_frd"))
    m.orientation.w = 1.0
    return m


U = [0.6, 0.4, 0.5, 0.5, 0.5, 0.5]          # hexa_x: a roll and yaw command


def test_dob_input_wrench_follows_a_battery_that_halves_the_thrust_scale():
    """At rest (zero gyro) the DOB's total disturbance is minus the command torque: with the
    battery at the reference it is the curve's, after the voltage falls to s = 0.5 half of it."""
    from pifdi_estimators.nodes.dob_node import DobEstimator
    est = DobEstimator(_params(), _opts(), logging.getLogger("test"))
    out = []
    est.emit = lambda name, m: out.append(np.array([m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]))
    rate = est.stage.cfg.fdi.rate_hz
    for k in range(int(rate)):                           # 1 s: the voltage halves the scale at 0.5 s
        t = k / rate
        if k in (0, int(rate) // 2):
            est.handler("battery")(_battery(t, 12.0 if k == 0 else 12.0 * V_HALF))
        est.handler("cmd")(_motors(t, U))
        est.handler("imu")(_imu(t))
    tau = (est.af.allocation @ ThrustCurve(est.af.f_max_n, A)(np.array(U)))[1:]
    assert len(out) == int(rate)
    np.testing.assert_allclose(out[int(rate) // 2 - 1], -tau, atol=1e-6)
    np.testing.assert_allclose(out[-1], -0.5 * tau, atol=1e-6)
    assert est.battery.scale.scale == pytest.approx(0.5, rel=1e-12)


def test_wind_and_isolator_thrust_follow_the_held_voltage():
    """The wind EKF's command wrench (collective thrust) and the isolator's per-motor thrust are
    converted with the scale of the last voltage received before the command."""
    from pifdi_estimators.nodes.fault_isolator_node import IsolatorEstimator
    from pifdi_estimators.nodes.wind_ekf_node import WindEstimator
    o = _opts(sync_mode="latest")
    log = logging.getLogger("t")
    wind, iso = WindEstimator(_params(), o, log), IsolatorEstimator(_params(), o, log)
    f = ThrustCurve(wind.af.f_max_n, A)(np.array(U))
    for t, volts, s in ((0.0, None, 1.0), (0.1, 12.0, 1.0), (0.2, 12.0 * V_HALF, 0.5), (0.3, 0.0, 0.5)):
        if volts is not None:
            wind.handler("battery")(_battery(t, volts))
            iso.handler("battery")(_battery(t, volts))
        wind.handler("cmd")(_motors(t + 0.01, U))
        iso.handler("motors")(_motors(t + 0.01, U))
        np.testing.assert_allclose(wind.front.sync.latest["cmd"][1][0, 0], s * f.sum(), rtol=1e-12)
        np.testing.assert_allclose(iso.front.sync.latest["motors"][1][0], s * f, rtol=1e-12)


def _status(est, name):
    return next(s for s in est.diagnostics(time.monotonic()) if s.name == name)


def test_a_silent_battery_uses_scale_one_and_diagnostics_say_so():
    from pifdi_estimators.nodes.fault_isolator_node import IsolatorEstimator
    from pifdi_estimators.ros.diagnostics import STALE, WARN
    iso = IsolatorEstimator(_params(), _opts(), logging.getLogger("t"))
    iso.handler("motors")(_motors(0.0, U))
    st = _status(iso, "fault_isolator: input battery")
    assert st.level == bytes([STALE]) and "no message yet" in st.message and "thrust scale 1" in st.message
    assert {kv.key: kv.value for kv in st.values}["thrust_scale"] == "1.000000"
    assert "battery" not in iso.front.stale_inputs(time.monotonic())     # the detector does not stop for it
    assert "battery" not in iso.front.sync.keys                          # held, not paired
    iso.handler("battery")(_battery(0.1, 12.0 * V_HALF))
    iso.handler("battery")(_battery(0.2, 0.0))                          # not measured: scale held
    iso.handler("battery")(_battery(0.3, float("nan")))                 # rejected at the edge
    st = _status(iso, "fault_isolator: input battery")
    kv = {k.key: k.value for k in st.values}
    assert st.level == bytes([WARN]) and "thrust scale 0.5000" in st.message and "1 voltages <= 0" in st.message
    assert (kv["thrust_scale"], kv["invalid_voltages"], kv["rejected_nonfinite"]) == ("0.500000", "1", "1")
    assert kv["expected_rate_hz"] == "none"                             # no rate expected of it


def test_a_stamp_reset_forgets_the_voltage():
    from pifdi_estimators.nodes.dob_node import DobEstimator
    est = DobEstimator(_params(), _opts(), logging.getLogger("t"))
    est.handler("battery")(_battery(5.0, 12.0 * V_HALF))
    assert est.battery.scale.scale == pytest.approx(0.5)
    est.handler("imu")(_imu(6.0))
    for k in range(5):                                   # the stamp jumps back by 5 s and stays there
        est.handler("imu")(_imu(1.0 + 0.01 * k))         # (stamp_jump_samples 5): a new run
    assert est.front.resets == 1 and est.battery.scale.scale == 1.0 and not est.battery.scale.valid


@pytest.mark.parametrize("opts", [dict(v_ref=0.0), dict(motor_command_units="newton"),
                                  dict(command_source="wrench")])
def test_off_or_not_applicable_means_no_battery_input(opts, caplog):
    from pifdi_estimators.nodes import dob_node, fault_isolator_node, wind_ekf_node
    o = _opts(**opts)
    for node in (wind_ekf_node, dob_node):
        assert "battery" not in node.input_topics(o)
    est = dob_node.DobEstimator(_params(), o, logging.getLogger("t"))
    assert est.battery is None and "battery" not in est.input_types and not est.front.side
    if opts.get("command_source") != "wrench":
        assert "battery" not in fault_isolator_node.input_topics(o)
    if opts.get("v_ref", 12.0) > 0:
        assert "reference_voltage_v 12 V ignored" in caplog.text


def _node_topics(cls, *params):
    import rclpy
    args = ["x", "--ros-args"] + [a for p in params for a in ("-p", p)]
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")      # this node only: restored for the tests after
        try:
            rclpy.init(args=args)
            node = cls()
            subs = {s.topic_name: s.msg_type.__name__ for s in node.subscriptions}
            declared = set(node._parameters)
            node.destroy_node()
        finally:
            rclpy.try_shutdown()
    return subs, declared


def test_real_nodes_subscribe_battery_only_with_a_reference_voltage():
    from pifdi_estimators.nodes.dob_node import DobNode
    from pifdi_estimators.nodes.fault_isolator_node import FaultIsolatorNode
    on = ("command_source:=motors", "motor_command_units:=normalized", "thrust_curve.reference_voltage_v:=12.6")
    subs, declared = _node_topics(DobNode, *on)
    assert subs.get("/battery") == "BatteryState" and "input_qos.battery" in declared
    subs, declared = _node_topics(DobNode, *on[:2])
    assert "/battery" not in subs and "input_qos.battery" not in declared
    subs, _ = _node_topics(FaultIsolatorNode, *on[1:])
    assert subs.get("/battery") == "BatteryState"
    subs, _ = _node_topics(FaultIsolatorNode)
    assert "/battery" not in subs


def test_in_process_replay_routes_battery_from_the_bag(tmp_path):
    """A bag with /imu, /motor_commands and /battery through pifdi-replay's in-process
    estimators: the DOB's disturbance halves after the voltage that halves the scale; the
    same bag with the reference voltage 0 ignores /battery."""
    from rclpy.serialization import serialize_message
    from pifdi_sim.graph.bags import write_bag
    from pifdi_sim.graph.replay import analyse_bag
    rate, recs = 100.0, []
    for k in range(200):                               # 2 s; the voltage falls at 1 s
        t, ns = k / rate, int(round(k / rate * 1e9))
        if k in (0, 100):
            recs.append(("/battery", "sensor_msgs/msg/BatteryState", ns,
                         serialize_message(_battery(t, 12.0 if k == 0 else 12.0 * V_HALF))))
        recs.append(("/motor_commands", "pifdi_msgs/msg/MotorCommands", ns, serialize_message(_motors(t, U))))
        recs.append(("/imu", "sensor_msgs/msg/Imu", ns, serialize_message(_imu(t))))
    write_bag(tmp_path / "b", recs)
    params = {**_params(), "fdi.rate_hz": rate, "dob.tau_s": 0.05}
    on = analyse_bag(tmp_path / "b", params, opts=_opts())["disturbance"]
    off = analyse_bag(tmp_path / "b", params, opts=_opts(v_ref=0.0))["disturbance"]

    def roll(d, k):
        return d[int(round(k / rate * 1e9))].wrench.torque.x
    assert len(on) == len(off) == 200
    assert roll(on, 99) == pytest.approx(roll(off, 99), abs=1e-9) and abs(roll(off, 99)) > 0.1
    assert roll(on, 199) == pytest.approx(0.5 * roll(off, 199), rel=1e-6)
