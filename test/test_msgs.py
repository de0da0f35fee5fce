"""Tests of the pifdi_msgs interface package (src/pifdi_msgs).

The package must be built and installed first, e.g. in this project's venv:

    .venv/bin/pip install ./src/pifdi_msgs

The tests import the generated Python types, check their fields and
constants, round-trip every message through rclpy's CDR serialization,
check the ament index entry (and that the installed .msg files are the ones
in the source tree, so a stale install is caught), and publish/subscribe all
four types between two processes.
"""

import array
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MSG_SRC = REPO / "src" / "pifdi_msgs" / "msg"
MSG_NAMES = ("FaultStatus", "MotorCommands", "FaultTruth", "AirData")

try:
    import pifdi_msgs.msg as msg
except ImportError as exc:  # fail loudly: a skip would hide a missing install
    raise ImportError(
        "pifdi_msgs is not installed; run: .venv/bin/pip install ./src/pifdi_msgs") from exc
from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import Vector3  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402


EXPECTED_FIELDS = {
    "FaultStatus": {
        "header": "std_msgs/Header",
        "state": "uint8",
        "detected": "boolean",
        "faulty_motor": "int32",
        "fault_kind": "uint8",
        "severity_fraction": "double",
        "severity_n": "double",
        "isolation_scores": "sequence<double>",
        "residual_n_m": "geometry_msgs/Vector3",
        "residual_norm_n_m": "double",
        "threshold_n_m": "double",
        "detection_time": "builtin_interfaces/Time",
        "message": "string",
    },
    "MotorCommands": {
        "header": "std_msgs/Header",
        "thrust_n": "sequence<double>",
        "normalized": "sequence<double>",
    },
    "FaultTruth": {
        "header": "std_msgs/Header",
        "mode": "uint8",
        "active": "boolean",
        "motor": "int32",
        "loss_fraction": "double",
        "bias_n": "double",
        "start_time": "builtin_interfaces/Time",
    },
    "AirData": {
        "header": "std_msgs/Header",
        "wind_n_m_s": "geometry_msgs/Vector3",
        "airspeed_m_s": "double",
        "thrust_deficit_n": "double",
        "vertical_frozen": "boolean",
    },
}

EXPECTED_CONSTANTS = {
    "FaultStatus": {"STATE_NO_DATA": 0, "STATE_OK": 1, "STATE_FAULT": 2, "KIND_NONE": 0, "KIND_LOSS": 1,
                    "KIND_GAIN": 2, "KIND_COMPLETE_FAILURE": 3},
    "MotorCommands": {},
    "AirData": {},
    "FaultTruth": {
        "MODE_NONE": 0,
        "MODE_PARTIAL_LOSS": 1,
        "MODE_COMPLETE_FAILURE": 2,
        "MODE_BIAS": 3,
    },
}


def _header(sec=12, nanosec=345_000_000, frame_id="base_link_frd"):
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def make_fault_status():
    return msg.FaultStatus(
        header=_header(),
        state=msg.FaultStatus.STATE_FAULT,
        detected=True,
        faulty_motor=3,
        severity_fraction=0.25,
        severity_n=1.8375,
        isolation_scores=[-0.5, 0.125, 0.96875, -1.0],
        residual_n_m=Vector3(x=0.5, y=-0.25, z=0.0625),
        residual_norm_n_m=0.5625,
        threshold_n_m=0.3,
        detection_time=Time(sec=12, nanosec=300_000_000),
        message="fault on motor 3: 25 % thrust loss (1.84 N)",
    )


def make_motor_commands():
    return msg.MotorCommands(
        header=_header(sec=5, nanosec=10),
        thrust_n=[3.5, 3.25, 0.0, 7.35],
        normalized=[0.5, 0.25, 0.0, 1.0],
    )


def make_fault_truth():
    return msg.FaultTruth(
        header=_header(sec=20, nanosec=0, frame_id=""),
        mode=msg.FaultTruth.MODE_PARTIAL_LOSS,
        active=True,
        motor=2,
        loss_fraction=0.4,
        bias_n=-0.75,
        start_time=Time(sec=15, nanosec=500_000_000),
    )


def make_air_data():
    return msg.AirData(
        header=_header(sec=7, nanosec=2_000_000, frame_id="map_ned"),
        wind_n_m_s=Vector3(x=8.0, y=-3.0, z=0.5),
        airspeed_m_s=8.6,
        thrust_deficit_n=1.25,
        vertical_frozen=True,
    )


MAKERS = {
    "AirData": make_air_data,
    "FaultStatus": make_fault_status,
    "MotorCommands": make_motor_commands,
    "FaultTruth": make_fault_truth,
}


def as_plain(value):
    """Recursively turn a ROS message into plain Python data for comparison."""
    if hasattr(value, "get_fields_and_field_types"):
        return {name: as_plain(getattr(value, name))
                for name in value.get_fields_and_field_types()}
    if isinstance(value, (array.array, list, tuple)):
        return [as_plain(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays / scalars
        return value.tolist()
    return value


@pytest.mark.parametrize("name", MSG_NAMES)
def test_fields_and_types(name):
    cls = getattr(msg, name)
    assert cls.get_fields_and_field_types() == EXPECTED_FIELDS[name]


@pytest.mark.parametrize("name", MSG_NAMES)
def test_constants(name):
    cls = getattr(msg, name)
    for const, value in EXPECTED_CONSTANTS[name].items():
        assert getattr(cls, const) == value, const
    # exactly the declared constants, no more (the metaclass holds the list)
    declared = getattr(type(cls), f"_Metaclass_{name}__constants")
    assert declared == EXPECTED_CONSTANTS[name]


def test_defaults():
    s = msg.FaultStatus()
    assert s.state == msg.FaultStatus.STATE_NO_DATA
    assert s.detected is False
    assert s.faulty_motor == 0
    assert s.severity_fraction == 0.0 and s.severity_n == 0.0
    assert len(s.isolation_scores) == 0
    assert (s.residual_n_m.x, s.residual_n_m.y, s.residual_n_m.z) == (0.0, 0.0, 0.0)
    assert (s.detection_time.sec, s.detection_time.nanosec) == (0, 0)
    assert s.message == ""
    c = msg.MotorCommands()
    assert len(c.thrust_n) == 0 and len(c.normalized) == 0
    t = msg.FaultTruth()
    assert t.mode == msg.FaultTruth.MODE_NONE
    assert t.active is False and t.motor == 0
    assert t.loss_fraction == 0.0 and t.bias_n == 0.0


def test_field_types_are_enforced():
    # Jazzy checks field values only on request (or ROS_PYTHON_CHECK_FIELDS=1)
    s = msg.FaultStatus(check_fields=True)
    with pytest.raises((AssertionError, TypeError, ValueError)):
        s.state = 256  # uint8
    with pytest.raises((AssertionError, TypeError, ValueError)):
        s.faulty_motor = 2**31  # int32
    with pytest.raises((AssertionError, TypeError)):
        s.residual_n_m = (1.0, 2.0, 3.0)  # must be a geometry_msgs/Vector3
    t = msg.FaultTruth(check_fields=True)
    with pytest.raises((AssertionError, TypeError, ValueError)):
        t.mode = -1  # uint8
    c = msg.MotorCommands(check_fields=True)
    with pytest.raises((AssertionError, TypeError, ValueError)):
        c.thrust_n = ["a"]  # float64[]


@pytest.mark.parametrize("name", MSG_NAMES)
def test_serialization_round_trip(name):
    cls = getattr(msg, name)
    original = MAKERS[name]()
    data = serialize_message(original)
    assert isinstance(data, bytes) and len(data) > 0
    decoded = deserialize_message(data, cls)
    assert isinstance(decoded, cls)
    assert as_plain(decoded) == as_plain(original)
    assert decoded == original


def test_round_trip_values_in_detail():
    decoded = deserialize_message(serialize_message(make_fault_status()), msg.FaultStatus)
    assert decoded.header.stamp.sec == 12
    assert decoded.header.stamp.nanosec == 345_000_000
    assert decoded.header.frame_id == "base_link_frd"
    assert decoded.state == 2 and decoded.detected is True
    assert decoded.faulty_motor == 3
    assert decoded.severity_fraction == 0.25
    assert decoded.severity_n == 1.8375
    assert list(decoded.isolation_scores) == [-0.5, 0.125, 0.96875, -1.0]
    assert (decoded.residual_n_m.x, decoded.residual_n_m.y,
            decoded.residual_n_m.z) == (0.5, -0.25, 0.0625)
    assert decoded.residual_norm_n_m == 0.5625
    assert decoded.threshold_n_m == 0.3
    assert (decoded.detection_time.sec, decoded.detection_time.nanosec) == (12, 300_000_000)
    assert decoded.message == "fault on motor 3: 25 % thrust loss (1.84 N)"

    cmd = deserialize_message(serialize_message(make_motor_commands()), msg.MotorCommands)
    assert list(cmd.thrust_n) == [3.5, 3.25, 0.0, 7.35]
    assert list(cmd.normalized) == [0.5, 0.25, 0.0, 1.0]

    truth = deserialize_message(serialize_message(make_fault_truth()), msg.FaultTruth)
    assert truth.mode == msg.FaultTruth.MODE_PARTIAL_LOSS
    assert truth.active is True and truth.motor == 2
    assert truth.loss_fraction == 0.4 and truth.bias_n == -0.75
    assert (truth.start_time.sec, truth.start_time.nanosec) == (15, 500_000_000)


@pytest.fixture
def ament_env(monkeypatch):
    # With the PyPI wheels nothing sources a setup script; the venv itself is
    # the ament prefix. On a sourced ROS 2 machine AMENT_PREFIX_PATH is kept.
    if not os.environ.get("AMENT_PREFIX_PATH"):
        monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)


def test_ament_index(ament_env):
    from ament_index_python.packages import (
        get_package_share_directory, get_packages_with_prefixes)
    from ament_index_python.resources import get_resource

    assert "pifdi_msgs" in get_packages_with_prefixes()
    share = Path(get_package_share_directory("pifdi_msgs"))
    assert (share / "package.xml").is_file()
    for name in MSG_NAMES:
        installed = share / "msg" / f"{name}.msg"
        assert installed.is_file(), installed
        assert (share / "msg" / f"{name}.idl").is_file()
        # the installed definition is the one in the source tree (no stale install)
        assert installed.read_text() == (MSG_SRC / f"{name}.msg").read_text(), name
    # registered as an interface package, listing the three messages
    content, _ = get_resource("rosidl_interfaces", "pifdi_msgs")
    entries = set(content.split())
    for name in MSG_NAMES:
        assert f"msg/{name}.msg" in entries


PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
    sys.path.insert(0, sys.argv[1])
    import test_msgs as t
    rclpy.init()
    node = rclpy.create_node('pifdi_msgs_test_pub')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    pubs = {n: node.create_publisher(getattr(t.msg, n), 'pifdi_test/' + n, qos)
            for n in t.MSG_NAMES}
    deadline = time.monotonic() + float(sys.argv[2])
    while time.monotonic() < deadline:
        for n, p in pubs.items():
            p.publish(t.MAKERS[n]())
        time.sleep(0.05)
    node.destroy_node()
    rclpy.shutdown()
""")


def test_pub_sub_across_processes(monkeypatch):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy

    domain = str(10 + os.getpid() % 90)
    monkeypatch.setenv("ROS_DOMAIN_ID", domain)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    timeout_s = 30.0

    proc = subprocess.Popen(
        [sys.executable, "-c", PUBLISHER, str(Path(__file__).parent), str(timeout_s)],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    context = rclpy.Context()
    rclpy.init(context=context)
    received = {}
    try:
        node = rclpy.create_node("pifdi_msgs_test_sub", context=context)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        for name in MSG_NAMES:
            node.create_subscription(
                getattr(msg, name), "pifdi_test/" + name,
                lambda m, name=name: received.setdefault(name, m), qos)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + timeout_s
        while len(received) < len(MSG_NAMES) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            if proc.poll() is not None:
                break
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
        proc.kill()
        out, _ = proc.communicate(timeout=10)

    assert set(received) == set(MSG_NAMES), (
        f"received only {sorted(received)}; publisher output:\n{out.decode(errors='replace')}")
    for name in MSG_NAMES:
        assert isinstance(received[name], getattr(msg, name))
        assert as_plain(received[name]) == as_plain(MAKERS[name]()), name
