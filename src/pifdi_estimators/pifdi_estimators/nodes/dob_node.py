"""``pifdi-dob``: the disturbance observer (eq. 3) as a ROS 2 node.

Subscribes ``imu`` (sensor_msgs/Imu, gyro) and ``cmd_wrench`` (WrenchStamped) — or, with
``command_source: motors``, ``motor_commands`` through the allocation matrix — pairs them
by exact stamp, calls :class:`pifdi_estimators.pipeline.DobStage` and publishes
``disturbance`` (geometry_msgs/WrenchStamped, torque = d_total FRD, N m). Edge handling
(frames, QoS, bad samples, /diagnostics per input) as in the wind EKF node.
"""
from __future__ import annotations

import sys

from rclpy.node import Node

from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.pipeline import DobStage, FdiConfig

from ..ros.battery import battery_input, scaled_curve
from ..ros.conversions import (FRAME_BODY, imu_from_msg, motor_thrusts_from_msg, thrust_curve_from,
                               wrench_cmd_from_msg_frame)
from ..ros.parameters import MODEL_SECTIONS, declare_model_parameters, node_options
from ..ros.runner import Estimator, EstimatorNodeBase, run_node
from .wind_ekf_node import EDGE, input_topics as _wind_topics

NODE_NAME = "dob"


def input_topics(opts) -> tuple[str, ...]:
    return tuple(t for t in _wind_topics(opts) if t != "odom")


class DobEstimator(Estimator):
    node_name = NODE_NAME

    def __init__(self, params, opts, log, node_name=None):
        from geometry_msgs.msg import WrenchStamped
        from pifdi_msgs.msg import MotorCommands
        from sensor_msgs.msg import Imu
        self.af = build_airframe(params)
        cfg = FdiConfig.from_params(params)
        self.stage = DobStage(self.af, cfg, 1)
        frame = opts.get("input_frame", "frd_ned")
        self.input_types = {"imu": ("imu", Imu)}
        self.extractors = {"imu": lambda m: imu_from_msg(m, frame)[0]}
        self.quantities = {"imu": ("angular_rate",), "cmd": ("command_wrench",)}
        self.frames = {"imu": "body", "cmd": "body"}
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
        self.outputs = {"disturbance": ("disturbance", WrenchStamped)}
        super().__init__(opts, log, cfg.fdi.rate_hz, node_name)

    def reset(self) -> None:
        self.stage.reset()

    def step(self, ns, v) -> None:
        d = self.stage.step(ns * 1e-9, v["imu"], v["cmd"])
        self.emit_wrench("disturbance", ns, FRAME_BODY, d[0])


class DobNode(EstimatorNodeBase, Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        params = declare_model_parameters(self, MODEL_SECTIONS)
        opts = node_options(self, EDGE, input_topics)
        est = DobEstimator(params, opts, self.get_logger(), self.get_name())
        self.setup_edge(est, opts)
        self.get_logger().info(f"DOB ready (tau {est.stage.cfg.dob.tau_s} s; inputs {opts['input_frame']}, "
                               f"command from {opts['command_source']})")


def main(args=None) -> int:
    return run_node(NODE_NAME, DobNode, args)


if __name__ == "__main__":
    sys.exit(main())
