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
        msg = None
        if read is not None and buf[:2] == _LE:
            try:
                msg = read(buf)
            except (struct.error, ValueError, UnicodeDecodeError):
                msg = None
        callback(msg if msg is not None else deserialize_message(buf, msg_type))

    return on_bytes


# ------------------------------------------------------------------ writing the outputs
_PREFIX = struct.Struct("<4siiI")     # encapsulation, stamp sec, nanosec, frame_id length
_V6 = struct.Struct("<6d")
_V3 = struct.Struct("<3d")


def _stamped(ns: int, frame_id: str) -> bytes:
    """Encapsulation + std_msgs/Header, padded so that doubles follow at an 8-aligned offset."""
    fid = frame_id.encode("utf-8") + b"\x00"
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    head = _PREFIX.pack(b"\x00\x01\x00\x00", sec, nanosec, len(fid)) + fid
    return head + b"\x00" * (-(len(head) - 4) % 8)


def wrench_stamped_bytes(ns: int, frame_id: str, force, torque) -> bytes:
    """CDR of a geometry_msgs/WrenchStamped (rclpy's layout; padding bytes zero)."""
    return _stamped(ns, frame_id) + _V6.pack(float(force[0]), float(force[1]), float(force[2]),
                                             float(torque[0]), float(torque[1]), float(torque[2]))


def vector3_stamped_bytes(ns: int, frame_id: str, v) -> bytes:
    """CDR of a geometry_msgs/Vector3Stamped."""
    return _stamped(ns, frame_id) + _V3.pack(float(v[0]), float(v[1]), float(v[2]))


_I32 = struct.Struct("<i")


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
