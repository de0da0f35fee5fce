"""``pifdi-dob``: the disturbance observer (eq. 3) as a ROS 2 node.

Subscribes ``imu`` (sensor_msgs/Imu, gyro) and ``cmd_wrench`` (WrenchStamped), pairs
them by exact stamp, calls :class:`pifdi_estimators.pipeline.DobStage` and publishes
``disturbance`` (geometry_msgs/WrenchStamped, torque = d_total FRD, N m).
"""
from __future__ import annotations

import sys

from rclpy.node import Node

from pifdi_estimators._checks import InputError
from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.pipeline import DobStage, FdiConfig

from . import _common as c

NODE_NAME = "dob"


class DobNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        params = c.declare_model_parameters(self, ("airframe", "fdi", "dob"))
        depth = c.declare(self, "sync_queue_size", 50, "stamps buffered while pairing imu/cmd_wrench [-]")
        self.stage = DobStage(build_airframe(params), FdiConfig.from_params(params), 1)
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import Imu
        qos = c.data_qos()
        self.pub = self.create_publisher(WrenchStamped, "disturbance", qos)
        self.sync = c.StampSync(("imu", "cmd"), self._on_set, int(depth))
        self.create_subscription(Imu, "imu", lambda m: self.sync.add("imu", m), qos)
        self.create_subscription(WrenchStamped, "cmd_wrench", lambda m: self.sync.add("cmd", m), qos)
        self.get_logger().info(f"DOB ready (tau {self.stage.cfg.dob_tau_s} s)")

    def _on_set(self, stamp, msgs) -> None:
        try:
            d = self.stage.step(c.stamp_s(stamp), c.vec_from_msg(msgs["imu"].angular_velocity),
                                c.wrench_cmd_from_msg(msgs["cmd"].wrench))
        except InputError as exc:
            self.get_logger().error(f"input rejected at t={c.stamp_s(stamp):.4f} s: {exc}", throttle_duration_sec=1.0)
            return
        self.pub.publish(c.wrench_stamped(c.header(stamp, c.FRAME_BODY), d[0]))


def main(args=None) -> int:
    return c.run_node(NODE_NAME, DobNode, args)


if __name__ == "__main__":
    sys.exit(main())
