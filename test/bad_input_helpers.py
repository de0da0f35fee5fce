"""A test publisher process for the bad-input tests: publishes hover inputs (imu, odom,
cmd_wrench, motor_commands, FRD/NED) straight into the estimator nodes, with NaN /
duplicate / out-of-order / backward-jump / low-rate / silent phases, and records the
isolator's fault_status and /diagnostics as JSON.

    python test/bad_input_helpers.py inject {faults|rate_silent} OUT.json
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path


def inject(mode: str, out_path: str) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from pifdi_msgs.msg import FaultStatus, MotorCommands
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Imu

    rclpy.init()
    node = Node("bad_input_injector")
    qos = QoSProfile(depth=100)
    pubs = {"imu": node.create_publisher(Imu, "imu", qos), "odom": node.create_publisher(Odometry, "odom", qos),
            "cmd": node.create_publisher(WrenchStamped, "cmd_wrench", qos),
            "motors": node.create_publisher(MotorCommands, "motor_commands", qos)}
    statuses, diags = [], []

    def on_status(m):
        statuses.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, int(m.state), bool(m.detected),
                         int(m.faulty_motor), float(m.residual_norm_n_m), m.message))

    def on_diag(m):
        for d in m.status:
            diags.append((time.monotonic(), d.level[0] if isinstance(d.level, bytes) else int(d.level), d.name,
                          d.message, {kv.key: kv.value for kv in d.values}))

    node.create_subscription(FaultStatus, "fault_status", on_status, qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    ex = EventsExecutor()
    ex.add_node(node)
    need = {"imu": 2, "odom": 1, "cmd": 2, "motors": 1}
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end and not all(pubs[k].get_subscription_count() >= n for k, n in need.items()):
        ex.spin_once(timeout_sec=0.05)
    t_settle = time.monotonic() + 1.0
    while time.monotonic() < t_settle:
        ex.spin_once(timeout_sec=0.05)

    m_kg, g, n = 2.0, 9.81, 6
    f_h = m_kg * g / n
    f_max = 2.0 * m_kg * g / n
    nan = float("nan")

    def stamp(t):
        ns = int(round(t * 1e9))
        from builtin_interfaces.msg import Time
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def msgs(t, bad=None):
        i = Imu()
        i.header.stamp, i.header.frame_id = stamp(t), "base_link_frd"
        i.orientation.w = 1.0
        i.linear_acceleration.z = -g
        o = Odometry()
        o.header.stamp, o.header.frame_id, o.child_frame_id = stamp(t), "map_ned", "base_link_frd"
        o.pose.pose.orientation.w = 1.0
        w = WrenchStamped()
        w.header.stamp, w.header.frame_id = stamp(t), "base_link_frd"
        w.wrench.force.z = -m_kg * g
        mc = MotorCommands()
        mc.header.stamp, mc.header.frame_id = stamp(t), "base_link_frd"
        mc.thrust_n = [f_h] * n
        mc.normalized = [f_h / f_max] * n
        if bad == "imu":
            i.angular_velocity.x = nan
        elif bad == "odom":
            o.twist.twist.linear.x = float("inf")
        elif bad == "cmd":
            w.wrench.torque.y = nan
        elif bad == "motors":
            mc.thrust_n = [nan] + [f_h] * (n - 1)
        return {"imu": i, "odom": o, "cmd": w, "motors": mc}

    def publish(t, bad=None, skip=(), wall_dt=0.005):
        for k, m in msgs(t, bad).items():
            if k not in skip:
                pubs[k].publish(m)
        t_next = time.monotonic() + wall_dt
        while (now := time.monotonic()) < t_next:
            ex.spin_once(timeout_sec=t_next - now)

    def idle(s):
        t_next = time.monotonic() + s
        while time.monotonic() < t_next:
            ex.spin_once(timeout_sec=0.05)

    dt = 0.002
    marks = {}
    if mode == "faults":
        bad_at = {600: "imu", 610: "odom", 620: "cmd", 630: "motors"}
        for k in range(900):
            publish(k * dt, bad_at.get(k))
            if k == 641:       # duplicate of 641's imu, then an out-of-order one (645 < 650)
                pubs["imu"].publish(msgs(k * dt)["imu"])
            if k == 650:
                pubs["imu"].publish(msgs(645 * dt)["imu"])
        marks["reset_wall"] = time.monotonic()
        for k in range(300):   # a sim restart: stamps start again at 0
            publish(k * dt)
        idle(1.5)
    elif mode == "rate_silent":
        for k in range(500):   # 100 Hz stamps, configured 500 Hz
            publish(k * 0.01)
        idle(1.2)
        marks["silent_wall"] = time.monotonic()
        t0 = 5.0
        for k in range(700):   # odom silent from here on
            publish(t0 + k * dt, skip=("odom",))
        idle(1.5)
    Path(out_path).write_text(json.dumps({"status": statuses, "diagnostics": diags, "marks": marks},
                                         default=lambda x: None if isinstance(x, float) and math.isnan(x) else x))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "inject":
        inject(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)
