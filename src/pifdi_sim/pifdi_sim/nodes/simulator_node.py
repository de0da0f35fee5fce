"""``pifdi-simulator``: one trial of a scenario, published as ROS 2 topics.

Wraps :class:`pifdi_sim.plant.simulation.Simulation` (plant, wind, faults, sensors, controller)
for one seed. Every IMU sample k is published with header stamp = its simulation time:
``/clock`` first, then ``imu``, ``odom``, ``cmd_wrench``, ``motor_commands`` (estimator
inputs) and ``truth/wind``, ``truth/wind_moment``, ``truth/fault_moment``,
``truth/fault``, ``truth/odometry``, ``attitude_setpoint`` (evaluation only; not with
``publish_truth: false``). ``clock_rate_hz`` > 0 publishes ``/clock`` only on the first
sample of each 1/clock_rate_hz period: at 500 Hz, the /clock subscriptions of rclpy's time
source cost the three estimators more than a tenth of a core.

Pacing (parameter ``pacing``):

* ``lockstep``: sample k+1 is published only after ``fault_status`` with the stamp of
  sample k arrived (the end of the chain, so every estimator consumed it); nothing is
  dropped and results do not depend on the graph's speed. With ``lockstep_window`` N,
  sample k+1 waits for the status of sample k+1-N (N samples in flight: the three stages
  work on consecutive samples at once; the same messages in the same order, for a graph
  where no node takes fault_status back, see :mod:`pifdi_sim.graph.lockstep`). No status
  within ``lockstep_timeout_s`` -> error log, exit code 1.
* ``realtime``: samples are published on the wall clock at ``realtime_factor`` x real
  time; while behind schedule the node still dispatches what has arrived between samples
  (``spin_once`` with timeout 0), so a reported failure reconfigures the allocation at
  once. Statuses that never come back are counted (:class:`pifdi_sim.graph.losses.
  LossCounts`, as the orchestrator counts them) and reported at the end.

The reconfiguration path (``controller.reconfigure_on_failure``) acts only on a status
stamped within ``status_window_s`` before the newest sample published (never after it),
and only while every writer on ``fault_status`` is ``status_publisher``
(:mod:`pifdi_sim.nodes.status_guard`): anything else is dropped with a WARN naming the
writers and the reason, and counted in the ``simulator: fault_status guard`` status on
``/diagnostics``.

The run begins on a call of the ``~/start`` service (std_srvs/Trigger) or at once when
``autostart`` is true. When the scenario ends the node logs a summary and exits 0.
"""
from __future__ import annotations

import math
import struct
import sys
import time
from collections import deque

import numpy as np
from rclpy.node import Node

from pifdi_estimators.frames import euler_to_quat, quat_to_rotmat
from pifdi_estimators.ros import cdr
from pifdi_estimators.ros.conversions import FRAME_BODY, FRAME_WORLD, stamp_ns, to_ns
from pifdi_estimators.ros.diagnostics import (OK, WARN, OutputsReporter, ThrottledLog, diagnostic_status,
                                             wait_for_writers)
from pifdi_estimators.ros.parameters import declare_model_parameters, declare_schema_parameters
from pifdi_estimators.ros.qos import WRITER_DEPTH, data_qos
from pifdi_estimators.ros.runner import EXIT_ERROR, EXIT_OK, run_node

from ..experiments.scenario import load_scenario
from ..graph.losses import LossCounts
from ..plant.simulation import Simulation
from ..schema import NODE_SCHEMAS, PROJECT_SCHEMA
from .status_guard import StatusGuard, qualified, resolve_node_name

NODE_NAME = "simulator"


class SimulatorNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        known = PROJECT_SCHEMA + NODE_SCHEMAS[NODE_NAME]
        params = declare_model_parameters(self, ("airframe", "truth", "sim", "sensors", "controller"),
                                          schema=PROJECT_SCHEMA, known=known)
        own = declare_schema_parameters(self, NODE_SCHEMAS[NODE_NAME], names=list(NODE_SCHEMAS[NODE_NAME].params))
        scen, seed, dur = own["scenario"], own["seed"], own["duration_s"]
        self.pacing, self.factor, self.timeout_s = own["pacing"], own["realtime_factor"], own["lockstep_timeout_s"]
        self.window = int(own["lockstep_window"])
        self.start_settle_s = float(own["start_settle_s"])
        self.autostart, self.precompute = own["autostart"], own["precompute"]
        self.publish_truth, self.clock_rate_hz = own["publish_truth"], own["clock_rate_hz"]
        self._clock_tick = None
        self.scenario = load_scenario(str(scen))
        seeds = None if seed < 0 else [seed]
        self.sim = Simulation(params, self.scenario.trials(seeds))
        duration = float(dur) if isinstance(dur, (int, float)) and dur > 0 else self.scenario.duration_s
        self.n_steps = int(round(duration / self.sim.dt_imu_s)) + 1
        self._make_messages()
        self.started = bool(self.autostart)
        self.status_ns = -1           # newest fault_status stamp taken
        self.n_status = 0             # fault_status messages received (any)
        self.latest_ns = None         # newest sample stamp published [ns]
        self.received: set[int] = set()   # sample stamps whose fault_status was taken
        self.behind_s = 0.0           # realtime pacing: how late the current sample is [s, wall]
        self.n_status_behind = 0      # fault_status messages handled while the run was behind schedule
        self.guard = StatusGuard(resolve_node_name(own["status_publisher"], self.get_namespace()),
                                 int(round(own["status_window_s"] * 1e9)))
        self.dropped_motors: set[int] = set()
        self.reconfigurations: list[tuple[int, float, float]] = []   # (motor, status stamp, sample) [s]
        self.throttled = ThrottledLog(self.get_logger(), 1.0)
        self._t_guard_diag = -math.inf
        from pifdi_msgs.msg import FaultStatus
        from std_srvs.srv import Trigger
        self.KIND_COMPLETE_FAILURE = FaultStatus.KIND_COMPLETE_FAILURE
        # raw: only the stamp, motor and kind are read (cdr; rclpy's full conversion of a
        # FaultStatus costs more than all the simulator's own work per sample)
        self.status_sub = self.create_subscription(FaultStatus, "fault_status", self._on_status_bytes, data_qos(),
                                                   raw=True)
        self.samples = None
        if self.window > 1 and self.pacing == "lockstep" and self.sim.controller.k.reconfigure_on_failure:
            self.get_logger().warn(f"lockstep_window {self.window} with controller.reconfigure_on_failure: a "
                                   f"reported failure reconfigures up to {self.window - 1} samples later than with 1")
        if self.precompute and self.sim.controller.k.reconfigure_on_failure:
            self.get_logger().warn("precompute: the samples are computed before the run, so "
                                   "controller.reconfigure_on_failure cannot act on the fault status")
        self._capture = None
        self.serialized = None        # precompute: per sample, [(publisher, CDR bytes)]
        if self.precompute:
            t0 = time.perf_counter()
            self.samples = [self.sim.step() for _ in range(self.n_steps)]
            self.serialized = [self.serialize_sample(smp) for smp in self.samples]
            self.get_logger().info(f"precomputed and serialized {self.n_steps} samples in "
                                   f"{time.perf_counter() - t0:.1f} s")
        self.create_service(Trigger, "~/start", self._on_start)
        self.outputs_report = OutputsReporter(self, self.pub.values())
        self.get_logger().info(
            f"scenario '{self.scenario.name}' seed {self.sim.trials[0].seed}: {self.n_steps} samples at "
            f"{1 / self.sim.dt_imu_s:.0f} Hz, pacing {self.pacing}"
            + (f" x{self.factor:g}" if self.pacing == "realtime" else "")
            + ("" if self.started else "; waiting for ~/start"))

    # -------------------------------------------------------------- messages
    def _make_messages(self) -> None:
        from geometry_msgs.msg import QuaternionStamped, Vector3Stamped, WrenchStamped
        from nav_msgs.msg import Odometry
        from pifdi_msgs.msg import FaultTruth, MotorCommands
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Imu
        qos = data_qos(WRITER_DEPTH)
        events = OutputsReporter.on_match_events(self)

        def P(typ, topic, q):
            return self.create_publisher(typ, topic, q, event_callbacks=events)
        self.pub = {
            "clock": P(Clock, "/clock", 10),
            "imu": P(Imu, "imu", qos), "odom": P(Odometry, "odom", qos),
            "cmd_wrench": P(WrenchStamped, "cmd_wrench", qos),
            "motor_commands": P(MotorCommands, "motor_commands", qos),
        }
        if self.publish_truth:
            self.pub.update({
                "truth/wind": P(Vector3Stamped, "truth/wind", qos),
                "truth/wind_moment": P(WrenchStamped, "truth/wind_moment", qos),
                "truth/fault_moment": P(WrenchStamped, "truth/fault_moment", qos),
                "truth/fault": P(FaultTruth, "truth/fault", qos), "truth/odometry": P(Odometry, "truth/odometry", qos),
                "attitude_setpoint": P(QuaternionStamped, "attitude_setpoint", qos),
            })
        sc = self.sim.sensor_cfg
        eye = np.eye(3).ravel()
        self._imu_cov = (tuple(eye * sc.attitude_noise_rad ** 2), tuple(eye * sc.gyro_noise_rad_s ** 2),
                         tuple(eye * sc.accel_noise_m_s2 ** 2))
        pc = np.zeros((6, 6))
        pc[3:, 3:] = np.eye(3) * sc.attitude_noise_rad ** 2      # position: truth (no position sensor modelled)
        tc = np.zeros((6, 6))
        tc[:3, :3] = np.eye(3) * sc.velocity_noise_m_s ** 2
        tc[3:, 3:] = np.eye(3) * sc.gyro_noise_rad_s ** 2
        self._odom_cov = (tuple(pc.ravel()), tuple(tc.ravel()))
        self._truth_cov = (0.0,) * 36                            # truth/odometry: no covariance
        f = self.sim.faults
        t_start = float(f.t_start_s[0])
        start_ns = to_ns(t_start) if math.isfinite(t_start) and f.mode[0] > 0 else 0
        # truth/fault: (mode, motor, loss_fraction, bias_n, start_time [ns]); its frame_id is empty
        self._fault = (int(f.mode[0]), int(f.motor[0]), float(f.fraction[0]), float(f.bias_n[0]), start_ns)
        self.f_max_n = float(self.sim.af_nominal.f_max_n)

    def _clock_due(self, t_s: float) -> bool:
        """/clock for this sample? Every sample, or the first one of each 1/clock_rate_hz period."""
        if self.clock_rate_hz <= 0:
            return True
        tick = math.floor(t_s * self.clock_rate_hz + 1e-6)
        if tick == self._clock_tick:
            return False
        self._clock_tick = tick
        return True

    def _emit(self, key: str, data: bytes) -> None:
        if self._capture is None:
            self.pub[key].publish(data)
        else:                          # precompute: the bytes, published in the run
            self._capture.append((self.pub[key], data))

    def serialize_sample(self, s) -> list:
        """[(publisher, CDR bytes)] of one sample, in publication order."""
        self._capture = []
        try:
            self.publish_sample(s)
            return self._capture
        finally:
            self._capture = None

    def publish_sample(self, s) -> None:
        """Publish one sample: /clock when due, the estimator inputs, then the truth topics,
        each as its CDR bytes (:mod:`pifdi_estimators.ros.cdr`: a message object converted by
        rclpy costs 40-70 us more per publication, eleven publications a sample)."""
        ns = to_ns(s.t_s)
        if self._clock_due(s.t_s):
            self._emit("clock", cdr.clock_bytes(ns))
        self._publish_inputs(s, ns)
        if not self.publish_truth:
            return
        self._publish_truth(s, ns)

    def _publish_inputs(self, s, ns: int) -> None:
        """The estimator inputs of one sample: imu, odom, cmd_wrench, motor_commands."""
        fdi = s.fdi
        q = fdi.q_nb[0].tolist()
        q_xyzw = (q[1], q[2], q[3], q[0])
        R = quat_to_rotmat(fdi.q_nb)[0]
        w = fdi.omega_b_rad_s[0].tolist()
        c_att, c_gyro, c_acc = self._imu_cov
        self._emit("imu", cdr.imu_bytes(ns, FRAME_BODY, q_xyzw, c_att, w, c_gyro, fdi.f_b_m_s2[0].tolist(), c_acc))
        self._emit("odom", cdr.odometry_bytes(ns, FRAME_WORLD, FRAME_BODY, s.p_n_m[0].tolist(), q_xyzw,
                                              self._odom_cov[0], (R.T @ fdi.v_n_m_s[0]).tolist(), w,  # body frame
                                              self._odom_cov[1]))
        T = float(s.wrench_cmd[0, 0])
        self._emit("cmd_wrench", cdr.wrench_stamped_bytes(ns, FRAME_BODY, (0.0, 0.0, -T), s.wrench_cmd[0, 1:4]))
        f_cmd = np.asarray(fdi.f_cmd_n[0], dtype=float)
        self._emit("motor_commands", cdr.motor_commands_bytes(ns, FRAME_BODY, f_cmd.tolist(),
                                                              (f_cmd / self.f_max_n).tolist()))

    def _publish_truth(self, s, ns: int) -> None:
        """The truth topics of one sample (evaluation only)."""
        self._emit("truth/wind", cdr.vector3_stamped_bytes(ns, FRAME_WORLD, s.wind_n_m_s[0]))
        zero = (0.0, 0.0, 0.0)
        self._emit("truth/wind_moment", cdr.wrench_stamped_bytes(ns, FRAME_BODY, zero, s.wind_moment_n_m[0]))
        self._emit("truth/fault_moment", cdr.wrench_stamped_bytes(ns, FRAME_BODY, zero, s.fault_moment_n_m[0]))
        mode, motor, fraction, bias, start_ns = self._fault
        self._emit("truth/fault", cdr.fault_truth_bytes(ns, "", mode, bool(s.fault_active[0]), motor, fraction,
                                                        bias, start_ns))
        q = s.q_nb[0].tolist()
        self._emit("truth/odometry", cdr.odometry_bytes(
            ns, FRAME_WORLD, FRAME_BODY, s.p_n_m[0].tolist(), (q[1], q[2], q[3], q[0]), self._truth_cov,
            (quat_to_rotmat(s.q_nb)[0].T @ s.v_n_m_s[0]).tolist(), s.omega_b_rad_s[0].tolist(), self._truth_cov))
        e = s.euler_des_rad[0]
        a = np.asarray(euler_to_quat(e[0], e[1], e[2]), dtype=float).reshape(4).tolist()
        self._emit("attitude_setpoint", cdr.quaternion_stamped_bytes(ns, FRAME_WORLD, (a[1], a[2], a[3], a[0])))

    # -------------------------------------------------------------- callbacks
    def _on_status_bytes(self, buf: bytes) -> None:
        try:
            header, motor, kind = cdr.read_fault_status_head(buf)
        except (ValueError, IndexError, struct.error, UnicodeDecodeError):
            from pifdi_msgs.msg import FaultStatus
            from rclpy.serialization import deserialize_message
            m = deserialize_message(buf, FaultStatus)
            header, motor, kind = m.header, m.faulty_motor, m.fault_kind
        self._on_status(header, motor, kind)

    def _on_status(self, header, faulty_motor: int, fault_kind: int) -> None:
        self.n_status += 1
        self.n_status_behind += self.behind_s > 0.0
        ns = stamp_ns(header.stamp)
        if self.latest_ns is None:        # before the first sample: start-up statuses, nothing to act on
            return
        why = self.guard.check_stamp(ns, self.latest_ns)
        if why is not None:
            self._reject("stamp", f"fault_status {why}: dropped (writers: {self._writers_text()})")
            return
        self.received.add(ns)
        self.status_ns = max(self.status_ns, ns)
        if (fault_kind == self.KIND_COMPLETE_FAILURE and faulty_motor > 0 and self.samples is None
                and faulty_motor not in self.dropped_motors):
            self._reconfigure(faulty_motor, ns)

    def _reconfigure(self, motor: int, ns: int) -> None:
        """controller.reconfigure_on_failure: drop the reported motor (applies from the next
        sample the plant computes; a no-op when the parameter is off), if only the isolator writes."""
        why = self.guard.check_publishers(self._writers(), self.status_sub.get_publisher_count())
        if why is not None:
            self._reject("publisher", f"refusing to drop motor {motor} (complete failure in a status stamped "
                                      f"{ns * 1e-9:.3f} s): {why}")
            return
        if self.sim.apply_fault_report(np.array([3]), np.array([motor - 1])).any():
            self.dropped_motors.add(motor)
            t_status, t_now = ns * 1e-9, self.latest_ns * 1e-9
            self.reconfigurations.append((motor, t_status, t_now))
            self.get_logger().warn(
                f"complete failure of motor {motor} reported (status stamped {t_status:.3f} s): allocation "
                f"reconfigured without it at sample t = {t_now:.3f} s, {1e3 * (t_now - t_status):.0f} ms of "
                f"simulated time after the status (yaw given up first); {self._waited_text()}")

    def _waited_text(self) -> str:
        """Realtime pacing: how late the run was when this status was handled."""
        if self.pacing == "lockstep":
            return "lockstep"
        return (f"handled {1e3 * self.behind_s:.1f} ms behind schedule ({self.n_status_behind} statuses "
                f"handled behind schedule so far)")

    def _writers(self) -> list[tuple[str, str]]:
        """(node's absolute name, GID hex) of every writer on fault_status the graph shows."""
        return [(qualified(i.node_namespace, i.node_name), bytes(i.endpoint_gid).hex())
                for i in self.get_publishers_info_by_topic(self.status_sub.topic_name)]

    def _writers_text(self) -> str:
        return ", ".join(n for n, _ in self._writers()) or "none seen"

    def _reject(self, key: str, text: str) -> None:
        """A dropped status or a refused reconfiguration: WARN (once a second per kind) and /diagnostics."""
        self.throttled.warn(key, text + f" [dropped so far: {self._guard_counts_text()}]")
        self._last_rejection = text
        self.publish_guard_status()

    def _guard_counts_text(self) -> str:
        c = self.guard.counts
        return (f"{c['future_stamp']} stamped in the future, {c['stale_stamp']} stale, "
                f"{c['refused_reconfiguration']} reconfigurations refused")

    def publish_guard_status(self, force: bool = False) -> None:
        """``simulator: fault_status guard`` on /diagnostics (at most once a second unless ``force``)."""
        now = time.monotonic()
        if not force and now - self._t_guard_diag < 1.0:
            return
        self._t_guard_diag = now
        c = self.guard.counts
        bad = c["future_stamp"] + c["stale_stamp"] + c["refused_reconfiguration"]
        kv = [*c.items(), ("expected_publisher", self.guard.expected_node), ("writers", self._writers_text()),
              ("last_rejection", getattr(self, "_last_rejection", "none"))]
        st = diagnostic_status(WARN if bad else OK, f"{self.get_name()}: fault_status guard",
                               f"{c['accepted']} statuses taken; {self._guard_counts_text()}", kv, "pifdi_multirotor")
        from diagnostic_msgs.msg import DiagnosticArray
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.outputs_report.pub.publish(arr)

    def _on_start(self, request, response):
        if self.started:
            response.success, response.message = False, "already started"
        else:
            self.started = True
            response.success, response.message = True, f"started: {self.n_steps} samples, pacing {self.pacing}"
        return response

    # -------------------------------------------------------------- run
    def _wait_for_chain(self, executor) -> None:
        """Before the first sample: every estimator input's writer has matched a subscriber
        (and for 2 s more, all the subscribers this node sees) and fault_status a publisher (reliable,
        volatile topics drop what is published before matching), then ``start_settle_s`` for
        the estimators' own matching (the orchestrator checks that one exactly, on
        /diagnostics, before it calls ~/start, and sets 0)."""
        log = self.get_logger()
        t_end = time.monotonic() + 30.0
        ins = ("imu", "odom", "cmd_wrench", "motor_commands")
        sub = next(s for s in self.subscriptions if s.topic_name.endswith("fault_status"))
        ok = wait_for_writers(self, executor, [self.pub[k] for k in ins], timeout_s=30.0)
        while ok and sub.get_publisher_count() == 0 and time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.05)
        if not ok or sub.get_publisher_count() == 0:
            log.warn("estimator chain not (fully) connected after 30 s; starting anyway")
        t_settle = time.monotonic() + self.start_settle_s
        while time.monotonic() < t_settle:
            executor.spin_once(timeout_sec=0.05)

    def run(self, executor) -> int:
        log = self.get_logger()
        while not self.started:
            executor.spin_once(timeout_sec=0.1)
        self._wait_for_chain(executor)
        self.outputs_report.stop()
        foreign = self.guard.foreign(self._writers(), self.status_sub.get_publisher_count())
        if foreign:
            log.warn(f"fault_status has writers other than {self.guard.expected_node}: {', '.join(foreign)}; "
                     "no reconfiguration will be made while they are there")
        log.info("run started")
        wall0 = time.monotonic()
        late = self._run_samples(executor, wall0)
        if late is None:
            return EXIT_ERROR
        # let the last statuses come back
        want = to_ns((self.n_steps - 1) * self.sim.dt_imu_s)
        deadline = time.monotonic() + 2.0
        while self.status_ns < want and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        self._summary(time.monotonic() - wall0, late)
        return EXIT_OK

    def _run_samples(self, executor, wall0: float) -> int | None:
        """Publish every sample (paced); the number of late samples, None on a lockstep timeout."""
        log = self.get_logger()
        dt = self.sim.dt_imu_s
        next_report = 0
        lockstep = self.pacing == "lockstep"
        late = 0
        in_flight: deque[tuple[int, int, float]] = deque()   # lockstep: (stamp [ns], k, t [s]) awaiting status
        nxt = self.samples[0] if self.samples is not None else self.sim.step()
        for k in range(self.n_steps):
            s = nxt
            if not lockstep:
                late += self._pace(executor, wall0 + s.t_s / self.factor, dt / self.factor)
            elif len(in_flight) == self.window and not self._await_status(executor, *in_flight.popleft()):
                return None
            if self.serialized is not None:
                for pub, data in self.serialized[k]:
                    pub.publish(data)
            else:
                self.publish_sample(s)
            want = to_ns(s.t_s)
            self.latest_ns = want
            # the plant does not depend on the estimators: step it while they work
            if k + 1 < self.n_steps:
                nxt = self.samples[k + 1] if self.samples is not None else self.sim.step()
            if lockstep:
                in_flight.append((want, k, s.t_s))
            if k >= next_report:
                log.info(f"t = {s.t_s:6.2f} s ({100 * k / self.n_steps:3.0f} %)")
                next_report += max(1, self.n_steps // 10)
        while in_flight:
            if not self._await_status(executor, *in_flight.popleft()):
                return None
        return late

    def _await_status(self, executor, want_ns: int, k: int, t_s: float) -> bool:
        """Lockstep: dispatch callbacks until the fault_status of sample ``k`` (stamp
        ``want_ns``) or a later one came back; False (error logged) after lockstep_timeout_s."""
        deadline = time.monotonic() + self.timeout_s
        while self.status_ns < want_ns:
            if time.monotonic() > deadline:
                self.get_logger().error(
                    f"lockstep: no fault_status for t={t_s:.4f} s within {self.timeout_s:g} s "
                    f"(sample {k + 1}/{self.n_steps}); is the estimator chain running?")
                return False
            executor.spin_once(timeout_sec=0.05)
        return True

    #: realtime pacing behind schedule: at most this many callbacks dispatched between two samples
    MAX_DISPATCH_BEHIND = 50

    def _pace(self, executor, target: float, late_s: float) -> bool:
        """Wait for the sample's wall time ``target`` [s, monotonic], dispatching callbacks;
        behind schedule, dispatch what has arrived without waiting (timeout 0), so a
        reported failure is acted on now and not when the run catches up. True: more than
        ``late_s`` late."""
        now = time.monotonic()
        self.behind_s = max(0.0, now - target)
        if now >= target:
            for _ in range(self.MAX_DISPATCH_BEHIND):
                before = self.n_status
                executor.spin_once(timeout_sec=0.0)
                if self.n_status == before:
                    break
        self.behind_s = 0.0
        while now < target:
            executor.spin_once(timeout_sec=target - now)
            now = time.monotonic()
        return now - target > late_s

    def _summary(self, wall: float, late: int) -> None:
        """The end-of-run log: samples, wall time, statuses taken and lost (LossCounts), the guard's counts."""
        log = self.get_logger()
        sim_t = (self.n_steps - 1) * self.sim.dt_imu_s
        losses = LossCounts(self.n_steps, {"/fault_status": len(self.received)})
        log.info(f"scenario finished: {self.n_steps} samples, {sim_t:.2f} s simulated in {wall:.2f} s wall "
                 f"({sim_t / wall:.2f}x real time), fault_status received {self.n_status}, taken for "
                 f"{len(self.received)}/{self.n_steps} samples"
                 + (f", late samples {late}" if self.pacing != "lockstep" else ""))
        for motor, t_status, t_now in self.reconfigurations:
            log.info(f"reconfiguration: motor {motor} dropped at t = {t_now:.3f} s, status stamped "
                     f"{t_status:.3f} s ({1e3 * (t_now - t_status):.0f} ms)")
        if late:
            log.warn(f"realtime pacing: {late} of {self.n_steps} samples more than a period late; "
                     f"{self.n_status_behind} of {self.n_status} fault_status messages handled while behind "
                     f"schedule")
        if losses.lost():
            log.warn(f"fault_status lost: {losses.describe()}")
        self.publish_guard_status(force=True)
        if any(v for k, v in self.guard.counts.items() if k != "accepted"):
            log.warn(f"fault_status guard: {self._guard_counts_text()}")


def _spin(node: SimulatorNode, executor) -> int:
    return node.run(executor)


def main(args=None) -> int:
    return run_node(NODE_NAME, SimulatorNode, args, spin=_spin)


if __name__ == "__main__":
    sys.exit(main())
