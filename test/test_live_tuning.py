"""Live tuning and unexpected publishers (issue 17).

Fast tier: the core setters (the detector's threshold and debounce, the isolator stage's
``tune``), the schema's refusals (:class:`pifdi_estimators.ros.live.LiveParameters`), the
publisher-count status, and a node whose context is shut down while its diagnostics timer
runs (what a SIGTERM does) returning quietly.

Full tier (conftest.py): one real ``pifdi-fault-isolator`` process fed over DDS by this
test's node with a constant 0.5 N m roll residual, started with ``detector.threshold_n_m``
1.0 (no fault); set through its SetParameters service (what ``ros2 param set`` calls): out
of range, the wrong type, a read-only airframe parameter and all-zero axis weights refused
with their reason, then 0.3 accepted and the fault declared at the fifth sample after it;
a second publisher on /disturbance named on /diagnostics with its count, then gone.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bad_input_helpers as bi  # noqa: E402
import graph_helpers as gh  # noqa: E402

from pifdi_estimators.airframe import build_airframe  # noqa: E402
from pifdi_estimators.detection import CusumDetector, ThresholdDetector  # noqa: E402
from pifdi_estimators.params import ParameterError  # noqa: E402
from pifdi_estimators.pipeline import FdiConfig, IsolatorStage  # noqa: E402
from pifdi_estimators.ros.diagnostics import OK, WARN, publishers_status  # noqa: E402
from pifdi_estimators.ros.live import LiveParameters  # noqa: E402

ROLL = np.array([[0.5, 0.0, 0.0]])        # the residual of every sample [N m], body FRD


# ------------------------------------------------------------------ core setters (fast)
@pytest.mark.parametrize("cls", [ThresholdDetector, CusumDetector])
def test_detector_threshold_and_debounce_change_at_the_next_sample(cls):
    det = cls(1, 1.0, 5)
    t = iter(np.arange(100) * bi.DT)
    assert not any(det.step(next(t), np.array([0.5]))[0] for _ in range(20))     # below 1.0
    det.set_threshold(0.3)
    fired = [bool(det.step(next(t), np.array([0.5]))[0]) for _ in range(5)]
    assert fired == [False] * 4 + [True]                                          # the 5th sample above 0.3
    det = cls(1, 0.3, 5)
    for _ in range(3):
        det.step(next(t), np.array([0.5]))
    det.set_debounce(3)                       # already 3 above: declared at the next sample above
    assert det.step(next(t), np.array([0.5]))[0]
    for bad in (lambda: det.set_threshold(-1.0), lambda: det.set_threshold(np.nan), lambda: det.set_debounce(0)):
        with pytest.raises(ValueError):
            bad()
    assert det.threshold_n_m[0] == 0.3 and det.debounce_samples == 3


def _stage(**params):
    cfg = FdiConfig.from_params({"detector.threshold_n_m": 1.0, **params})
    return IsolatorStage(build_airframe({}), cfg, 1)


def _run(stage, k0, n):
    """n samples of the constant roll residual from sample k0; the outputs."""
    return [stage.step(k * bi.DT, ROLL, np.zeros((1, 3))) for k in range(k0, k0 + n)]


def test_stage_tune_takes_effect_at_the_next_sample_and_survives_a_reset():
    stage = _stage()
    assert not any(o.detected[0] for o in _run(stage, 0, 750))         # 0.5 < 1.0 N m, armed from 1 s
    stage.tune(threshold_n_m=0.3, debounce_samples=3)
    out = _run(stage, 750, 3)
    assert out[0].threshold_n_m[0] == 0.3 and [bool(o.new_detection[0]) for o in out] == [False, False, True]
    stage.reset()
    assert stage.threshold_n_m == 0.3 and stage.detector.debounce_samples == 3
    assert stage.cfg.detector.debounce_samples == 3
    stage.tune(axis_weights=[0.0, 1.0, 1.0])            # the roll residual no longer counts
    assert all(o.statistic_n_m[0] == 0.0 and not o.detected[0] for o in _run(stage, 0, 750))


def test_stage_tune_refuses_a_bad_value_and_changes_nothing():
    stage = _stage()
    with pytest.raises(ParameterError, match="at least one weight must be > 0"):
        stage.tune(threshold_n_m=0.3, axis_weights=[0.0, 0.0, 0.0])
    with pytest.raises(ParameterError, match="debounce_samples"):
        stage.tune(threshold_n_m=0.3, debounce_samples=0)
    assert stage.threshold_n_m == 1.0 and stage.detector.debounce_samples == 5
    with pytest.raises(ValueError, match="weighted_projection"):
        _stage(**{"isolation.method": "weighted_projection"}).tune(axis_weights=[1.0, 1.0, 0.5])
    with pytest.raises(ValueError, match="airspeed_schedule"):
        _stage(**{"detector.threshold_mode": "airspeed_schedule"}).tune(threshold_n_m=0.3)


# ------------------------------------------------------------------ refusals, statuses (fast)
class _Log:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(text)


def test_live_parameters_refuse_with_the_schema_reason_and_apply_through_the_core():
    tuned, log = [], _Log()
    live = LiveParameters("dob", ("stale_timeout_s",), {"stale_timeout_s": 2.0}, tuned.append, log)
    assert live.refusal("airframe.mass_kg", 3.0, "double").startswith(
        "airframe.mass_kg is read-only: the mixer and the airframe model are built at start-up")
    assert "input_qos.imu is read-only: the subscriptions" in live.refusal("input_qos.imu", "best_effort", "string")
    assert "has no effect in node 'dob'" in live.refusal("detector.threshold_n_m", 0.3, "double")
    assert live.refusal("stale_timeout_s", -1.0, "double") == "parameter 'stale_timeout_s': must be > 0, got -1.0"
    assert "(write 3.0)" in live.refusal("stale_timeout_s", 3, "int")
    assert live.refusal("use_sim_time", True, "bool") is None            # not the schema's: rclpy's
    assert live.refusal("stale_timeout_s", 3.0, "double") is None and tuned == []
    assert live.apply({"stale_timeout_s": 3.0}) is None
    assert tuned == [{"stale_timeout_s": 3.0}] and live.values["stale_timeout_s"] == 3.0
    st = live.status("hw")
    assert st.name == "dob: live parameters" and "stale_timeout_s 2.0 -> 3.0" in st.message
    assert "stale_timeout_s 2.0 -> 3.0" in log.lines[0]

    def refuse(changes):
        raise ValueError("core says no")
    live = LiveParameters("dob", ("stale_timeout_s",), {"stale_timeout_s": 2.0}, refuse, log)
    assert live.apply({"stale_timeout_s": 3.0}) == "core says no" and live.values["stale_timeout_s"] == 2.0


def test_publishers_status_names_a_topic_with_more_than_one_publisher():
    st = publishers_status("fault_isolator", {"/disturbance": 2, "/wind_moment": 1},
                           {"/disturbance": ["/dob", "/intruder"]}, "hw")
    assert st.level == bytes([WARN]) and st.name == "fault_isolator: input publishers"
    assert st.message == "/disturbance has 2 publishers (expected 1): /dob, /intruder"
    assert {kv.key: kv.value for kv in st.values}["/disturbance"] == "2"
    assert publishers_status("dob", {"/imu": 1, "/cmd_wrench": 0}, {}, "hw").level == bytes([OK])


def test_a_node_whose_context_is_shut_down_in_its_diagnostics_timer_returns_quietly(monkeypatch):
    """What a SIGTERM does while the timer runs (rclpy's handler shuts the context down):
    the publish fails with "publisher's context is invalid"; it used to raise into the
    executor (FATAL, a traceback, exit code 1: 8 of 20 SIGTERMs of a node with a 0.5 ms
    timer, docs/ros_graph.md)."""
    import rclpy
    from pifdi_estimators.nodes.fault_isolator_node import FaultIsolatorNode
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")      # never on anyone's graph
    rclpy.init(args=["fault_isolator"])
    try:
        node = FaultIsolatorNode()
        node.publish_diagnostics()              # running: publishes
        rclpy.shutdown()
        node.publish_diagnostics()              # shut down: returns, no RCLError
    finally:
        rclpy.try_shutdown()


# ------------------------------------------------------------------ a real node process (full)
class Feeder:
    """This test's node (its own context, on the isolator's domain): disturbance,
    wind_moment and motor_commands out, fault_status and /diagnostics in, the isolator's
    SetParameters service, and an intruder node for a second /disturbance publisher."""

    def __init__(self, domain: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from pifdi_msgs.msg import FaultStatus, MotorCommands
        from rcl_interfaces.srv import SetParameters
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from pifdi_estimators.ros.qos import data_qos
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = node = rclpy.create_node("live_tuning_feeder", context=self.ctx)
        self.W, self.M = WrenchStamped, MotorCommands
        topics = (("disturbance", WrenchStamped), ("wind_moment", WrenchStamped), ("motor_commands", MotorCommands))
        self.pubs = {t: node.create_publisher(typ, t, data_qos(1000)) for t, typ in topics}
        self.statuses, self.diags = [], []
        node.create_subscription(FaultStatus, "fault_status", self.statuses.append, data_qos(1000))
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self.diags.extend(m.status), 100)
        self.set_cli = node.create_client(SetParameters, "/fault_isolator/set_parameters")
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(node)

    def spin_until(self, cond, timeout_s: float = 60.0) -> bool:
        t_end = time.monotonic() + timeout_s
        while not cond() and time.monotonic() < t_end:
            self.ex.spin_once(timeout_sec=0.02)
        return cond()

    def feed(self, k0: int, n: int) -> None:
        """Samples k0 .. k0+n-1 at stamps k DT: d_total = ROLL, no wind, hover thrusts;
        then wait for the status of the last one (every sample through the core)."""
        for k in range(k0, k0 + n):
            stamp = bi._stamp(k * bi.DT)
            d, w = self.W(), self.W()
            for m in (d, w):
                m.header.stamp, m.header.frame_id = stamp, "base_link_frd"
            d.wrench.torque.x = float(ROLL[0, 0])
            mc = self.M(thrust_n=[bi.F_HOVER] * bi.N_MOTORS, normalized=[bi.F_HOVER / bi.F_MAX] * bi.N_MOTORS)
            mc.header.stamp, mc.header.frame_id = stamp, "base_link_frd"
            for topic, m in (("disturbance", d), ("wind_moment", w), ("motor_commands", mc)):
                self.pubs[topic].publish(m)
            self.ex.spin_once(timeout_sec=0.002)
        last = bi._stamp((k0 + n - 1) * bi.DT)
        assert self.spin_until(lambda: any(s.header.stamp == last and _from_data(s) for s in self.statuses),
                               30.0), "the isolator did not process the feed"

    def set(self, name: str, value):
        """SetParameters (what `ros2 param set` calls) of one parameter: (successful, reason)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        fut = self.set_cli.call_async(req)
        assert self.spin_until(fut.done, 30.0), "no SetParameters response"
        r = fut.result().results[0]
        return r.successful, r.reason

    def diag(self, name: str, pred=lambda s: True, timeout_s: float = 10.0):
        """The first /diagnostics status ``name`` (from now on) for which ``pred`` holds;
        None if there is none within ``timeout_s`` (50 diagnostic periods)."""
        n0 = len(self.diags)
        found = []

        def seen():
            found.extend(s for s in self.diags[n0:] if s.name == name and pred(s))
            del self.diags[n0:]
            return bool(found)
        return found[0] if self.spin_until(seen, timeout_s) else None

    def close(self):
        self.node.destroy_node()
        self.ctx.try_shutdown()


def _from_data(status) -> bool:
    """A status of an input sample (not the timer's "no data: ..." one)."""
    return not status.message.startswith("no data")


def _kv(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """One fault_isolator process (threshold 1.0 N m), fed 1.5 s of a 0.5 N m residual,
    then the set attempts, 0.5 s more, then an intruder on /disturbance; SIGTERM at the end.
    Returns what was seen."""
    import signal

    import rclpy
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    log_path = tmp_path_factory.mktemp("live") / "fault_isolator.log"
    t0 = time.monotonic()
    with open(log_path, "w") as log:
        proc = subprocess.Popen([str(gh.BIN / "pifdi-fault-isolator"), "--ros-args",
                                 "-p", "detector.threshold_n_m:=1.0", "-p", "diagnostic_period_s:=0.2",
                                 "-p", "stale_timeout_s:=30.0"],
                                cwd=gh.REPO, env=gh.graph_env(domain, tag), stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    mp = pytest.MonkeyPatch()
    mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")      # the feeder sees the isolator process
    f = Feeder(domain)
    out = {}
    try:
        assert f.spin_until(lambda: f.statuses and all(p.get_subscription_count() >= 1 for p in f.pubs.values())
                            and f.set_cli.service_is_ready()), "the isolator did not come up"
        f.feed(0, 750)                                     # 1.5 s: armed at 1 s, 0.5 < 1.0: no fault
        out["refused"] = {"out_of_range": f.set("detector.threshold_n_m", -1.0),
                          "integer": f.set("detector.threshold_n_m", 1),
                          "airframe": f.set("airframe.mass_kg", 3.0),
                          "debounce": f.set("detector.debounce_samples", 0),
                          "weights": f.set("detector.axis_weights", [0.0, 0.0, 0.0])}
        out["accepted"] = f.set("detector.threshold_n_m", 0.3)
        f.feed(750, 250)                                   # 0.5 s more: 0.5 > 0.3
        out["live"] = f.diag("fault_isolator: live parameters", lambda s: "0.3" in s.message)
        out["publishers_before"] = f.diag("fault_isolator: input publishers")
        intruder = rclpy.create_node("intruder", context=f.ctx)
        pub = intruder.create_publisher(f.W, "disturbance", 10)
        out["publishers_two"] = f.diag("fault_isolator: input publishers", lambda s: s.level == bytes([WARN]))
        intruder.destroy_publisher(pub)
        intruder.destroy_node()
        out["publishers_after"] = f.diag("fault_isolator: input publishers", lambda s: s.level == bytes([OK]))
        out["statuses"] = [(s.header.stamp.sec + s.header.stamp.nanosec * 1e-9, s.state, s.detected,
                            s.threshold_n_m, s.message) for s in f.statuses if _from_data(s)]
    finally:
        f.close()
        mp.undo()
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            out["exit_code"] = proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out["exit_code"] = proc.wait()
    out["log"] = log_path.read_text()
    out["wall_s"] = time.monotonic() - t0
    assert gh.wait_gone(tag, 10.0) == []
    return out


def test_a_lower_threshold_set_on_the_running_isolator_declares_at_the_fifth_sample_after_it(tuned):
    ok, reason = tuned["accepted"]
    assert ok, reason
    st = tuned["statuses"]
    before = [s for s in st if s[0] < 750 * bi.DT - 1e-9]
    after = [s for s in st if s[0] > 750 * bi.DT - 1e-9]
    assert len(before) == 750 and len(after) == 250                     # every sample through the core
    assert all(s[3] == 1.0 and not s[2] for s in before)                # the old threshold: no fault
    assert all(s[3] == 0.3 for s in after)                              # the new one from the next sample
    first = next(s for s in after if s[2])
    assert first[0] == pytest.approx(754 * bi.DT, abs=1e-9)             # debounce 5: samples 750..754
    assert "declared at 1.508 s" in first[4]
    assert "live parameter set: detector.threshold_n_m 1.0 -> 0.3" in tuned["log"]
    assert tuned["live"] is not None, "no live-parameters status showing 0.3"
    kv = _kv(tuned["live"])
    assert kv["detector.threshold_n_m"] == "0.3" and kv["changes"] == "1"


def test_out_of_range_wrong_type_and_read_only_values_are_refused_with_the_reason(tuned):
    r = tuned["refused"]
    assert r["out_of_range"] == (False, "parameter 'detector.threshold_n_m': must be > 0, got -1.0")
    assert r["integer"][0] is False and "expected type double, got int 1 (write 1.0)" in r["integer"][1]
    assert r["airframe"][0] is False
    assert r["airframe"][1].startswith("airframe.mass_kg is read-only: the mixer and the airframe model are built")
    assert r["debounce"] == (False, "parameter 'detector.debounce_samples': must be >= 1, got 0")
    assert r["weights"] == (False, "parameter 'detector.axis_weights': at least one weight must be > 0")
    assert "parameter change refused: airframe.mass_kg is read-only" in tuned["log"]


def test_a_second_publisher_on_disturbance_is_named_on_diagnostics_with_its_count(tuned):
    assert tuned["publishers_before"] is not None and tuned["publishers_before"].level == bytes([OK])
    two = tuned["publishers_two"]
    assert two is not None, "no WARN input-publishers status"
    assert two.message.startswith("/disturbance has 2 publishers (expected 1): ")
    assert "/live_tuning_feeder" in two.message and "/intruder" in two.message
    assert _kv(two)["/disturbance"] == "2" and _kv(two)["/wind_moment"] == "1"
    assert "/disturbance has 2 publishers, expected 1" in tuned["log"]      # logged once, WARN
    assert tuned["publishers_after"] is not None and _kv(tuned["publishers_after"])["/disturbance"] == "1"


def test_sigterm_ends_the_isolator_cleanly(tuned):
    assert tuned["exit_code"] == 0 and "Traceback" not in tuned["log"], tuned["log"][-2000:]
