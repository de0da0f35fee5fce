"""Record the pifdi graph's topics and turn them into Case 1 records.

:class:`GraphRecorder` is the orchestrator's own rclpy node. It subscribes to the
estimators' outputs (``fault_status``, ``fault_residual``, ``disturbance``,
``wind_moment``, ``wind_velocity``) and to the simulator's truth topics, keeps the
serialized messages (raw subscriptions: the callbacks stay cheap at 500 Hz) and
decodes them at the end; with a bag, :class:`BagSink` writes them as they come.
:func:`build_record` aligns everything by header stamp into the
per-trial dict that :func:`pifdi_sim.experiments.case1_metrics.case1_metrics` and
:func:`pifdi_sim.experiments.figures.write_case1_figures` take, with the standard-DOB baseline
computed from the recorded ``disturbance`` (as the in-process run computes it from the
DOB's output).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from rclpy.node import Node

from pifdi_estimators.frames import quat_to_euler, quat_to_rotmat
from pifdi_estimators.ros.conversions import stamp_ns, stamp_s
from pifdi_estimators.ros.qos import data_qos
from pifdi_estimators.pipeline import FdiConfig, StandardDobDetector


def _types():
    from geometry_msgs.msg import QuaternionStamped, Vector3Stamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from diagnostic_msgs.msg import DiagnosticArray
    from pifdi_msgs.msg import FaultStatus, FaultTruth, MotorCommands
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu
    return {
        "fault_status": FaultStatus, "fault_residual": WrenchStamped, "disturbance": WrenchStamped,
        "wind_moment": WrenchStamped, "wind_velocity": Vector3Stamped,
        "truth/odometry": Odometry, "attitude_setpoint": QuaternionStamped, "truth/wind": Vector3Stamped,
        "truth/wind_moment": WrenchStamped, "truth/fault_moment": WrenchStamped, "truth/fault": FaultTruth,
        "imu": Imu, "odom": Odometry, "cmd_wrench": WrenchStamped, "motor_commands": MotorCommands,
        "/clock": Clock, "/diagnostics": DiagnosticArray,
    }


RECORDED_TOPICS = (
    "fault_status", "fault_residual", "disturbance", "wind_moment", "wind_velocity", "truth/odometry",
    "attitude_setpoint", "truth/wind", "truth/wind_moment", "truth/fault_moment", "truth/fault")
# with --record: every topic of the graph
ALL_TOPICS = RECORDED_TOPICS + ("imu", "odom", "cmd_wrench", "motor_commands", "/clock", "/diagnostics")


def _per_sample(append):
    """The isolator's "no data" statuses (from start-up until its first input, and while an
    input is silent: not per sample) are not recorded; ``b"no data: "`` is their message's start."""
    def keep(buf: bytes) -> None:
        if b"no data: " not in buf:
            append(buf)
    return keep


class GraphRecorder(Node):
    """Raw subscriptions on RECORDED_TOPICS; ``raw[topic]`` is the list of CDR payloads.
    In ``namespace`` (the graph's): the relative names land under it; the bag keeps them without."""

    def __init__(self, name: str = "pifdi_orchestrator", topics=RECORDED_TOPICS, namespace: str = "/"):
        super().__init__(name, namespace=namespace)
        self.msg_types = _types()
        self.raw: dict[str, list[bytes]] = {t: [] for t in topics}
        self.subs = {}
        qos = data_qos(1000)
        for t in topics:
            lst = self.raw[t]
            keep = _per_sample(lst.append) if t.endswith("fault_status") else lst.append
            self.subs[t] = self.create_subscription(self.msg_types[t], t, keep,
                                                    data_qos(100) if t == "/diagnostics" else qos, raw=True)

    def count(self, topic: str) -> int:
        return len(self.raw[topic])

    def unmatched(self) -> list[str]:
        """Recorded topics without a matched publisher yet."""
        return [t for t, s in self.subs.items() if s.get_publisher_count() < 1]

    def msgtype(self, topic: str) -> str:
        """'pkg/msg/Type' of a recorded topic."""
        typ = self.msg_types[topic]
        return f"{typ.__module__.split('.')[0]}/msg/{typ.__name__}"

    def decode(self) -> dict[str, dict[int, Any]]:
        """{topic: {stamp_ns: message}} (see :func:`index_by_stamp`)."""
        from rclpy.serialization import deserialize_message
        return {t: index_by_stamp(t, (deserialize_message(b, self.msg_types[t]) for b in lst))
                for t, lst in self.raw.items() if t in RECORDED_TOPICS}


class BagSink:
    """Writes what a :class:`GraphRecorder` receives into a :class:`pifdi_sim.graph.bags.BagStream`
    while the run goes on, from a thread of its own: the subscription callbacks only append
    to the recorder's lists, as without a bag (cheap at 500 Hz). Every ``tick_s`` the thread
    takes what is new on every topic, sorts it by time (ties in the recorder's topic order,
    as the bag written at the end had them) and writes it; the stream closes and flushes a
    chunk per ``CHUNK_S`` of message or wall time. :meth:`close` writes the rest and closes
    the bag (its summary, metadata.yaml): call it once the nodes are stopped, also on
    SIGTERM / Ctrl-C. A write error (a full disk) stops the writing: logged, and raised by
    :meth:`close` as :class:`pifdi_sim.graph.bags.BagError`."""

    def __init__(self, recorder: GraphRecorder, stream, log, tick_s: float = 0.05):
        import threading
        self.recorder, self.stream, self.log, self.tick_s = recorder, stream, log, tick_s
        self.names = {t: (t if t.startswith("/") else "/" + t, recorder.msgtype(t)) for t in recorder.raw}
        self.done = {t: 0 for t in recorder.raw}
        self.error: Exception | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="bag-writer", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.wait(self.tick_s):
            try:
                self._write_new()
                self.stream.tick()
            except Exception as exc:         # noqa: BLE001  (an OSError, a rosbags error: reported at close)
                self.error = exc
                self.log.error("recording into %s stopped: %s", self.stream.path, exc)
                return

    def _write_new(self) -> None:
        from .bags import cdr_stamp_ns
        recs = []
        for t, lst in self.recorder.raw.items():
            n = len(lst)
            name, msgtype = self.names[t]
            recs += [(name, msgtype, cdr_stamp_ns(b), b) for b in lst[self.done[t]:n]]
            self.done[t] = n
        recs.sort(key=lambda r: r[2])
        for r in recs:
            self.stream.write(*r)

    def close(self) -> int:
        """Stop the thread, write what is left, close the bag; the message count."""
        from .bags import BagError, one_line
        self._stop.set()
        self._thread.join()
        try:
            if self.error is None:
                self._write_new()
        except Exception as exc:             # noqa: BLE001
            self.error = exc
        try:
            n = self.stream.close()
        except Exception as exc:             # noqa: BLE001
            self.error = self.error or exc
        if self.error is not None:
            raise BagError(f"recording into {self.stream.path} failed: {one_line(self.error)}")
        return n


SOFT_MATCH_WAIT_S = 5.0   # start: how long to wait for readers beyond the graph's own to be matched [s]


class WriterMatchWatch:
    """Which writers of the graph have not yet matched every reader the harness sees.

    The graph API (``count_subscribers``) shows what *this* participant discovered; a
    writer in another process matches a reader only when *its* participant discovered
    it, and a reliable, volatile writer drops what it publishes before that. Every pifdi
    node reports its writers' own matched counts in a ``"<node>: outputs"`` status on
    /diagnostics (:func:`pifdi_estimators.ros.diagnostics.outputs_status`); this watch
    subscribes to /diagnostics on ``node`` and compares them with the harness's view."""

    def __init__(self, node: Node, nodes, namespace: str = "/"):
        from diagnostic_msgs.msg import DiagnosticArray
        self.node, self.nodes, self.namespace = node, tuple(nodes), namespace
        self.counts: dict[str, dict[str, int]] = {}
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, data_qos(100))

    def _on_diag(self, arr) -> None:
        from pifdi_estimators.ros.diagnostics import parse_outputs_status
        from .namespace import in_namespace
        for st in arr.status:
            got = parse_outputs_status(st)      # (a graph in another namespace has nodes of the same names)
            if got is not None and all(in_namespace(t, self.namespace) for t in got[1]):
                self.counts[got[0]] = got[1]

    def unmatched(self, required=None) -> list[str]:
        """Descriptions of what is not matched yet (empty: every writer reached every reader
        the harness sees). ``required`` {topic: n}: on those topics, n matches are enough
        (the graph's own readers; a foreign reader with an incompatible QoS never matches)."""
        out = [f"{n} (no outputs report yet)" for n in self.nodes if n not in self.counts]
        for n in self.nodes:
            for topic, matched in self.counts.get(n, {}).items():
                seen = self.node.count_subscribers(topic)
                need = seen if required is None else min(seen, required.get(topic, seen))
                if matched < need:
                    out.append(f"{topic} ({n}'s writer matched {matched} of {seen} subscribers)")
        return out

    def wait_for_the_rest(self, spin, check, log, wait_s: float = SOFT_MATCH_WAIT_S) -> list[str]:
        """Once the graph's own readers are matched: spin (``spin()``, and ``check()`` for
        dead children) up to ``wait_s`` [s] until every other reader seen is matched too;
        what is still unmatched then (a reader with an incompatible QoS never is) is
        logged as a warning on ``log`` and returned."""
        import time
        t_end = time.monotonic() + wait_s
        while (left := self.unmatched()) and time.monotonic() < t_end:
            check()
            spin()
        if left:
            log.warning("starting although not every subscriber is matched after %.0f s more (an "
                        "incompatible QoS?): %s", wait_s, ", ".join(left))
        return left


def index_by_stamp(topic: str, messages) -> dict[int, Any]:
    """{stamp_ns: message}; the first message wins on a repeated stamp, and the isolator's
    "no data" statuses (published while an input is silent, not per sample) are left out."""
    d: dict[int, Any] = {}
    for m in messages:
        if topic.endswith("fault_status") and m.state == 0 and m.message.startswith("no data"):
            continue
        d.setdefault(stamp_ns(m.header.stamp), m)
    return d


def _column(d: dict[int, Any], keys, fn, width: int) -> np.ndarray:
    """(K, width) of ``fn(message)`` at each stamp of ``keys`` (NaN where ``d`` has none)."""
    out = np.full((len(keys), width), np.nan)
    for i, k in enumerate(keys):
        m = d.get(k)
        if m is not None:
            out[i] = fn(m)
    return out


def _torque(m):
    """A WrenchStamped's torque (x, y, z)."""
    w = m.wrench.torque
    return (w.x, w.y, w.z)


def _vec(m):
    """A Vector3Stamped's vector (x, y, z)."""
    v = m.vector
    return (v.x, v.y, v.z)


def _q_of(q):
    """A Quaternion as (w, x, y, z)."""
    return (q.w, q.x, q.y, q.z)


def _add_status(rec: dict[str, Any], S) -> None:
    """The per-sample fields of the fault_status messages ``S``."""
    rec["residual_norm_n_m"] = np.array([s.residual_norm_n_m for s in S])
    rec["scores"] = np.array([list(s.isolation_scores) for s in S])
    rec["severity_fraction"] = np.array([s.severity_fraction for s in S])
    rec["severity_n"] = np.array([s.severity_n for s in S])
    rec["detected"] = np.array([s.detected for s in S])
    rec["motor_idx"] = np.array([s.faulty_motor - 1 for s in S])


def _add_baseline(rec: dict[str, Any], cfg: FdiConfig, t, n: int) -> None:
    """The Table 2 baseline (standard DOB) on the recorded DOB output."""
    base = StandardDobDetector(cfg, 1, rec["threshold_n_m"])
    br = np.zeros((n, 3))
    d_tot = np.nan_to_num(rec["d_total_n_m"])
    for i in range(n):
        r, _ = base.step(float(t[i]), d_tot[i][None])
        br[i] = r[0]
    rec["baseline_residual_n_m"] = br
    rec["baseline_detection_time_s"] = float(base.detector.detection_time_s[0])


def _add_odometry_truth(rec: dict[str, Any], d: dict[int, Any], keys) -> None:
    """Attitude, body rates, position and velocity from the truth/odometry messages ``d``."""
    q = _column(d, keys, lambda m: _q_of(m.pose.pose.orientation), 4)
    ok = np.all(np.isfinite(q), axis=1)
    q[~ok] = (1.0, 0.0, 0.0, 0.0)
    rec["euler_rad"] = quat_to_euler(q)
    rec["omega_b_rad_s"] = _column(d, keys, lambda m: (m.twist.twist.angular.x, m.twist.twist.angular.y,
                                                       m.twist.twist.angular.z), 3)
    p = _column(d, keys, lambda m: (m.pose.pose.position.x, m.pose.pose.position.y,
                                    m.pose.pose.position.z), 3)
    rec["p_n_m"] = p
    v_b = _column(d, keys, lambda m: (m.twist.twist.linear.x, m.twist.twist.linear.y,
                                      m.twist.twist.linear.z), 3)
    rec["v_n_m_s"] = (quat_to_rotmat(q) @ v_b[:, :, None])[:, :, 0]


def _add_truth(rec: dict[str, Any], msgs: dict[str, dict[int, Any]], keys) -> None:
    """The truth topics that were recorded: odometry, attitude set-point, wind, moments."""
    if msgs.get("truth/odometry"):
        _add_odometry_truth(rec, msgs["truth/odometry"], keys)
    if msgs.get("attitude_setpoint"):
        qd = _column(msgs["attitude_setpoint"], keys, lambda m: _q_of(m.quaternion), 4)
        qd[~np.all(np.isfinite(qd), axis=1)] = (1.0, 0.0, 0.0, 0.0)
        rec["euler_des_rad"] = quat_to_euler(qd)
    if msgs.get("truth/wind"):
        rec["wind_n_m_s"] = _column(msgs["truth/wind"], keys, _vec, 3)
    if msgs.get("truth/wind_moment"):
        rec["wind_moment_n_m"] = _column(msgs["truth/wind_moment"], keys, _torque, 3)
        rec["fault_moment_n_m"] = (_column(msgs["truth/fault_moment"], keys, _torque, 3)
                                   if msgs.get("truth/fault_moment") else np.zeros((len(keys), 3)))


def _add_fault_truth(rec: dict[str, Any], info: dict[str, Any], ft: dict[int, Any], keys) -> None:
    """The injected fault from the truth/fault messages ``ft`` (none: no fault)."""
    if ft:
        f = ft[max(ft)]
        rec["fault_active"] = _column(ft, keys, lambda m: (float(m.active),), 1)[:, 0] > 0.5
        info["fault_t_s"] = stamp_s(f.start_time) if f.mode else float("inf")
        info["fault_motor"] = int(f.motor)
        info["fault_fraction"] = float(f.loss_fraction)
        info["fault_mode"] = int(f.mode)
    else:
        info.update(fault_t_s=float("inf"), fault_motor=0, fault_fraction=0.0, fault_mode=0)


def build_record(msgs: dict[str, dict[int, Any]], cfg: FdiConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """Align the decoded topics on the fault_status stamps.

    Returns ``(rec, info)``: ``rec`` has the fields of :func:`case1_metrics` and the figures
    (arrays (K, ...)) — ``detected_motor`` is the last status' motor (the isolation at the end,
    as the in-process simulation reports it), ``declaration_time_s`` and ``declared_motor``
    those of the first status with ``detected`` (what the isolator declared); ``info`` has
    counts per topic, ``missing`` (stamps of fault_status absent from another topic) and the
    injected fault from ``truth/fault``."""
    status = msgs["fault_status"]
    keys = sorted(status)
    if not keys:
        raise RuntimeError("no fault_status message was recorded")
    missing = {t: sum(1 for k in keys if k not in d) for t, d in msgs.items()}
    info: dict[str, Any] = {"samples": len(keys), "counts": {t: len(d) for t, d in msgs.items()},
                            "missing": {t: n for t, n in missing.items() if n}}
    t = np.array([k * 1e-9 for k in keys])
    S = [status[k] for k in keys]
    rec: dict[str, Any] = {"t_s": t}
    _add_status(rec, S)
    rec["d_fault_n_m"] = _column(msgs.get("fault_residual", {}), keys, _torque, 3)
    rec["d_total_n_m"] = _column(msgs.get("disturbance", {}), keys, _torque, 3)
    rec["d_wind_n_m"] = _column(msgs.get("wind_moment", {}), keys, _torque, 3)
    rec["wind_est_n_m_s"] = _column(msgs.get("wind_velocity", {}), keys, _vec, 3)
    last = S[-1]
    rec["detection_time_s"] = stamp_s(last.detection_time) if last.detected else float("inf")
    rec["detected_motor"] = int(last.faulty_motor) if last.detected else 0      # the isolation at the end
    first = next((s for s in S if s.detected), None)                             # the declaration
    rec["declaration_time_s"] = stamp_s(first.detection_time) if first is not None else float("inf")
    rec["declared_motor"] = int(first.faulty_motor) if first is not None else 0
    rec["threshold_n_m"] = float(last.threshold_n_m)
    _add_baseline(rec, cfg, t, len(keys))
    _add_truth(rec, msgs, keys)
    _add_fault_truth(rec, info, msgs.get("truth/fault") or {}, keys)
    return rec, info


def finite_or_none(x):
    return x if isinstance(x, (int, float)) and math.isfinite(x) else None


ROS_SHUTDOWN_TIMEOUT_S = 10.0


def finish_ros(node, log=None, timeout_s: float = ROS_SHUTDOWN_TIMEOUT_S) -> bool:
    """``node.destroy_node()`` and ``rclpy.try_shutdown()`` within ``timeout_s``; False (and
    a warning on ``log``) when they did not finish. A DDS teardown that hangs is rare but was
    seen once in the test suite (pifdi-orchestrator done and its results printed, then no
    exit for 150 s): the harness must not hold its results back for it. They run on a
    daemon thread; the caller exits without waiting (:func:`exit_now`)."""
    import threading

    import rclpy
    done = threading.Event()

    def work():
        try:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            done.set()
    threading.Thread(target=work, name="ros-shutdown", daemon=True).start()
    finished = done.wait(timeout_s)
    if not finished and log is not None:
        log.warning("ROS 2 shutdown (DDS teardown) not finished after %.0f s; exiting without it", timeout_s)
    return finished


def exit_now(code: int) -> None:
    """Flush and leave the process at once, without the interpreter's finalization (where
    the DDS library's own teardown can hang too): the end of a harness command-line run."""
    import logging
    import os
    import sys
    sys.stdout.flush()
    sys.stderr.flush()
    logging.shutdown()
    os._exit(int(code))
