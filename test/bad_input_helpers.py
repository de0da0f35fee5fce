"""A test publisher process for the bad-input tests: publishes hover inputs (imu, odom,
cmd_wrench, motor_commands, FRD/NED) straight into the estimator nodes, with NaN /
duplicate / out-of-order / backward-jump / low-rate / silent / stray-stamp / implausible /
paused-node phases, and records the isolator's fault_status and /diagnostics as JSON.

    python test/bad_input_helpers.py inject MODE OUT.json [PID]

MODE: faults, rate_silent (plain hover); stray, implausible, pause (PID: the DOB process to
SIGSTOP), latch (a rolling hover with a fault: :class:`Stream`). The same messages go
through the estimator classes in-process with :func:`in_process` (the reference).
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

M_KG, G, N_MOTORS = 2.0, 9.81, 6
F_HOVER = M_KG * G / N_MOTORS
F_MAX = 2.0 * M_KG * G / N_MOTORS
J_X = 0.02                  # airframe.inertia_kg_m2[0], roll [kg m^2]
DT = 0.002                  # stamp step [s] (fdi.rate_hz 500)


def _stamp(t):
    from builtin_interfaces.msg import Time
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class Stream:
    """Hover inputs at stamp t [s]: level attitude, zero velocity, hover thrust; with
    ``roll_rate_rad_s`` > 0 a 1 Hz roll-rate oscillation p = A sin(2 pi t) and the command
    torque J_x dp/dt that makes it (no disturbance); from ``fault_t_s`` on a command roll
    torque of ``fault_torque_n_m`` more that the vehicle does not follow (a moment the motors
    do not give: a thrust fault to the estimators)."""

    def __init__(self, roll_rate_rad_s: float = 0.0, fault_t_s: float = math.inf, fault_torque_n_m: float = 0.5):
        from geometry_msgs.msg import WrenchStamped
        from nav_msgs.msg import Odometry
        from pifdi_msgs.msg import MotorCommands
        from sensor_msgs.msg import Imu
        self.types = {"imu": Imu, "odom": Odometry, "cmd": WrenchStamped, "motors": MotorCommands}
        self.A, self.fault_t_s, self.fault_torque = roll_rate_rad_s, fault_t_s, fault_torque_n_m

    def msgs(self, t: float, bad: str | None = None) -> dict:
        nan = float("nan")
        T = self.types
        w = 2 * math.pi
        i = T["imu"]()
        i.header.stamp, i.header.frame_id = _stamp(t), "base_link_frd"
        i.orientation.w = 1.0
        i.angular_velocity.x = self.A * math.sin(w * t)
        i.linear_acceleration.z = -G
        o = T["odom"]()
        o.header.stamp, o.header.frame_id, o.child_frame_id = _stamp(t), "map_ned", "base_link_frd"
        o.pose.pose.orientation.w = 1.0
        o.twist.twist.angular.x = i.angular_velocity.x
        c = T["cmd"]()
        c.header.stamp, c.header.frame_id = _stamp(t), "base_link_frd"
        c.wrench.force.z = -M_KG * G
        c.wrench.torque.x = J_X * self.A * w * math.cos(w * t) + (self.fault_torque if t >= self.fault_t_s else 0.0)
        mc = T["motors"]()
        mc.header.stamp, mc.header.frame_id = _stamp(t), "base_link_frd"
        mc.thrust_n = [F_HOVER] * N_MOTORS
        mc.normalized = [F_HOVER / F_MAX] * N_MOTORS
        out = {"imu": i, "odom": o, "cmd": c, "motors": mc}
        if bad:
            BAD[bad](out, nan)
        return out


def _frame(m, nan):
    m["imu"].header.frame_id = "base_link"


BAD = {   # a bad value in one input (the NaN is in the gyro, which only the DOB reads)
    "imu": lambda m, nan: setattr(m["imu"].angular_velocity, "x", nan),
    "odom": lambda m, nan: setattr(m["odom"].twist.twist.linear, "x", float("inf")),
    "cmd": lambda m, nan: setattr(m["cmd"].wrench.torque, "y", nan),
    "motors": lambda m, nan: setattr(m["motors"], "thrust_n", [nan] + [F_HOVER] * (N_MOTORS - 1)),
    "huge_torque": lambda m, nan: setattr(m["cmd"].wrench.torque, "y", 1e308),
    "huge_gyro": lambda m, nan: setattr(m["imu"].angular_velocity, "x", 1e4),
    "zero_quaternion": lambda m, nan: setattr(m["imu"].orientation, "w", 0.0),
    "huge_motor": lambda m, nan: setattr(m["motors"], "thrust_n", [1e6] + [F_HOVER] * (N_MOTORS - 1)),
    "frame": _frame,
}


def stray_imu(t_wall: float, nan: bool):
    """An Imu stamped with the wall clock (an intruder among simulation stamps)."""
    m = Stream().msgs(0.0)["imu"]
    m.header.stamp = _stamp(t_wall)
    if nan:
        m.angular_velocity.x = float("nan")
    return m


# ------------------------------------------------------------------ the phases of each mode
def plan(mode: str):
    """(stream, [(k, bad)], extras) of a mode: samples k at stamps k * DT (a list of k),
    the bad input of some samples, and what else happens at some k."""
    if mode == "stray":
        s = Stream(1.0, fault_t_s=2.0)
        extra = {300: ["stray_nan"], 400: ["stray_valid"]}
        for k in range(500, 1500):       # a flood: a NaN Imu with a wall-clock stamp after every sample
            extra.setdefault(k, []).append("stray_nan")
        for k in range(500, 1500, 50):   # and 20 valid ones
            extra[k].append("stray_valid")
        return s, list(range(1500)), {}, extra
    if mode == "implausible":
        s = Stream(1.0, fault_t_s=2.0)
        bad = {k: "huge_torque" for k in range(300, 350)}
        bad.update({k: "huge_gyro" for k in range(400, 410)})
        bad.update({420: "zero_quaternion"})
        bad.update({k: "huge_motor" for k in range(430, 440)})
        bad.update({k: "frame" for k in range(450, 470)})
        return s, list(range(1500)), bad, {}
    if mode == "pause":
        return Stream(2.0, fault_t_s=3.5), list(range(2250)), {}, {500: ["stop"], 1000: ["cont"]}
    if mode == "gap":                    # in-process: 1 s of every input cut
        return Stream(2.0, fault_t_s=3.5), list(range(500)) + list(range(1125, 2250)), {}, {}
    raise ValueError(mode)


def in_process(mode: str, opts_extra=None) -> list[tuple]:
    """The messages of ``mode`` (without its stray messages and pause) through the three
    estimator classes in this process: [(stamp, state, detected, motor, kind, message)]."""
    import logging
    from pifdi_estimators.nodes.dob_node import DobEstimator
    from pifdi_estimators.nodes.fault_isolator_node import IsolatorEstimator
    from pifdi_estimators.nodes.wind_ekf_node import WindEstimator
    from pifdi_estimators.ros.parameters import edge_defaults
    from pifdi_estimators.schema import ESTIMATOR_SCHEMA
    params = ESTIMATOR_SCHEMA.defaults()
    o = {**edge_defaults(("imu", "odom", "cmd_wrench", "motor_commands")), **(opts_extra or {})}
    log = logging.getLogger("bad_input.in_process")
    wind, dob, iso = WindEstimator(params, o, log), DobEstimator(params, o, log), IsolatorEstimator(params, o, log)
    out = []
    wind.emit = lambda name, m: iso.handler("wind")(m) if name == "wind_moment" else None
    dob.emit = lambda name, m: iso.handler("dist")(m)
    iso.emit = lambda name, m: out.append(_status_row(m)) if name == "fault_status" else None
    stream, ks, bad, _ = plan(mode)
    for k in ks:
        m = stream.msgs(k * DT, bad.get(k))
        for key, est in (("imu", wind), ("imu", dob), ("odom", wind), ("cmd", wind), ("cmd", dob),
                         ("motors", iso)):
            est.handler(key)(m[key])
    return out


def _status_row(m) -> tuple:
    """(stamp [s], state, detected, motor, residual [N m], message, kind)."""
    return (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, int(m.state), bool(m.detected), int(m.faulty_motor),
            float(m.residual_norm_n_m), m.message, int(m.fault_kind))


# ------------------------------------------------------------------ the publisher process
class Injector:
    """The publisher node: inputs out, fault_status and /diagnostics in (with wall times)."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from pifdi_msgs.msg import FaultStatus
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile
        rclpy.init()
        self.node = node = Node("bad_input_injector")
        qos = QoSProfile(depth=100)
        types = Stream().types
        self.pubs = {"imu": node.create_publisher(types["imu"], "imu", qos),
                     "odom": node.create_publisher(types["odom"], "odom", qos),
                     "cmd": node.create_publisher(types["cmd"], "cmd_wrench", qos),
                     "motors": node.create_publisher(types["motors"], "motor_commands", qos)}
        self.statuses, self.diags, self.marks = [], [], {}
        node.create_subscription(FaultStatus, "fault_status", self.on_status, qos)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diag, 100)
        self.ex = EventsExecutor()
        self.ex.add_node(node)

    def on_status(self, m):
        self.statuses.append(_status_row(m) + (time.monotonic(), float(m.severity_fraction)))

    def on_diag(self, m):
        for d in m.status:
            self.diags.append((time.monotonic(), d.level[0] if isinstance(d.level, bytes) else int(d.level), d.name,
                               d.message, {kv.key: kv.value for kv in d.values}))

    def wait_for_nodes(self, idle_s: float = 1.0) -> None:
        need = {"imu": 2, "odom": 1, "cmd": 2, "motors": 1}
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and not all(self.pubs[k].get_subscription_count() >= n
                                                   for k, n in need.items()):
            self.ex.spin_once(timeout_sec=0.05)
        self.idle(idle_s)

    def publish(self, msgs: dict, skip=(), wall_dt: float = 0.005) -> None:
        for k, m in msgs.items():
            if k not in skip:
                self.pubs[k].publish(m)
        self.idle(wall_dt, 0.005)

    def idle(self, s: float, step: float = 0.05) -> None:
        t_next = time.monotonic() + s
        while (now := time.monotonic()) < t_next:
            self.ex.spin_once(timeout_sec=min(step, t_next - now))

    def call_reset(self, timeout_s: float = 10.0) -> tuple[bool, str]:
        from std_srvs.srv import Trigger
        cli = self.node.create_client(Trigger, "fault_isolator/reset")   # its ~/reset, in our namespace
        if not cli.wait_for_service(timeout_sec=timeout_s):
            return False, "no fault_isolator/reset service"
        fut = cli.call_async(Trigger.Request())
        t_end = time.monotonic() + timeout_s
        while not fut.done() and time.monotonic() < t_end:
            self.ex.spin_once(timeout_sec=0.05)
        return (bool(fut.result().success), fut.result().message) if fut.done() else (False, "no response")

    def write(self, out_path: str) -> None:
        Path(out_path).write_text(json.dumps({"status": self.statuses, "diagnostics": self.diags, "marks": self.marks},
                                             default=lambda x: None if isinstance(x, float) and math.isnan(x) else x))
        self.node.destroy_node()
        import rclpy
        rclpy.try_shutdown()


def _plain(inj: Injector, mode: str) -> None:
    """The plain-hover modes (faults, rate_silent)."""
    s, pubs = Stream(), inj.pubs
    if mode == "faults":
        bad_at = {600: "imu", 610: "odom", 620: "cmd", 630: "motors"}
        for k in range(900):
            inj.publish(s.msgs(k * DT, bad_at.get(k)))
            if k == 641:       # duplicate of 641's imu, then an out-of-order one (645 < 650)
                pubs["imu"].publish(s.msgs(k * DT)["imu"])
            if k == 650:
                pubs["imu"].publish(s.msgs(645 * DT)["imu"])
        inj.marks["reset_wall"] = time.monotonic()
        for k in range(300):   # a sim restart: stamps start again at 0
            inj.publish(s.msgs(k * DT))
        inj.idle(1.5)
    elif mode == "rate_silent":
        for k in range(500):   # 100 Hz stamps, configured 500 Hz
            inj.publish(s.msgs(k * 0.01))
        inj.idle(1.2)
        inj.marks["silent_wall"] = time.monotonic()
        for k in range(700):   # odom silent from here on
            inj.publish(s.msgs(5.0 + k * DT), skip=("odom",))
        inj.idle(1.5)


def _planned(inj: Injector, mode: str, pid: int | None) -> None:
    import os
    import signal
    stream, ks, bad, extra = plan(mode)
    for k in ks:
        for what in extra.get(k, ()):
            if what.startswith("stray"):
                inj.pubs["imu"].publish(stray_imu(time.time(), what == "stray_nan"))
            elif pid is not None:
                os.kill(pid, signal.SIGSTOP if what == "stop" else signal.SIGCONT)
                inj.marks[f"{what}_wall"] = time.monotonic()
        inj.publish(stream.msgs(k * DT, bad.get(k)))
    inj.idle(1.5)


def _latch(inj: Injector) -> None:
    """Start-up NO_DATA, a fault declared, silence, a restart (stamps from 0 again), ~/reset."""
    inj.marks["start_wall"] = time.monotonic()
    inj.idle(2.5)                                   # nothing published yet: start-up NO_DATA
    s = Stream(1.0, fault_t_s=2.0)
    inj.marks["stream_wall"] = time.monotonic()
    for k in range(1500):
        inj.publish(s.msgs(k * DT))
    inj.marks["silent_wall"] = time.monotonic()
    inj.idle(2.5)                                   # silent: NO_DATA keeps the fault
    inj.marks["restart_wall"] = time.monotonic()
    calm = Stream(1.0)
    for k in range(600):                            # a restart, no fault: the fault stays latched
        inj.publish(calm.msgs(k * DT))
    inj.marks["reset_wall"] = time.monotonic()
    inj.marks["reset_response"] = inj.call_reset()
    inj.marks["after_reset_wall"] = time.monotonic()
    for k in range(600, 1500):                      # re-armed: no fault, none declared
        inj.publish(calm.msgs(k * DT))
    inj.marks["end_wall"] = time.monotonic()
    inj.idle(1.0)


def inject(mode: str, out_path: str, pid: int | None = None) -> None:
    inj = Injector()
    inj.wait_for_nodes(idle_s=0.0 if mode == "latch" else 1.0)
    if mode in ("faults", "rate_silent"):
        _plain(inj, mode)
    elif mode == "latch":
        _latch(inj)
    else:
        _planned(inj, mode, pid)
    inj.write(out_path)


if __name__ == "__main__":
    if len(sys.argv) in (4, 5) and sys.argv[1] == "inject":
        inject(sys.argv[2], sys.argv[3], int(sys.argv[4]) if len(sys.argv) == 5 else None)
    else:
        sys.exit(__doc__)
