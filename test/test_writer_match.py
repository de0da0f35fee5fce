"""The start-up handshake: a node's "<node>: outputs" status reports its writers' own
matched counts, and WriterMatchWatch holds the start until every writer has matched every
reader the harness sees (a reliable, volatile writer drops what it publishes before).

Real rclpy nodes in one private context on a private domain; one reader has a QoS the
writer cannot match (transient-local against volatile), so the watch must keep waiting."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_helpers as gh  # noqa: E402


def _spin_until(ex, cond, timeout_s=15.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
        if cond():
            return True
    return False


@pytest.fixture
def ctx(monkeypatch):
    import rclpy
    from rclpy.context import Context
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    c = Context()
    rclpy.init(context=c, domain_id=gh.new_domain_id())
    yield c
    c.try_shutdown()


def test_parse_outputs_status_ignores_other_statuses():
    from pifdi_estimators.ros.diagnostics import OK, diagnostic_status, parse_outputs_status
    assert parse_outputs_status(diagnostic_status(OK, "dob: input /imu", "ok", [("rate_hz", "500")], "x")) is None
    got = parse_outputs_status(diagnostic_status(OK, "dob: outputs", "", [("/disturbance", 2)], "x"))
    assert got == ("dob", {"/disturbance": 2})


def test_watch_waits_for_the_writers_own_match(ctx):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from geometry_msgs.msg import WrenchStamped
    from pifdi_estimators.ros.diagnostics import OutputsReporter, writers_matched
    from pifdi_estimators.ros.qos import data_qos
    from pifdi_sim.graph.recording import WriterMatchWatch
    talker = Node("talker", context=ctx)
    pub = talker.create_publisher(WrenchStamped, "/w_test", data_qos())
    rep = OutputsReporter(talker, [pub], period_s=0.1)
    harness = Node("harness", context=ctx)
    watch = WriterMatchWatch(harness, ["talker"])
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(talker)
    ex.add_node(harness)
    try:
        assert watch.unmatched() == ["talker (no outputs report yet)"]
        assert _spin_until(ex, lambda: "talker" in watch.counts)
        assert watch.counts["talker"] == {"/w_test": 0}
        assert not writers_matched(talker, [pub])          # at least one subscriber is required

        harness.create_subscription(WrenchStamped, "/w_test", lambda m: None, data_qos())
        assert _spin_until(ex, lambda: watch.counts["talker"].get("/w_test") == 1 and not watch.unmatched())
        assert writers_matched(talker, [pub])

        # a reader the writer can never match: seen in the graph, never matched
        bad = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        harness.create_subscription(WrenchStamped, "/w_test", lambda m: None, bad)
        assert _spin_until(ex, lambda: harness.count_subscribers("/w_test") == 2)
        assert not _spin_until(ex, lambda: not watch.unmatched(), timeout_s=2.0)
        assert watch.unmatched() == ["/w_test (talker's writer matched 1 of 2 subscribers)"]
        assert watch.unmatched({"/w_test": 1}) == []        # the graph's own reader is matched: enough
        assert watch.unmatched({"/w_test": 2}) != []
        assert watch.counts["talker"] == {"/w_test": 1}

        rep.stop()                                          # no more reports after the start
        _spin_until(ex, lambda: False, timeout_s=0.3)       # (one may be in flight)
        watch.counts.clear()
        _spin_until(ex, lambda: False, timeout_s=0.6)
        assert "talker" not in watch.counts
    finally:
        ex.shutdown()
        talker.destroy_node()
        harness.destroy_node()


def test_finish_ros_gives_up_on_a_shutdown_that_hangs():
    """recording.finish_ros: a DDS teardown that never returns (seen once: the
    orchestrator done, then no exit for 150 s) is abandoned after its timeout."""
    import threading
    from pifdi_sim.graph.recording import finish_ros

    class Stuck:
        released = threading.Event()

        def destroy_node(self):
            self.released.wait()        # never set: the daemon thread stays here

    t0 = time.monotonic()
    assert finish_ros(Stuck(), timeout_s=0.3) is False
    assert time.monotonic() - t0 < 2.0
