"""Messages <-> the core's arrays, at the edge of the nodes.

Frames (the core is FRD body / NED world, scalar-first quaternions; REP-103 FLU/ENU
input is converted here), header stamps <-> nanoseconds / seconds, the inputs' extractors
(IMU, odometry velocity, command wrench, motor commands through the thrust curve) and the
outputs' messages.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..thrust_curve import ThrustCurve   # the curve (and its battery scale) lives in the core

FRAME_BODY = "base_link_frd"      # body frame, forward-right-down
FRAME_WORLD = "map_ned"           # world frame, north-east-down


def to_ns(t_s: float) -> int:
    """Simulation time [s] -> integer nanoseconds (rounded), as :func:`to_stamp` stamps it."""
    return int(round(float(t_s) * 1e9))


def to_stamp(t_s: float):
    """Simulation time [s] -> builtin_interfaces/Time (rounded to the nanosecond)."""
    from builtin_interfaces.msg import Time
    ns = to_ns(t_s)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_s(stamp) -> float:
    """builtin_interfaces/Time -> seconds (the core takes dt from successive stamps)."""
    return stamp_ns(stamp) * 1e-9


def stamp_from_ns(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=int(ns) // 1_000_000_000, nanosec=int(ns) % 1_000_000_000)


def quat_from_msg(q) -> np.ndarray:
    """geometry_msgs/Quaternion (x, y, z, w) -> scalar-first (1, 4) [w, x, y, z]."""
    return np.array([[q.w, q.x, q.y, q.z]], dtype=float)


def quat_to_msg(q_wxyz, msg=None):
    from geometry_msgs.msg import Quaternion
    q = np.asarray(q_wxyz, dtype=float).reshape(4)
    msg = msg if msg is not None else Quaternion()
    msg.w, msg.x, msg.y, msg.z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return msg


def vec_from_msg(v) -> np.ndarray:
    """geometry_msgs/Vector3 (or Point) -> (1, 3)."""
    return np.array([[v.x, v.y, v.z]], dtype=float)


def vec_to_msg(v, msg=None):
    from geometry_msgs.msg import Vector3
    a = np.asarray(v, dtype=float).reshape(3)
    msg = msg if msg is not None else Vector3()
    msg.x, msg.y, msg.z = float(a[0]), float(a[1]), float(a[2])
    return msg


def wrench_cmd_from_msg(w) -> np.ndarray:
    """cmd_wrench (force = [0, 0, -T] FRD, torque = tau) -> core wrench (1, 4) [T, tau]."""
    return np.array([[-w.force.z, w.torque.x, w.torque.y, w.torque.z]], dtype=float)


def wrench_stamped(header, torque, force=(0.0, 0.0, 0.0)):
    from geometry_msgs.msg import WrenchStamped
    m = WrenchStamped()
    m.header = header
    vec_to_msg(force, m.wrench.force)
    vec_to_msg(torque, m.wrench.torque)
    return m


def header(t_s_or_stamp, frame_id: str):
    from std_msgs.msg import Header
    stamp = t_s_or_stamp if hasattr(t_s_or_stamp, "nanosec") else to_stamp(t_s_or_stamp)
    return Header(stamp=stamp, frame_id=frame_id)


def imu_from_msg(m, frame: str = "frd_ned"):
    """sensor_msgs/Imu -> (gyro (1,3) FRD [rad/s], specific force (1,3) FRD [m/s^2],
    attitude (1,4) body FRD -> NED). ``frame='flu_enu'``: the message is REP-103."""
    from pifdi_estimators.frames import flu_enu_to_frd_ned_quat, flu_to_frd
    w, f, q = vec_from_msg(m.angular_velocity), vec_from_msg(m.linear_acceleration), quat_from_msg(m.orientation)
    if frame == "flu_enu":
        w, f, q = flu_to_frd(w), flu_to_frd(f), flu_enu_to_frd_ned_quat(q)
    return w, f, q


def velocity_ned_from_odom(m, frame: str = "frd_ned"):
    """nav_msgs/Odometry (twist in the child = body frame) -> velocity (1,3) NED [m/s],
    rotated with the odometry's own orientation."""
    from pifdi_estimators.frames import flu_enu_to_frd_ned_quat, flu_to_frd, quat_to_rotmat
    q = quat_from_msg(m.pose.pose.orientation)
    v_b = vec_from_msg(m.twist.twist.linear)
    if frame == "flu_enu":
        q, v_b = flu_enu_to_frd_ned_quat(q), flu_to_frd(v_b)
    return (quat_to_rotmat(q)[0] @ v_b[0])[None]


def wrench_cmd_from_msg_frame(w, frame: str = "frd_ned") -> np.ndarray:
    """Command wrench (geometry_msgs/Wrench, body frame) -> core wrench (1,4) [T N, tau FRD N m].
    FRD: force = [0, 0, -T]; FLU: force = [0, 0, +T], torque FLU."""
    if frame == "flu_enu":
        return np.array([[w.force.z, w.torque.x, -w.torque.y, -w.torque.z]], dtype=float)
    return wrench_cmd_from_msg(w)


def motor_thrusts_from_msg(m, units: str, curve: ThrustCurve, n_motors: int) -> np.ndarray:
    """pifdi_msgs/MotorCommands -> per-motor thrust (1,N) [N] from ``thrust_n`` (units
    ``newton``) or from ``normalized`` through the thrust curve (units ``normalized``)."""
    raw = np.asarray(m.thrust_n if units == "newton" else m.normalized, dtype=float)
    if raw.size != n_motors:
        raise ValueError(f"{raw.size} motor values, the airframe has {n_motors} motors")
    return (raw if units == "newton" else curve(raw))[None]


def thrust_curve_from(opts: Mapping[str, Any], airframe) -> ThrustCurve:
    f_max = float(opts.get("thrust_curve.max_thrust_n", 0.0))
    return ThrustCurve(f_max if f_max > 0 else airframe.f_max_n, float(opts.get("thrust_curve.linear_fraction", 1.0)))
