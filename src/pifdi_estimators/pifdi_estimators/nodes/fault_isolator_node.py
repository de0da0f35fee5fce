"""``pifdi-fault-isolator``: residual (eq. 4), isolation (eq. 6), severity (eq. 7) and the
threshold detector as a ROS 2 node.

Subscribes ``disturbance`` (WrenchStamped, torque = d_total), ``wind_moment``
(WrenchStamped, torque = d_wind) and ``motor_commands`` (pifdi_msgs/MotorCommands,
``thrust_n`` or, with ``motor_command_units: normalized``, ``normalized`` through the
thrust curve) — and ``air_data`` (pifdi_msgs/AirData) when the airspeed-scheduled
threshold or the sign test is on (robust preset) — pairs them by exact stamp, calls
:class:`pifdi_estimators.pipeline.IsolatorStage` and publishes, with the input stamp:

* ``fault_residual`` (WrenchStamped, torque = d_fault FRD, N m),
* ``fault_status`` (pifdi_msgs/FaultStatus), one per estimator step; while an input is
  silent (``stale_timeout_s``) one STATE_NO_DATA status ("no data: ...") per
  ``diagnostic_period_s`` instead, and no fault can be declared;
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) the way diagnostic_updater does it:
  the status "<node name>: fault isolation" plus one "<node name>: input <topic>" per input,
  every ``diagnostic_period_s`` of wall time and immediately when the fault level changes.
  Fault levels: OK (no fault; also while the detector arms), WARN (residual above
  threshold, not yet declared; or input sets dropped), ERROR (fault declared, motor
  named), STALE (no input yet, or an input silent for ``stale_timeout_s``). With
  ``calibration.online`` also "<node name>: wind-moment calibration": the RLS estimate of
  C_moment per axis, its 1-sigma, its ratio to the nominal value, whether it is learning
  or frozen, and OK once every excited axis has converged (WARN before). With
  ``lag_calibration.online`` also "<node name>: rotor-lag calibration": each motor's learnt
  time constant and its 1-sigma [ms], OK once all are learnt. Each estimator
  node also publishes "<node name>: input publishers" (WARN naming an input topic with
  more than one publisher, its count and their nodes) and "<node name>: live parameters".

Live tuning (``ros2 param set``, :mod:`pifdi_estimators.ros.live`): ``detector.threshold_n_m``,
``detector.debounce_samples``, ``detector.axis_weights`` and ``stale_timeout_s``, checked
against the schema and in force from the next sample; every other parameter is refused
with the reason it is read-only.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from rclpy.node import Node

from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.pipeline import FdiConfig, IsolatorStage

from ..ros.battery import battery_input, scaled_curve, uses_battery
from ..ros.conversions import (FRAME_BODY, header, motor_thrusts_from_msg, stamp_from_ns, stamp_s, thrust_curve_from,
                               to_stamp, vec_from_msg, vec_to_msg)
from ..ros.diagnostics import ERROR, OK, STALE, WARN, diagnostic_status
from ..ros.latch import FaultLatch
from ..ros.parameters import MODEL_SECTIONS, declare_model_parameters, node_options
from ..ros.runner import Estimator, EstimatorNodeBase, run_node
from ..ros.sync import EDGE_CHECKS

NODE_NAME = "fault_isolator"
EDGE = ("sync_queue_size", "sync_mode", "sync_max_age_s", "motor_command_units", "thrust_curve.max_thrust_n",
        "thrust_curve.linear_fraction", "thrust_curve.reference_voltage_v", "stale_timeout_s",
        "diagnostic_period_s", "rate_tolerance", "hardware_id") + EDGE_CHECKS


def input_topics(opts) -> tuple[str, ...]:
    return ("disturbance", "wind_moment", "motor_commands", "air_data") + (("battery",) if uses_battery(opts, False)
                                                                            else ())


def fault_message(s, detection_time_s: float) -> str:
    """The declared fault of FaultStatus ``s`` in words; a severity that is not finite (the
    faulty motor commanded about 0 N) reads "n/a", never "nan"."""
    what = {s.KIND_GAIN: "thrust gain", s.KIND_COMPLETE_FAILURE: "complete failure"}.get(s.fault_kind, "thrust fault")
    frac = f"{100 * s.severity_fraction:.1f} %" if np.isfinite(s.severity_fraction) else "n/a"
    size = f"{s.severity_n:.2f} N" if np.isfinite(s.severity_n) else "n/a"
    return f"{what} on motor {s.faulty_motor}: {frac} ({size}) lost, declared at {detection_time_s:.3f} s"


class IsolatorEstimator(Estimator):
    node_name = NODE_NAME

    def __init__(self, params, opts, log, node_name=None):
        from geometry_msgs.msg import WrenchStamped
        from pifdi_msgs.msg import AirData, FaultStatus, MotorCommands
        self.af = build_airframe(params)
        self.cfg = FdiConfig.from_params(params)
        self.stage = IsolatorStage(self.af, self.cfg, 1)
        self.FaultStatus = FaultStatus
        self.battery = battery_input(opts, False, log)        # None: off (no battery input)
        curve, units = scaled_curve(self.battery, thrust_curve_from(opts, self.af)), opts.get("motor_command_units",
                                                                                               "newton")
        self.input_types = {"dist": ("disturbance", WrenchStamped), "wind": ("wind_moment", WrenchStamped),
                            "motors": ("motor_commands", MotorCommands)}
        self.extractors = {"dist": lambda m: vec_from_msg(m.wrench.torque),
                           "wind": lambda m: vec_from_msg(m.wrench.torque),
                           "motors": lambda m: motor_thrusts_from_msg(m, units, curve, self.af.n_motors)}
        self.quantities = {"dist": ("torque",), "wind": ("torque",), "motors": ("motor_thrust",),
                           "air": ("velocity", "thrust")}
        self.frames = {"dist": "body", "wind": "body", "motors": "body", "air": "world"}
        if self.cfg.needs_air_data:
            self.input_types["air"] = ("air_data", AirData)
            self.extractors["air"] = lambda m: (float(m.airspeed_m_s), float(m.thrust_deficit_n))
        if self.battery is not None:
            self.battery.register(self)
        self.outputs = {"fault_residual": ("fault_residual", WrenchStamped),
                        "fault_status": ("fault_status", FaultStatus)}
        self.on_level_change = lambda: None
        super().__init__(opts, log, self.cfg.fdi.rate_hz, node_name)
        self.last = None              # last FaultStatus from data
        self.latch = FaultLatch()     # the declared fault, kept until ~/reset
        self.stamp_ns = 0             # stamp of the last status from data [ns]
        self.samples = 0
        self.dropped_reported = 0
        self.level = None

    live_parameters = Estimator.live_parameters + ("detector.threshold_n_m", "detector.debounce_samples",
                                                   "detector.axis_weights")

    def tune(self, changes) -> None:
        """The live parameters: the detector's through :meth:`IsolatorStage.tune` (all
        checked before any is set), the stale timeout through the front end."""
        det = {k.split(".", 1)[1]: v for k, v in changes.items() if k.startswith("detector.")}
        if det:
            self.stage.tune(**det)
            self.cfg = self.stage.cfg
        super().tune(changes)

    def reset(self) -> None:
        self.stage.reset()
        self.last = None

    def clear_fault(self) -> str:
        """``~/reset``: forget the declared fault and re-arm the estimators; returns what was done."""
        was = self.latch.clear()
        self.front.reset("~/reset called")
        text = (f"fault cleared ({was}); detector re-armed" if was else "no fault declared; detector re-armed")
        self.log.info(text)
        return text

    def step(self, ns, v) -> None:
        t = ns * 1e-9
        air = v.get("air")
        if air is None:
            iso = self.stage.step(t, v["dist"], v["wind"], v["motors"])
        else:
            iso = self.stage.step(t, v["dist"], v["wind"], v["motors"], airspeed_m_s=np.array([air[0]]),
                                  thrust_deficit_n=np.array([air[1]]))
        self.samples += 1
        self.stamp_ns = ns
        FaultStatus = self.FaultStatus
        s = FaultStatus(header=header(stamp_from_ns(ns), FRAME_BODY))
        detected = bool(iso.detected[0])
        s.detected = detected
        s.state = FaultStatus.STATE_FAULT if detected else (FaultStatus.STATE_OK if iso.armed
                                                            else FaultStatus.STATE_NO_DATA)
        s.isolation_scores = [float(x) for x in iso.scores[0]]
        vec_to_msg(iso.d_fault_n_m[0], s.residual_n_m)
        s.residual_norm_n_m = float(iso.residual_norm_n_m[0])
        s.threshold_n_m = float(iso.threshold_n_m[0])          # the threshold in force (scheduled or fixed)
        s.fault_kind = int(iso.fault_kind[0])
        if detected:
            s.faulty_motor = int(iso.motor_idx[0]) + 1
            s.severity_fraction = float(iso.severity_fraction[0])
            s.severity_n = float(iso.severity_n[0])
            s.detection_time = to_stamp(float(iso.detection_time_s[0]))
            s.message = fault_message(s, float(iso.detection_time_s[0]))
            self.latch.hold(s)
        elif self.latch.active:                  # declared before the estimators were reset
            self.latch.apply(s)
            s.message = f"{self.latch.message}; latched until ~/reset" + ("" if iso.armed else ", detector re-arming")
        elif not iso.armed:
            s.message = "detector arming"
        else:
            s.message = "no fault"
        if bool(iso.new_detection[0]):
            self.log.error(s.message)
        self.emit_wrench("fault_residual", ns, FRAME_BODY, iso.d_fault_n_m[0])
        self.emit("fault_status", s)
        self.last = s
        if self.fault_level(time.monotonic()) != self.level:
            self.on_level_change()

    # -------------------------------------------------------------- no data, diagnostics
    def no_data_status(self, stale: list[str]):
        """The STATE_NO_DATA status while ``stale`` inputs are silent (or none came yet): a
        declared fault is kept in it (detected, motor, kind, severity), the message says both."""
        FaultStatus = self.FaultStatus
        newest = max([self.stamp_ns] + [st.last_ns or 0 for st in self.front.stats.values()])
        s = FaultStatus(header=header(stamp_from_ns(newest), FRAME_BODY))
        s.state = FaultStatus.STATE_NO_DATA
        s.detected = False
        s.threshold_n_m = float(self.stage.threshold_n_m)
        s.residual_norm_n_m = float("nan")
        what = (f"{', '.join(stale)} silent for > {self.front.stale_s:g} s" if self.front.ever_received()
                else f"no input yet ({', '.join(stale)})")
        kept = ""
        if self.latch.active:
            self.latch.apply(s, FaultStatus.STATE_NO_DATA)
            kept = f"; fault kept: {self.latch.message}"
        s.message = f"no data: {what}{kept}"
        return s

    def timer_messages(self, now: float) -> list:
        """While an input is silent, and from start-up until the first input: one
        STATE_NO_DATA status per diagnostic period."""
        stale = self.front.stale_inputs(now)
        return [("fault_status", self.no_data_status(stale))] if stale else []

    def fault_level(self, now: float) -> int:
        s = self.last
        if self.latch.active:
            return ERROR
        if s is None or self.front.stale_inputs(now):
            return STALE
        if s.detected:
            return ERROR
        if (s.state == s.STATE_OK and s.residual_norm_n_m > s.threshold_n_m) or \
                self.front.sync.dropped > self.dropped_reported:
            return WARN
        return OK

    def _level_message(self, level: int, s, stale: list[str]) -> str:
        if stale:
            return s.message
        if level == WARN:
            return ("residual above threshold" if s.residual_norm_n_m > s.threshold_n_m
                    else f"{self.front.sync.dropped - self.dropped_reported} input sets dropped")
        return s.message if s is not None else "no data"

    def diagnostics(self, now: float) -> list:
        level = self.fault_level(now)
        stale = self.front.stale_inputs(now)
        s = self.no_data_status(stale) if stale or self.last is None else self.last
        msg = self._level_message(level, s, stale)
        state = {0: "NO_DATA", 1: "OK", 2: "FAULT"}.get(s.state, "?")
        finite = np.isfinite(s.residual_norm_n_m)
        kv = [("state", state),
              ("motor", str(s.faulty_motor)),
              ("kind", str(s.fault_kind)),
              ("severity", f"{s.severity_fraction:.4f}"),
              ("severity_n", f"{s.severity_n:.4f}"),
              ("residual", f"{s.residual_norm_n_m:.4f}" if finite else "nan"),
              ("threshold", f"{s.threshold_n_m:.4f}"),
              ("detection_time", f"{stamp_s(s.detection_time):.4f}" if s.detected else "none"),
              ("scores", " ".join(f"{x:+.3f}" for x in s.isolation_scores)),
              ("last_stamp", f"{stamp_s(self.last.header.stamp):.4f}" if self.last is not None else "none"),
              ("samples", str(self.samples)),
              ("dropped_input_sets", str(self.front.sync.dropped)),
              ("resets", str(self.front.resets)),
              ("last_reset", self.front.last_reset or "none"),
              ("inputs_silent", ", ".join(stale) if stale else "none")]
        self.level = level
        self.dropped_reported = self.front.sync.dropped
        out = [diagnostic_status(level, f"{self.node_name}: fault isolation", msg, kv, self.hardware_id)]
        if self.stage.rls is not None:
            out.append(self.calibration_status())
        if self.stage.lag_calibration.online:
            out.append(self.lag_calibration_status())
        return out + super().diagnostics(now)

    def lag_calibration_status(self):
        """"<node>: rotor-lag calibration" (``lag_calibration.online``): each motor's learnt time
        constant and its 1-sigma [ms]; OK once every motor's 1-sigma is below half the prior,
        WARN while one is still learning or a motor's lag sits at the limit of its range."""
        sm = self.stage.lag_calibration.summary()
        n = len(sm["tau_s"])
        if self.samples == 0:
            level, msg = WARN, "no data yet"
        elif sm["at_limit"].any():
            level, msg = WARN, ("at the limit of its range: motor "
                                + ", ".join(str(i + 1) for i in range(n) if sm["at_limit"][i]))
        elif sm["learnt"].all():
            level, msg = OK, "learnt"
        else:
            level, msg = WARN, "learning: motor " + ", ".join(str(i + 1) for i in range(n) if not sm["learnt"][i])
        msg += " (learning)" if sm["learning"] else " (frozen)"
        kv = [("time_constant_ms", " ".join(f"{1000 * x:.1f}" for x in sm["tau_s"])),
              ("std_ms", " ".join(f"{1000 * x:.1f}" for x in sm["sd_s"])),
              ("model_ms", f"{1000 * self.af.rotor_tau_s:.1f}"),
              ("learning", "true" if sm["learning"] else "false")]
        return diagnostic_status(level, f"{self.node_name}: rotor-lag calibration", msg, kv, self.hardware_id)

    def calibration_status(self):
        """"<node>: wind-moment calibration" (online RLS of C_moment): OK once every excited
        axis has converged (1-sigma below calibration.converged_std_fraction of its nominal
        coefficient), WARN while one is still converging or none has been excited yet."""
        rls, frac = self.stage.rls, self.cfg.calibration.converged_std_fraction
        excited, converged = (a[0] for a in rls.convergence(frac))
        axes = "xyz"
        learning = bool(self.stage.calibration_learning[0])
        if self.samples == 0:
            state = "no data yet"
        elif learning:
            state = "learning"
        else:
            state = ("frozen: fault declared" if self.last is not None and self.last.detected
                     else "frozen: residual above calibration.freeze_fraction x threshold")
        if not excited.any():
            level, msg = WARN, f"not excited yet ({state})"
        elif (converged == excited).all():
            level, msg = OK, f"converged on {', '.join(a for a, e in zip(axes, excited) if e)} ({state})"
        else:
            level, msg = WARN, ("converging: "
                                f"{', '.join(a for a, e, v in zip(axes, excited, converged) if e and not v)}"
                                f" ({state})")

        def f3(v):
            return " ".join(f"{x:.5f}" for x in v)
        kv = [("c_moment_n_s", f3(rls.C[0])), ("c_nominal_n_s", f3(rls.c_nominal[0])),
              ("c_over_nominal", " ".join(f"{x:.3f}" if n else "-" for x, n in zip(rls.C[0] / np.where(
                  rls.c_nominal[0] != 0, rls.c_nominal[0], 1.0), rls.c_nominal[0]))),
              ("std_n_s", f3(rls.std[0])),
              ("axes", " ".join(f"{a}:{'converged' if v else 'converging' if e else 'not excited'}"
                                for a, e, v in zip(axes, excited, converged))),
              ("learning", "true" if learning else "false"), ("updates", str(int(rls.updates[0])))]
        return diagnostic_status(level, f"{self.node_name}: wind-moment calibration", msg, kv, self.hardware_id)


class FaultIsolatorNode(EstimatorNodeBase, Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        params = declare_model_parameters(self, MODEL_SECTIONS)
        opts = node_options(self, EDGE, input_topics)
        est = IsolatorEstimator(params, opts, self.get_logger(), self.get_name())
        self.setup_edge(est, opts)
        est.on_level_change = self.publish_diagnostics
        from std_srvs.srv import Trigger
        self.create_service(Trigger, "~/reset", self._on_reset)
        if est.cfg.needs_air_data:
            self.get_logger().info("airspeed-scheduled threshold / sign test on: pairing with air_data "
                                   "(the wind_ekf node needs wind_ekf.publish_air_data: true)")
        self.get_logger().info(f"fault isolator ready ({est.af.n_motors} motors, threshold "
                               f"{est.stage.threshold_n_m:.3f} N m, motor commands in {opts['motor_command_units']})")

    def _on_reset(self, request, response):
        response.success, response.message = True, self.est.clear_fault()
        self.publish_diagnostics()
        return response


def main(args=None) -> int:
    return run_node(NODE_NAME, FaultIsolatorNode, args)


if __name__ == "__main__":
    sys.exit(main())
