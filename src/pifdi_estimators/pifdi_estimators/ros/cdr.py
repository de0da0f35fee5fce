"""Fast read of the estimator nodes' high-rate inputs straight from their CDR bytes.

rclpy turns every received message into Python objects, and for the inputs of the
estimator nodes that costs more than the estimation: measured here, 106 us for a
nav_msgs/Odometry (two 36-element covariances), 53 us for a sensor_msgs/Imu, 43 us for a
geometry_msgs/WrenchStamped, against 1-3 us to unpack the same bytes with :mod:`struct`.
At 500 Hz that is a fifth of a core for the graph. The nodes therefore subscribe these
types raw and read them here into light objects with the attributes the extractors of
:mod:`.conversions` use (``header.stamp.sec``, ``angular_velocity.x``, ...), so the
extractors, and what they compute, stay exactly the same. Likewise they publish their
WrenchStamped and Vector3Stamped outputs as bytes packed here (building the message
object and converting it costs about 25 us more each).

:data:`BAG_READERS` adds the other types a bag holds for the in-process replay
(MotorCommands, BatteryState, the truth topics' Vector3Stamped, QuaternionStamped and
FaultTruth), and ``light_*`` build the estimators' outputs as these light objects (what the
next node reads from the packed bytes) without packing them.

Layout (XCDR1, as rmw_fastrtps and rmw_cyclonedds write it): a 4-byte encapsulation
header (``00 01 00 00``: little endian), then the fields in order, each aligned to its
own size counted from the end of the encapsulation header; a string is a uint32 length
(including the terminating NUL) and its bytes. Anything else (big endian, a short
buffer, a type not listed) returns None and the caller deserializes it with rclpy.
"""
from __future__ import annotations

import struct
from types import SimpleNamespace as _NS
from typing import Any, Callable

_LE = b"\x00\x01"
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_IMU = struct.Struct("<37d")          # orientation 4, cov 9, angular velocity 3, cov 9, linear acceleration 3, cov 9
_ODOM = struct.Struct("<85d")         # position 3, orientation 4, cov 36, linear 3, angular 3, cov 36
_WRENCH = struct.Struct("<6d")        # force 3, torque 3
_Q4 = struct.Struct("<4d")
_V3 = struct.Struct("<3d")


def _header(buf: bytes):
    """(header namespace, offset of the next field in the data) for a stamped message."""
    sec, nanosec = _STAMP.unpack_from(buf, 4)
    n = _U32.unpack_from(buf, 12)[0]
    if n < 1 or 16 + n > len(buf):
        raise ValueError("bad frame_id length")
    frame_id = buf[16:16 + n - 1].decode("utf-8")
    return _NS(stamp=_NS(sec=sec, nanosec=nanosec), frame_id=frame_id), 12 + n


def _string(buf: bytes, off: int):
    off = (off + 3) & ~3
    n = _U32.unpack_from(buf, 4 + off)[0]
    if n < 1 or 8 + off + n > len(buf):
        raise ValueError("bad string length")
    return buf[8 + off:8 + off + n - 1].decode("utf-8"), off + 4 + n


def _doubles(st: struct.Struct, buf: bytes, off: int):
    off = (off + 7) & ~7
    return st.unpack_from(buf, 4 + off), off + st.size


def _v3(d, i):
    return _NS(x=d[i], y=d[i + 1], z=d[i + 2])


def _quat(d, i):
    return _NS(x=d[i], y=d[i + 1], z=d[i + 2], w=d[i + 3])


def read_imu(buf: bytes):
    h, off = _header(buf)
    d, _ = _doubles(_IMU, buf, off)
    return _NS(header=h, orientation=_quat(d, 0), orientation_covariance=d[4:13], angular_velocity=_v3(d, 13),
               angular_velocity_covariance=d[16:25], linear_acceleration=_v3(d, 25),
               linear_acceleration_covariance=d[28:37])


def read_odometry(buf: bytes):
    h, off = _header(buf)
    child, off = _string(buf, off)
    d, _ = _doubles(_ODOM, buf, off)
    pose = _NS(pose=_NS(position=_v3(d, 0), orientation=_quat(d, 3)), covariance=d[7:43])
    twist = _NS(twist=_NS(linear=_v3(d, 43), angular=_v3(d, 46)), covariance=d[49:85])
    return _NS(header=h, child_frame_id=child, pose=pose, twist=twist)


def read_wrench_stamped(buf: bytes):
    h, off = _header(buf)
    d, _ = _doubles(_WRENCH, buf, off)
    return _NS(header=h, wrench=_NS(force=_v3(d, 0), torque=_v3(d, 3)))


def read_vector3_stamped(buf: bytes):
    h, off = _header(buf)
    d, _ = _doubles(_V3, buf, off)
    return _NS(header=h, vector=_v3(d, 0))


def read_quaternion_stamped(buf: bytes):
    h, off = _header(buf)
    d, _ = _doubles(_Q4, buf, off)
    return _NS(header=h, quaternion=_quat(d, 0))


def _sequence(buf: bytes, off: int, size: int, code: str):
    """A sequence of ``size``-byte numbers (struct ``code``): uint32 count, then the items
    aligned to their size (no alignment when empty, as Fast-CDR writes it)."""
    off = (off + 3) & ~3
    n = _U32.unpack_from(buf, 4 + off)[0]
    off += 4
    if n == 0:
        return (), off
    off = (off + size - 1) & ~(size - 1)
    if 4 + off + n * size > len(buf):
        raise ValueError("bad sequence length")
    return struct.unpack_from(f"<{n}{code}", buf, 4 + off), off + n * size


def read_motor_commands(buf: bytes):
    """pifdi_msgs/MotorCommands: header, float64[] thrust_n, float64[] normalized."""
    h, off = _header(buf)
    thrust, off = _sequence(buf, off, 8, "d")
    normalized, _ = _sequence(buf, off, 8, "d")
    return _NS(header=h, thrust_n=thrust, normalized=normalized)


_BATTERY = struct.Struct("<7f3B?")    # voltage .. percentage [float32], supply status, health, technology, present


def read_battery_state(buf: bytes):
    """sensor_msgs/BatteryState, every field (float32 values as Python floats)."""
    h, off = _header(buf)
    off = (off + 3) & ~3
    d = _BATTERY.unpack_from(buf, 4 + off)
    cells, off = _sequence(buf, off + _BATTERY.size, 4, "f")
    temps, off = _sequence(buf, off, 4, "f")
    location, off = _string(buf, off)
    serial, _ = _string(buf, off)
    names = ("voltage", "temperature", "current", "charge", "capacity", "design_capacity", "percentage",
             "power_supply_status", "power_supply_health", "power_supply_technology", "present")
    return _NS(header=h, **dict(zip(names, d)), cell_voltage=cells, cell_temperature=temps, location=location,
               serial_number=serial)


_I32 = struct.Struct("<i")
_D2 = struct.Struct("<2d")


def read_fault_truth(buf: bytes):
    """pifdi_msgs/FaultTruth: header, uint8 mode, bool active, int32 motor, float64
    loss_fraction, float64 bias_n, Time start_time (its fields; not the MODE_* constants)."""
    h, off = _header(buf)
    mode, active = buf[4 + off], buf[5 + off]
    m = (off + 2 + 3) & ~3
    motor = _I32.unpack_from(buf, 4 + m)[0]
    (loss, bias), off = _doubles(_D2, buf, m + 4)
    sec, nanosec = _STAMP.unpack_from(buf, 4 + off)
    return _NS(header=h, mode=mode, active=bool(active), motor=motor, loss_fraction=loss, bias_n=bias,
               start_time=_NS(sec=sec, nanosec=nanosec))


#: the fast reader of each message type (by name) that a bag holds for the estimators (their
#: inputs) or for the results (the truth topics); the in-process replay reads them here
BAG_READERS: dict[str, Callable[[bytes], Any]] = {
    "sensor_msgs/msg/Imu": read_imu, "nav_msgs/msg/Odometry": read_odometry,
    "geometry_msgs/msg/WrenchStamped": read_wrench_stamped, "geometry_msgs/msg/Vector3Stamped": read_vector3_stamped,
    "geometry_msgs/msg/QuaternionStamped": read_quaternion_stamped, "pifdi_msgs/msg/MotorCommands": read_motor_commands,
    "sensor_msgs/msg/BatteryState": read_battery_state, "pifdi_msgs/msg/FaultTruth": read_fault_truth}


def read_light(read: Callable[[bytes], Any], buf: bytes):
    """``read(buf)``, or None where the fast reader does not apply (not little-endian CDR, a
    short or malformed buffer): the caller deserializes those bytes with rclpy."""
    if buf[:2] != _LE:
        return None
    try:
        return read(buf)
    except (struct.error, ValueError, UnicodeDecodeError, IndexError):
        return None


def light_header(ns: int, frame_id: str):
    """A std_msgs/Header as the readers give it, stamped ``ns`` [ns] (what
    ``conversions.header(stamp_from_ns(ns), frame_id)`` holds)."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return _NS(stamp=_NS(sec=sec, nanosec=nanosec), frame_id=frame_id)


def light_wrench_stamped(ns: int, frame_id: str, force, torque):
    """The WrenchStamped :func:`wrench_stamped_bytes` packs, as :func:`read_wrench_stamped` reads it back."""
    f, t = (float(force[0]), float(force[1]), float(force[2])), (float(torque[0]), float(torque[1]), float(torque[2]))
    return _NS(header=light_header(ns, frame_id), wrench=_NS(force=_v3(f, 0), torque=_v3(t, 0)))


def light_vector3_stamped(ns: int, frame_id: str, v):
    """The Vector3Stamped :func:`vector3_stamped_bytes` packs, read back."""
    return _NS(header=light_header(ns, frame_id), vector=_v3((float(v[0]), float(v[1]), float(v[2])), 0))


def _readers() -> dict:
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu
    return {Imu: read_imu, Odometry: read_odometry, WrenchStamped: read_wrench_stamped}


_READERS: dict | None = None


def reader_for(msg_type) -> Callable[[bytes], Any] | None:
    """The fast reader of a message type, or None when it has none."""
    global _READERS
    if _READERS is None:
        _READERS = _readers()
    return _READERS.get(msg_type)


def raw_callback(msg_type, callback: Callable[[Any], None]) -> Callable[[bytes], None]:
    """Callback for a raw subscription of ``msg_type``: the fast reader where it applies,
    else rclpy's deserialization, then ``callback(message)``."""
    from rclpy.serialization import deserialize_message
    read = reader_for(msg_type)

    def on_bytes(buf: bytes) -> None:
        msg = read_light(read, buf) if read is not None else None
        callback(msg if msg is not None else deserialize_message(buf, msg_type))

    return on_bytes


# ------------------------------------------------------------------ writing the outputs
_PREFIX = struct.Struct("<4siiI")     # encapsulation, stamp sec, nanosec, frame_id length
_V6 = struct.Struct("<6d")


def _stamped(ns: int, frame_id: str) -> bytes:
    """Encapsulation + std_msgs/Header, padded so that doubles follow at an 8-aligned offset."""
    return _pad(_head(ns, frame_id), 8)


def wrench_stamped_bytes(ns: int, frame_id: str, force, torque) -> bytes:
    """CDR of a geometry_msgs/WrenchStamped (rclpy's layout; padding bytes zero)."""
    return _stamped(ns, frame_id) + _V6.pack(float(force[0]), float(force[1]), float(force[2]),
                                             float(torque[0]), float(torque[1]), float(torque[2]))


def vector3_stamped_bytes(ns: int, frame_id: str, v) -> bytes:
    """CDR of a geometry_msgs/Vector3Stamped."""
    return _stamped(ns, frame_id) + _V3.pack(float(v[0]), float(v[1]), float(v[2]))


# The simulator's messages (pifdi-simulator publishes every sample as bytes packed here: an
# Odometry built as a message object and converted by rclpy costs about 70 us more per
# publication than its bytes, and the simulator publishes eleven messages a sample).
_CLOCK = struct.Struct("<4siI")
_SEQ_LEN = struct.Struct("<I")
_FAULT_TRUTH_TAIL = struct.Struct("<2diI")  # loss_fraction, bias_n, start_time sec, nanosec


def _pad(b: bytes, n: int) -> bytes:
    """``b`` (encapsulation header included) padded to an ``n``-aligned data offset."""
    return b + b"\x00" * (-(len(b) - 4) % n)


def _head(ns: int, frame_id: str) -> bytes:
    """Encapsulation + std_msgs/Header, unpadded."""
    fid = frame_id.encode("utf-8") + b"\x00"
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return _PREFIX.pack(b"\x00\x01\x00\x00", sec, nanosec, len(fid)) + fid


def _seq_doubles(b: bytes, values) -> bytes:
    """``b`` + a float64[] (count, then the items 8-aligned; nothing more when empty)."""
    b = _pad(b, 4) + _SEQ_LEN.pack(len(values))
    return _pad(b, 8) + struct.pack(f"<{len(values)}d", *values) if len(values) else b


def clock_bytes(ns: int) -> bytes:
    """CDR of a rosgraph_msgs/Clock at ``ns`` [ns]."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return _CLOCK.pack(b"\x00\x01\x00\x00", sec, nanosec)


def imu_bytes(ns: int, frame_id: str, orientation_xyzw, orientation_cov, angular_velocity, angular_velocity_cov,
              linear_acceleration, linear_acceleration_cov) -> bytes:
    """CDR of a sensor_msgs/Imu (the quaternion in the message's x, y, z, w order; 9-element
    covariances)."""
    return _stamped(ns, frame_id) + _IMU.pack(*orientation_xyzw, *orientation_cov, *angular_velocity,
                                                     *angular_velocity_cov, *linear_acceleration,
                                                     *linear_acceleration_cov)


def odometry_bytes(ns: int, frame_id: str, child_frame_id: str, position, orientation_xyzw, pose_cov, linear,
                   angular, twist_cov) -> bytes:
    """CDR of a nav_msgs/Odometry (36-element covariances)."""
    child = child_frame_id.encode("utf-8") + b"\x00"
    b = _pad(_head(ns, frame_id), 4) + _U32.pack(len(child)) + child
    return _pad(b, 8) + _ODOM.pack(*position, *orientation_xyzw, *pose_cov, *linear, *angular, *twist_cov)


def quaternion_stamped_bytes(ns: int, frame_id: str, q_xyzw) -> bytes:
    """CDR of a geometry_msgs/QuaternionStamped (x, y, z, w)."""
    return _stamped(ns, frame_id) + _Q4.pack(*q_xyzw)


def motor_commands_bytes(ns: int, frame_id: str, thrust_n, normalized) -> bytes:
    """CDR of a pifdi_msgs/MotorCommands."""
    return _seq_doubles(_seq_doubles(_head(ns, frame_id), thrust_n), normalized)


def fault_truth_bytes(ns: int, frame_id: str, mode: int, active: bool, motor: int, loss_fraction: float,
                      bias_n: float, start_ns: int) -> bytes:
    """CDR of a pifdi_msgs/FaultTruth (start_time at ``start_ns`` [ns])."""
    sec, nanosec = divmod(int(start_ns), 1_000_000_000)
    b = _pad(_head(ns, frame_id) + bytes((int(mode), 1 if active else 0)), 4) + _I32.pack(int(motor))
    return _pad(b, 8) + _FAULT_TRUTH_TAIL.pack(float(loss_fraction), float(bias_n), sec, nanosec)


def read_fault_status_head(buf: bytes):
    """(header namespace, faulty_motor, fault_kind) of a pifdi_msgs/FaultStatus: its first
    fields are ``header``, ``uint8 state``, ``bool detected``, ``int32 faulty_motor``,
    ``uint8 fault_kind`` (what the simulator needs of it, 500 times a second)."""
    if buf[:2] != _LE:
        raise ValueError("not little-endian CDR")
    h, off = _header(buf)
    off = (off + 2 + 3) & ~3                 # state, detected, then int32 alignment
    motor = _I32.unpack_from(buf, 4 + off)[0]
    kind = buf[4 + off + 4]
    return h, motor, kind
