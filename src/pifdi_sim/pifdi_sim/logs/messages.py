"""A :class:`FlightLog` and its normalised commands -> the bag's records (rclpy CDR).

Every message carries its own log stamp (``t_us`` * 1000 ns since the autopilot's boot):

* ``/imu`` (sensor_msgs/Imu, ``base_link_frd``): gyro, specific force and the attitude
  (body FRD -> NED) interpolated (slerp) from the attitude messages to the IMU stamp;
  covariances 0 (unknown);
* ``/odom`` (nav_msgs/Odometry, ``map_ned`` / child ``base_link_frd``): the EKF position,
  the attitude at the velocity stamp, the velocity rotated into the body frame (nav_msgs'
  convention, what ``velocity_ned_from_odom`` reads back) and the gyro nearest in time;
* ``/motor_commands`` (pifdi_msgs/MotorCommands, ``base_link_frd``): ``normalized`` u in
  [0, 1] in pifdi's motor order, ``thrust_n`` = f_max s(V) (a u + (1 - a) u^2) with the params
  file's f_max (s(V) of the latest voltage at or before the command: 1 without a reference
  voltage);
* ``/battery`` (sensor_msgs/BatteryState): the logged voltage and current (nan when not
  logged), the other measurements nan (unknown), ``present`` true;
* ``/log_events`` (diagnostic_msgs/DiagnosticArray, one status a message): the log's events,
  level OK / WARN / ERROR, name ``<autopilot>: <source>``, message = the text.
"""
from __future__ import annotations

from typing import Iterator

import numpy as np

from .common import FlightLog, rotate_ned_to_body, slerp_at

FRAME_BODY, FRAME_WORLD = "base_link_frd", "map_ned"
TOPICS = {"/imu": "sensor_msgs/msg/Imu", "/odom": "nav_msgs/msg/Odometry",
          "/motor_commands": "pifdi_msgs/msg/MotorCommands", "/log_events": "diagnostic_msgs/msg/DiagnosticArray",
          "/battery": "sensor_msgs/msg/BatteryState"}


def _stamp(t_us: int):
    from builtin_interfaces.msg import Time
    ns = int(t_us) * 1000
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _set_vec(v, a) -> None:
    v.x, v.y, v.z = float(a[0]), float(a[1]), float(a[2])


def _set_quat(q, a) -> None:
    q.w, q.x, q.y, q.z = float(a[0]), float(a[1]), float(a[2]), float(a[3])


def imu_records(log: FlightLog) -> Iterator[tuple[str, str, int, bytes]]:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    q = slerp_at(log.att_t_us, log.att_q, log.imu_t_us)
    m = Imu()
    m.header.frame_id = FRAME_BODY
    for k, t in enumerate(log.imu_t_us):
        m.header.stamp = _stamp(t)
        _set_quat(m.orientation, q[k])
        _set_vec(m.angular_velocity, log.gyro[k])
        _set_vec(m.linear_acceleration, log.accel[k])
        yield "/imu", TOPICS["/imu"], int(t) * 1000, serialize_message(m)


def odom_records(log: FlightLog) -> Iterator[tuple[str, str, int, bytes]]:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    q = slerp_at(log.att_t_us, log.att_q, log.vel_t_us)
    v_b = rotate_ned_to_body(q, log.vel_ned)
    k_gyro = np.clip(np.searchsorted(log.imu_t_us, log.vel_t_us), 0, len(log.imu_t_us) - 1)
    m = Odometry()
    m.header.frame_id, m.child_frame_id = FRAME_WORLD, FRAME_BODY
    for k, t in enumerate(log.vel_t_us):
        m.header.stamp = _stamp(t)
        _set_vec(m.pose.pose.position, log.pos_ned[k])
        _set_quat(m.pose.pose.orientation, q[k])
        _set_vec(m.twist.twist.linear, v_b[k])
        _set_vec(m.twist.twist.angular, log.gyro[k_gyro[k]])
        yield "/odom", TOPICS["/odom"], int(t) * 1000, serialize_message(m)


def motor_records(t_us: np.ndarray, u: np.ndarray, thrust_n: np.ndarray) -> Iterator[tuple[str, str, int, bytes]]:
    from pifdi_msgs.msg import MotorCommands
    from rclpy.serialization import serialize_message
    m = MotorCommands()
    m.header.frame_id = FRAME_BODY
    for k, t in enumerate(t_us):
        m.header.stamp = _stamp(t)
        m.normalized = [float(x) for x in u[k]]
        m.thrust_n = [float(x) for x in thrust_n[k]]
        yield "/motor_commands", TOPICS["/motor_commands"], int(t) * 1000, serialize_message(m)


def battery_records(log: FlightLog) -> Iterator[tuple[str, str, int, bytes]]:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import BatteryState
    nan = float("nan")
    m = BatteryState(temperature=nan, charge=nan, capacity=nan, design_capacity=nan, percentage=nan, present=True,
                     power_supply_status=BatteryState.POWER_SUPPLY_STATUS_UNKNOWN)
    m.header.frame_id = FRAME_BODY
    for k, t in enumerate(log.bat_t_us):
        m.header.stamp = _stamp(t)
        m.voltage, m.current = float(log.bat_voltage_v[k]), float(log.bat_current_a[k])
        yield "/battery", TOPICS["/battery"], int(t) * 1000, serialize_message(m)


def event_records(log: FlightLog) -> Iterator[tuple[str, str, int, bytes]]:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message
    levels = {"info": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}
    for t, level, source, text in log.events:
        m = DiagnosticArray()
        m.header.stamp = _stamp(t)
        m.status = [DiagnosticStatus(level=levels.get(level, DiagnosticStatus.OK), name=f"{log.autopilot}: {source}",
                                     message=text, hardware_id=log.path.name,
                                     values=[KeyValue(key="t_s", value=f"{t * 1e-6:.6f}")])]
        yield "/log_events", TOPICS["/log_events"], int(t) * 1000, serialize_message(m)
