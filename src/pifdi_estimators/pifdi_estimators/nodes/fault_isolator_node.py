"""``pifdi-fault-isolator``: residual (eq. 4), isolation (eq. 6), severity (eq. 7) and the
threshold detector as a ROS 2 node.

Subscribes ``disturbance`` (WrenchStamped, torque = d_total), ``wind_moment``
(WrenchStamped, torque = d_wind) and ``motor_commands`` (pifdi_msgs/MotorCommands),
pairs them by exact stamp, calls :class:`pifdi_estimators.pipeline.IsolatorStage` and
publishes, with the input stamp:

* ``fault_residual`` (WrenchStamped, torque = d_fault FRD, N m),
* ``fault_status`` (pifdi_msgs/FaultStatus), one per estimator step,
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) the way diagnostic_updater does it:
  one status named "<node name>: fault isolation", every ``diagnostic_period_s`` of wall
  time and immediately when the level changes. Levels: OK (no fault; also while the
  detector arms), WARN (residual above threshold, not yet declared; or inputs dropped),
  ERROR (fault declared, motor named), STALE (no input yet, or none for
  ``stale_timeout_s``).
"""
from __future__ import annotations

import sys
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from pifdi_estimators._checks import InputError
from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.pipeline import FdiConfig, IsolatorStage

from . import _common as c

NODE_NAME = "fault_isolator"

OK, WARN, ERROR, STALE = 0, 1, 2, 3      # diagnostic_msgs/DiagnosticStatus levels


class FaultIsolatorNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        params = c.declare_model_parameters(self, ("airframe", "fdi", "detector", "isolation"))
        depth = c.declare(self, "sync_queue_size", 50,
                          "stamps buffered while pairing disturbance/wind_moment/motor_commands [-]")
        self.hardware_id = c.declare(self, "hardware_id", "pifdi_multirotor",
                                     "hardware_id of the diagnostic status (the vehicle)")
        period = c.declare(self, "diagnostic_period_s", 1.0, "period of /diagnostics publication, wall time [s]")
        self.stale_s = c.declare(self, "stale_timeout_s", 2.0,
                                 "diagnostics go STALE after this long without input, wall time [s]")
        if not (isinstance(period, (int, float)) and period > 0):
            from pifdi_estimators.params import ParameterError
            raise ParameterError("diagnostic_period_s", f"must be > 0, got {period!r}")
        self.af = build_airframe(params)
        self.cfg = FdiConfig.from_params(params)
        self.stage = IsolatorStage(self.af, self.cfg, 1)
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from geometry_msgs.msg import WrenchStamped
        from pifdi_msgs.msg import FaultStatus, MotorCommands
        self.M = (DiagnosticArray, DiagnosticStatus, KeyValue, FaultStatus)
        qos = c.data_qos()
        self.pub_residual = self.create_publisher(WrenchStamped, "fault_residual", qos)
        self.pub_status = self.create_publisher(FaultStatus, "fault_status", qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.sync = c.StampSync(("dist", "wind", "motors"), self._on_set, int(depth))
        self.create_subscription(WrenchStamped, "disturbance", lambda m: self.sync.add("dist", m), qos)
        self.create_subscription(WrenchStamped, "wind_moment", lambda m: self.sync.add("wind", m), qos)
        self.create_subscription(MotorCommands, "motor_commands", lambda m: self.sync.add("motors", m), qos)
        self.last: object | None = None          # last FaultStatus
        self.last_input_wall = None
        self.samples = 0
        self.dropped_reported = 0
        self.level = None
        self.create_timer(float(period), self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"fault isolator ready ({self.af.n_motors} motors, threshold "
                               f"{self.stage.threshold_n_m:.3f} N m)")

    # -------------------------------------------------------------- estimator step
    def _on_set(self, stamp, msgs) -> None:
        t = c.stamp_s(stamp)
        f_cmd = np.asarray(msgs["motors"].thrust_n, dtype=float)
        if f_cmd.size != self.af.n_motors:
            self.get_logger().error(f"motor_commands has {f_cmd.size} thrusts, the airframe {self.af.n_motors}",
                                    throttle_duration_sec=1.0)
            return
        try:
            iso = self.stage.step(t, c.vec_from_msg(msgs["dist"].wrench.torque),
                                  c.vec_from_msg(msgs["wind"].wrench.torque), f_cmd[None])
        except InputError as exc:
            self.get_logger().error(f"input rejected at t={t:.4f} s: {exc}", throttle_duration_sec=1.0)
            return
        self.samples += 1
        self.last_input_wall = time.monotonic()
        FaultStatus = self.M[3]
        s = FaultStatus(header=c.header(stamp, c.FRAME_BODY))
        detected = bool(iso.detected[0])
        s.detected = detected
        s.state = FaultStatus.STATE_FAULT if detected else (FaultStatus.STATE_OK if iso.armed
                                                            else FaultStatus.STATE_NO_DATA)
        s.isolation_scores = [float(x) for x in iso.scores[0]]
        c.vec_to_msg(iso.d_fault_n_m[0], s.residual_n_m)
        s.residual_norm_n_m = float(iso.residual_norm_n_m[0])
        s.threshold_n_m = float(self.stage.threshold_n_m)
        if detected:
            s.faulty_motor = int(iso.motor_idx[0]) + 1
            s.severity_fraction = float(iso.severity_fraction[0])
            s.severity_n = float(iso.severity_n[0])
            s.detection_time = c.to_stamp(float(iso.detection_time_s[0]))
            s.message = (f"thrust fault on motor {s.faulty_motor}: {100 * s.severity_fraction:.1f} % "
                         f"({s.severity_n:.2f} N) lost, declared at {float(iso.detection_time_s[0]):.3f} s")
        elif not iso.armed:
            s.message = "detector arming"
        else:
            s.message = "no fault"
        if bool(iso.new_detection[0]):
            self.get_logger().error(s.message)
        self.pub_residual.publish(c.wrench_stamped(s.header, iso.d_fault_n_m[0]))
        self.pub_status.publish(s)
        self.last = s
        if self._level() != self.level:
            self._publish_diagnostics()

    # -------------------------------------------------------------- diagnostics
    def _level(self) -> int:
        s = self.last
        if s is None or self.last_input_wall is None or time.monotonic() - self.last_input_wall > self.stale_s:
            return STALE
        if s.detected:
            return ERROR
        if (s.state == s.STATE_OK and s.residual_norm_n_m > s.threshold_n_m) or self.sync.dropped > self.dropped_reported:
            return WARN
        return OK

    def _publish_diagnostics(self) -> None:
        DiagnosticArray, DiagnosticStatus, KeyValue, _ = self.M
        level = self._level()
        s = self.last
        st = DiagnosticStatus(level=bytes([level]), name=f"{self.get_name()}: fault isolation",
                              hardware_id=str(self.hardware_id))
        if s is None:
            st.message = "no input yet"
        elif level == STALE:
            st.message = f"no input for {time.monotonic() - self.last_input_wall:.1f} s"
        elif level == ERROR:
            st.message = s.message
        elif level == WARN:
            st.message = ("residual above threshold" if s.residual_norm_n_m > s.threshold_n_m
                          else f"{self.sync.dropped - self.dropped_reported} input sets dropped")
        else:
            st.message = s.message
        kv = [("state", {0: "NO_DATA", 1: "OK", 2: "FAULT"}.get(s.state, "?") if s else "NO_DATA"),
              ("motor", str(s.faulty_motor) if s else "0"),
              ("severity", f"{s.severity_fraction:.4f}" if s else "0"),
              ("severity_n", f"{s.severity_n:.4f}" if s else "0"),
              ("residual", f"{s.residual_norm_n_m:.4f}" if s else "nan"),
              ("threshold", f"{self.stage.threshold_n_m:.4f}"),
              ("detection_time", f"{c.stamp_s(s.detection_time):.4f}" if s and s.detected else "none"),
              ("scores", " ".join(f"{x:+.3f}" for x in s.isolation_scores) if s else ""),
              ("last_stamp", f"{c.stamp_s(s.header.stamp):.4f}" if s else "none"),
              ("samples", str(self.samples)),
              ("dropped_input_sets", str(self.sync.dropped))]
        st.values = [KeyValue(key=k, value=v) for k, v in kv]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)
        self.level = level
        self.dropped_reported = self.sync.dropped


def main(args=None) -> int:
    return c.run_node(NODE_NAME, FaultIsolatorNode, args)


if __name__ == "__main__":
    sys.exit(main())
