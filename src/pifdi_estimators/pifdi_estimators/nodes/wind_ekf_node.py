"""``pifdi-wind-ekf``: the wind EKF (eq. 1) and wind moment (eq. 2) as a ROS 2 node.

Subscribes ``imu`` (sensor_msgs/Imu), ``odom`` (nav_msgs/Odometry, twist in the body
frame) and ``cmd_wrench`` (geometry_msgs/WrenchStamped), pairs them by exact stamp,
calls :class:`pifdi_estimators.pipeline.WindStage` and publishes ``wind_velocity``
(geometry_msgs/Vector3Stamped, NED, m/s) and ``wind_moment`` (WrenchStamped, torque =
d_wind FRD, N m), both with the input stamp.
"""
from __future__ import annotations

import sys

from rclpy.node import Node

from pifdi_estimators._checks import InputError
from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.frames import quat_to_rotmat
from pifdi_estimators.pipeline import FdiConfig, WindStage

from . import _common as c

NODE_NAME = "wind_ekf"


class WindEkfNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        params = c.declare_model_parameters(self, ("airframe", "fdi", "wind_ekf"))
        depth = c.declare(self, "sync_queue_size", 50, "stamps buffered while pairing imu/odom/cmd_wrench [-]")
        self.stage = WindStage(build_airframe(params), FdiConfig.from_params(params), 1)
        from geometry_msgs.msg import Vector3Stamped, WrenchStamped
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import Imu
        qos = c.data_qos()
        self.pub_wind = self.create_publisher(Vector3Stamped, "wind_velocity", qos)
        self.pub_moment = self.create_publisher(WrenchStamped, "wind_moment", qos)
        self.sync = c.StampSync(("imu", "odom", "cmd"), self._on_set, int(depth))
        self.create_subscription(Imu, "imu", lambda m: self.sync.add("imu", m), qos)
        self.create_subscription(Odometry, "odom", lambda m: self.sync.add("odom", m), qos)
        self.create_subscription(WrenchStamped, "cmd_wrench", lambda m: self.sync.add("cmd", m), qos)
        self.Vector3Stamped = Vector3Stamped
        self.get_logger().info(f"wind EKF ready ({self.stage.cfg.ekf_backend}, {self.stage.cfg.ekf_measurement})")

    def _on_set(self, stamp, msgs) -> None:
        imu, odom, cmd = msgs["imu"], msgs["odom"], msgs["cmd"]
        q = c.quat_from_msg(imu.orientation)
        # odometry twist is in the child (body) frame; the core wants NED: rotate with the
        # odometry's own orientation
        q_odom = c.quat_from_msg(odom.pose.pose.orientation)
        v_n = (quat_to_rotmat(q_odom)[0] @ c.vec_from_msg(odom.twist.twist.linear)[0])[None]
        try:
            wind, d_wind = self.stage.step(c.stamp_s(stamp), c.vec_from_msg(imu.linear_acceleration), q, v_n,
                                           c.wrench_cmd_from_msg(cmd.wrench))
        except InputError as exc:
            self.get_logger().error(f"input rejected at t={c.stamp_s(stamp):.4f} s: {exc}", throttle_duration_sec=1.0)
            return
        m = self.Vector3Stamped(header=c.header(stamp, c.FRAME_WORLD))
        c.vec_to_msg(wind[0], m.vector)
        self.pub_wind.publish(m)
        self.pub_moment.publish(c.wrench_stamped(c.header(stamp, c.FRAME_BODY), d_wind[0]))


def main(args=None) -> int:
    return c.run_node(NODE_NAME, WindEkfNode, args)


if __name__ == "__main__":
    sys.exit(main())
