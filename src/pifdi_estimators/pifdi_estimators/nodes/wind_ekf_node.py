"""``pifdi-wind-ekf``: the wind EKF (eq. 1) and wind moment (eq. 2) as a ROS 2 node.

Subscribes ``imu`` (sensor_msgs/Imu), ``odom`` (nav_msgs/Odometry, twist in the body
frame) and ``cmd_wrench`` (geometry_msgs/WrenchStamped) — or, with
``command_source: motors``, ``motor_commands`` (pifdi_msgs/MotorCommands) through the
allocation matrix — pairs them by exact stamp, calls
:class:`pifdi_estimators.pipeline.WindStage` and publishes ``wind_velocity``
(geometry_msgs/Vector3Stamped, NED, m/s) and ``wind_moment`` (WrenchStamped, torque =
d_wind FRD, N m), both with the input stamp. ``input_frame: flu_enu`` converts REP-103
inputs at the edge; bad samples are rejected before the core (see ros.sync.InputFrontEnd);
/diagnostics has one status per input.

With ``wind_ekf.measurement: body_3d`` the node also subscribes ``fault_status``
(pifdi_msgs/FaultStatus, the isolator's output): while a loss or gain is declared it
takes the reported ``severity_n`` off its thrust model, and after a complete failure it
freezes its vertical wind channel, so the thrust the faulty motor lost is not taken for
an updraft. This is the graph's only feedback edge; it is not part of the stamp pairing
(the last status received is used). With ``wind_ekf.publish_air_data`` it publishes
``air_data`` (pifdi_msgs/AirData: estimated airspeed and thrust deficit, input stamp),
which the isolator's airspeed-scheduled threshold and sign test need.
"""
from __future__ import annotations

import sys

import numpy as np
from rclpy.node import Node

from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.pipeline import FdiConfig, WindStage

from ..ros.battery import battery_input, scaled_curve, uses_battery
from ..ros.conversions import (FRAME_BODY, FRAME_WORLD, header, imu_from_msg, motor_thrusts_from_msg, stamp_from_ns,
                               thrust_curve_from, vec_to_msg, velocity_ned_from_odom, wrench_cmd_from_msg_frame)
from ..ros.parameters import MODEL_SECTIONS, declare_model_parameters, node_options
from ..ros.qos import input_qos
from ..ros.runner import Estimator, EstimatorNodeBase, run_node
from ..ros.sync import EDGE_CHECKS

NODE_NAME = "wind_ekf"
EDGE = ("sync_queue_size", "sync_mode", "sync_max_age_s", "input_frame", "command_source", "motor_command_units",
        "thrust_curve.max_thrust_n", "thrust_curve.linear_fraction", "thrust_curve.reference_voltage_v",
        "stale_timeout_s", "diagnostic_period_s", "rate_tolerance", "hardware_id") + EDGE_CHECKS


def input_topics(opts) -> tuple[str, ...]:
    cmd = "cmd_wrench" if opts.get("command_source", "wrench") == "wrench" else "motor_commands"
    return ("imu", "odom", cmd) + (("battery",) if uses_battery(opts, True) else ())


class WindEstimator(Estimator):
    node_name = NODE_NAME

    def __init__(self, params, opts, log, node_name=None):
        from geometry_msgs.msg import Vector3Stamped, WrenchStamped
        from nav_msgs.msg import Odometry
        from pifdi_msgs.msg import AirData, MotorCommands
        from sensor_msgs.msg import Imu
        self.af = build_airframe(params)
        cfg = FdiConfig.from_params(params)
        self.stage = WindStage(self.af, cfg, 1)
        frame = opts.get("input_frame", "frd_ned")
        self.input_types = {"imu": ("imu", Imu), "odom": ("odom", Odometry)}
        self.extractors = {"imu": lambda m: imu_from_msg(m, frame)[1:],
                           "odom": lambda m: velocity_ned_from_odom(m, frame)}
        self.quantities = {"imu": ("specific_force", "quaternion"), "odom": ("velocity",), "cmd": ("command_wrench",)}
        self.frames = {"imu": "body", "odom": ("world", "body"), "cmd": "body"}
        self.battery = battery_input(opts, True, log)         # None: off (no battery input)
        if opts.get("command_source", "wrench") == "wrench":
            self.input_types["cmd"] = ("cmd_wrench", WrenchStamped)
            self.extractors["cmd"] = lambda m: wrench_cmd_from_msg_frame(m.wrench, frame)
        else:
            curve, units, A = (scaled_curve(self.battery, thrust_curve_from(opts, self.af)),
                               opts.get("motor_command_units", "newton"), self.af.allocation)
            self.input_types["cmd"] = ("motor_commands", MotorCommands)
            self.extractors["cmd"] = lambda m: motor_thrusts_from_msg(m, units, curve, self.af.n_motors) @ A.T
        if self.battery is not None:
            self.battery.register(self)
        self.outputs = {"wind_velocity": ("wind_velocity", Vector3Stamped),
                        "wind_moment": ("wind_moment", WrenchStamped)}
        self.AirData = AirData if cfg.wind_ekf.publish_air_data else None
        if self.AirData is not None:
            self.outputs["air_data"] = ("air_data", AirData)
        self.fault_declared = np.zeros(1, dtype=bool)     # last fault_status.detected (body_3d feedback)
        self.lost_thrust_n = np.full(1, np.nan)           # its severity_n for a loss or gain [N]
        super().__init__(opts, log, cfg.fdi.rate_hz, node_name)

    @property
    def needs_fault_status(self) -> bool:
        return self.stage.three_d

    def on_fault_status(self, msg) -> None:
        self.fault_declared[:] = bool(msg.detected)
        known = msg.detected and msg.fault_kind in (msg.KIND_LOSS, msg.KIND_GAIN)
        self.lost_thrust_n[:] = float(msg.severity_n) if known else np.nan

    def reset(self) -> None:
        self.stage.reset()
        self.fault_declared[:] = False
        self.lost_thrust_n[:] = np.nan

    def step(self, ns, v) -> None:
        f_b, q = v["imu"]
        wind, d_wind = self.stage.step(ns * 1e-9, f_b, q, v["odom"], v["cmd"], fault_declared=self.fault_declared,
                                       lost_thrust_n=self.lost_thrust_n)
        self.emit_vector3("wind_velocity", ns, FRAME_WORLD, wind[0])
        self.emit_wrench("wind_moment", ns, FRAME_BODY, d_wind[0])
        if self.AirData is not None:
            a = self.AirData(header=header(stamp_from_ns(ns), FRAME_WORLD),
                             airspeed_m_s=float(self.stage.airspeed_m_s[0]),
                             thrust_deficit_n=float(self.stage.thrust_deficit_n[0]),
                             vertical_frozen=bool(self.stage.three_d and self.fault_declared[0]
                                                  and not np.isfinite(self.lost_thrust_n[0])))
            vec_to_msg(wind[0], a.wind_n_m_s)
            self.emit("air_data", a)


class WindEkfNode(EstimatorNodeBase, Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        params = declare_model_parameters(self, MODEL_SECTIONS)
        opts = node_options(self, EDGE, input_topics)
        est = WindEstimator(params, opts, self.get_logger(), self.get_name())
        self.setup_edge(est, opts)
        if est.needs_fault_status:
            from pifdi_msgs.msg import FaultStatus
            self.create_subscription(FaultStatus, "fault_status", est.on_fault_status, input_qos("reliable", 10))
        self.get_logger().info(f"wind EKF ready ({est.stage.cfg.wind_ekf.backend}, "
                               f"{est.stage.cfg.wind_ekf.measurement}; "
                               f"inputs {opts['input_frame']}, command from {opts['command_source']})")


def main(args=None) -> int:
    return run_node(NODE_NAME, WindEkfNode, args)


if __name__ == "__main__":
    sys.exit(main())
