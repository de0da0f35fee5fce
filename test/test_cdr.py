"""The estimator nodes read Imu, Odometry and WrenchStamped from their CDR bytes
(ros/cdr.py); what they read must be what rclpy deserializes, field by field."""
import random

import pytest
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu

from pifdi_estimators.ros import cdr


def _fill(msg, rng):
    """Random values in every float field, random stamps and frame ids of every length mod 8."""
    def walk(m):
        for name in m.get_fields_and_field_types():
            v = getattr(m, name)
            if isinstance(v, float):
                setattr(m, name, rng.uniform(-1e3, 1e3))
            elif hasattr(v, "get_fields_and_field_types"):
                walk(v)
            elif hasattr(v, "__len__") and not isinstance(v, str) and len(v) and isinstance(v[0], float):
                setattr(m, name, [rng.uniform(-1, 1) for _ in range(len(v))])
    walk(msg)
    msg.header.stamp.sec = rng.randint(-2**31, 2**31 - 1)
    msg.header.stamp.nanosec = rng.randint(0, 999_999_999)
    msg.header.frame_id = "f" * rng.randint(0, 17)
    if hasattr(msg, "child_frame_id"):
        msg.child_frame_id = "c" * rng.randint(0, 17)
    return msg


def _same(fast, ref, path="msg"):
    for name in ref.get_fields_and_field_types():
        a, b = getattr(fast, name), getattr(ref, name)
        if hasattr(b, "get_fields_and_field_types"):
            _same(a, b, f"{path}.{name}")
        elif isinstance(b, (int, float, str)):
            assert a == b, f"{path}.{name}: {a!r} != {b!r}"
        else:
            assert list(a) == list(b), f"{path}.{name}"


@pytest.mark.parametrize("typ", [Imu, Odometry, WrenchStamped])
def test_fast_reader_reads_what_rclpy_deserializes(typ):
    rng = random.Random(7)
    read = cdr.reader_for(typ)
    for _ in range(60):
        buf = serialize_message(_fill(typ(), rng))
        _same(read(buf), deserialize_message(buf, typ))


def test_short_or_big_endian_bytes_fall_back_to_rclpy():
    got = []
    cb = cdr.raw_callback(Imu, got.append)
    buf = serialize_message(_fill(Imu(), random.Random(1)))
    cb(buf)
    assert isinstance(got[-1].angular_velocity.x, float)
    with pytest.raises(Exception):           # truncated: the fast reader gives up, rclpy raises
        cb(buf[:40])
    assert cdr.reader_for(str) is None


def test_packed_outputs_deserialize_to_the_message():
    from geometry_msgs.msg import Vector3Stamped
    rng = random.Random(3)
    for _ in range(40):
        ns = rng.randint(0, 2**40)
        frame = "b" * rng.randint(0, 17)
        f, t = [rng.uniform(-9, 9) for _ in range(3)], [rng.uniform(-9, 9) for _ in range(3)]
        m = WrenchStamped()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 10**9)
        m.header.frame_id = frame
        m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = f
        m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = t
        b = cdr.wrench_stamped_bytes(ns, frame, f, t)
        assert len(b) == len(serialize_message(m))       # same layout (rclpy leaves its padding bytes unset)
        _same(deserialize_message(b, WrenchStamped), m)
        v = Vector3Stamped()
        v.header = m.header
        v.vector.x, v.vector.y, v.vector.z = t
        b = cdr.vector3_stamped_bytes(ns, frame, t)
        assert len(b) == len(serialize_message(v))
        _same(deserialize_message(b, Vector3Stamped), v)


def test_fault_status_head_reads_stamp_motor_and_kind():
    from pifdi_msgs.msg import FaultStatus
    rng = random.Random(5)
    for _ in range(40):
        m = FaultStatus(state=rng.randint(0, 2), detected=rng.random() < 0.5, faulty_motor=rng.randint(-3, 8),
                        fault_kind=rng.randint(0, 3), message="x" * rng.randint(0, 30))
        m.header.stamp.sec, m.header.stamp.nanosec = rng.randint(0, 10**6), rng.randint(0, 999_999_999)
        m.header.frame_id = "b" * rng.randint(0, 17)
        h, motor, kind = cdr.read_fault_status_head(serialize_message(m))
        assert (h.stamp.sec, h.stamp.nanosec, h.frame_id, motor, kind) == (
            m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id, m.faulty_motor, m.fault_kind)


def _fill_more(msg, rng):
    """:func:`_fill`, plus sequences of 0-7 values, small integers, flags and strings."""
    _fill(msg, rng)
    for name, typ in msg.get_fields_and_field_types().items():
        if typ in ("sequence<double>", "sequence<float>"):
            setattr(msg, name, [rng.uniform(-1, 1) for _ in range(rng.randint(0, 7))])
        elif typ in ("uint8", "int32"):
            setattr(msg, name, rng.randint(0, 3))
        elif typ == "boolean":
            setattr(msg, name, rng.random() < 0.5)
        elif typ == "string":
            setattr(msg, name, "s" * rng.randint(0, 9))
        elif typ == "builtin_interfaces/Time":
            setattr(getattr(msg, name), "sec", rng.randint(0, 2**31 - 1))
            setattr(getattr(msg, name), "nanosec", rng.randint(0, 999_999_999))
    return msg


def test_the_bag_readers_read_what_rclpy_deserializes():
    """The in-process replay's readers (cdr.BAG_READERS: the other inputs and the truth
    topics), field by field against rclpy, float32 fields and empty sequences included."""
    from pifdi_sim.graph.bags import ros_class
    rng = random.Random(11)
    for name, read in cdr.BAG_READERS.items():
        typ = ros_class(name)
        for _ in range(40):
            buf = serialize_message(_fill_more(typ(), rng))
            _same(read(buf), deserialize_message(buf, typ))
        assert cdr.read_light(read, buf[:len(buf) // 3]) is None and cdr.read_light(read, b"\x00\x00" + buf[2:]) is None


def test_the_simulators_packed_messages_deserialize_to_the_message():
    """The bytes pifdi-simulator publishes (cdr.*_bytes) are the message: rclpy deserializes
    them to the same fields and its own serialization has the same length (rclpy reserves up
    to 8 unset bytes more for each empty sequence), for frame ids of every length mod 8 and
    commands of 0-8 motors."""
    from geometry_msgs.msg import QuaternionStamped
    from pifdi_msgs.msg import FaultTruth, MotorCommands
    from rosgraph_msgs.msg import Clock
    rng = random.Random(11)

    def check(b, m):
        ref = len(serialize_message(m))
        empty = sum(len(x) == 0 for x in (m.thrust_n, m.normalized)) if isinstance(m, MotorCommands) else 0
        assert 0 <= ref - len(b) <= 8 * empty, (type(m).__name__, ref, len(b))
        _same(deserialize_message(b, type(m)), m)

    for _ in range(40):
        ns = rng.randint(0, 2**40)
        sec, nanosec = divmod(ns, 10**9)
        frame, child = "b" * rng.randint(0, 17), "c" * rng.randint(0, 17)
        imu = _fill(Imu(), rng)
        imu.header.stamp.sec, imu.header.stamp.nanosec, imu.header.frame_id = sec, nanosec, frame
        o, w, a = imu.orientation, imu.angular_velocity, imu.linear_acceleration
        check(cdr.imu_bytes(ns, frame, (o.x, o.y, o.z, o.w), imu.orientation_covariance, (w.x, w.y, w.z),
                            imu.angular_velocity_covariance, (a.x, a.y, a.z), imu.linear_acceleration_covariance), imu)
        od = _fill(Odometry(), rng)
        od.header.stamp.sec, od.header.stamp.nanosec, od.header.frame_id, od.child_frame_id = sec, nanosec, frame, child
        p, q, t = od.pose.pose.position, od.pose.pose.orientation, od.twist.twist
        check(cdr.odometry_bytes(ns, frame, child, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w), od.pose.covariance,
                                 (t.linear.x, t.linear.y, t.linear.z), (t.angular.x, t.angular.y, t.angular.z),
                                 od.twist.covariance), od)
        qs = QuaternionStamped()
        qs.header.stamp.sec, qs.header.stamp.nanosec, qs.header.frame_id = sec, nanosec, frame
        qs.quaternion.x, qs.quaternion.y, qs.quaternion.z, qs.quaternion.w = (rng.uniform(-1, 1) for _ in range(4))
        check(cdr.quaternion_stamped_bytes(ns, frame, (qs.quaternion.x, qs.quaternion.y, qs.quaternion.z,
                                                       qs.quaternion.w)), qs)
        n = rng.randint(0, 8)
        mc = MotorCommands(thrust_n=[rng.uniform(0, 9) for _ in range(n)],
                           normalized=[rng.uniform(0, 1) for _ in range(rng.choice((0, n)))])
        mc.header.stamp.sec, mc.header.stamp.nanosec, mc.header.frame_id = sec, nanosec, frame
        check(cdr.motor_commands_bytes(ns, frame, list(mc.thrust_n), list(mc.normalized)), mc)
        start = rng.randint(0, 2**36)
        ft = FaultTruth(mode=rng.randint(0, 3), active=rng.random() < 0.5, motor=rng.randint(-1, 8),
                        loss_fraction=rng.uniform(0, 1), bias_n=rng.uniform(-3, 3))
        ft.header.stamp.sec, ft.header.stamp.nanosec, ft.header.frame_id = sec, nanosec, frame
        ft.start_time.sec, ft.start_time.nanosec = divmod(start, 10**9)
        check(cdr.fault_truth_bytes(ns, frame, ft.mode, ft.active, ft.motor, ft.loss_fraction, ft.bias_n, start), ft)
        c = Clock()
        c.clock.sec, c.clock.nanosec = sec, nanosec
        check(cdr.clock_bytes(ns), c)
