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

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bad_input_helpers as bi  # noqa: E402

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
