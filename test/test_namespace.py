"""The graph's namespace (issue 17, "A namespace"): the orchestrator starts every node under
``--namespace`` (default /pifdi), so its topics cannot collide with an autopilot's /imu,
/odom, /fault_status; bags keep the names without it; a second graph on the domain runs
beside it in a namespace apart, and is refused in the same one (test_reconfiguration_guard)
or in one inside or around it.

One graph run (module fixture, 3 s simulated in lockstep, recorded): a real rclpy node in
this process subscribes to /pifdi/fault_status and to /fault_status and lists every topic
of the domain while it runs; a second orchestrator, started with it, runs 1 s on the same
domain with ``--namespace /other``. Before: every topic global (/fault_status, /imu),
no ``--namespace`` option, and a second graph refused ("the simulator refused to start")."""
from __future__ import annotations

import json
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_helpers as gh  # noqa: E402

DUR_S = 3.0
SHARED = {"/clock", "/diagnostics", "/rosout", "/parameter_events"}


# ---------------------------------------------------------------- names (no DDS)
@pytest.mark.parametrize("ns", ["/pifdi", "/", "/a/b_2", "/_x", "/a__b"])
def test_valid_namespaces_are_kept_and_accepted_by_ros(ns):
    from rclpy.validate_namespace import validate_namespace
    from pifdi_sim.graph.namespace import check_namespace
    assert check_namespace(ns) == ns and validate_namespace(ns)


@pytest.mark.parametrize("given, ok", [("pifdi", "/pifdi"), ("/pifdi/", "/pifdi"), ("//pifdi", "/pifdi")])
def test_a_namespace_is_made_absolute(given, ok):
    from pifdi_sim.graph.namespace import check_namespace
    assert check_namespace(given) == ok


@pytest.mark.parametrize("ns, why", [("/1a", "not starting with a digit"), ("/a b", "letters, digits"),
                                     ("/a-b", "letters, digits"), ("/a//b", "empty part"), ("", "invalid"),
                                     ("/a~", "letters, digits")])
def test_invalid_namespaces_are_refused_as_ros_would(ns, why):
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.validate_namespace import validate_namespace
    from pifdi_sim.graph.namespace import check_namespace
    with pytest.raises(ValueError, match=why):
        check_namespace(ns)
    with pytest.raises(InvalidNamespaceException):
        validate_namespace(ns or "")


def test_graphs_clash_only_in_the_same_namespace_or_one_inside_the_other():
    from pifdi_sim.graph.namespace import namespaces_overlap
    from pifdi_sim.graph.orchestrator import other_graph_nodes
    assert namespaces_overlap("/pifdi", "/pifdi") and namespaces_overlap("/", "/pifdi")
    assert namespaces_overlap("/v1/pifdi", "/v1") and not namespaces_overlap("/pifdi", "/pifdi2")
    assert not namespaces_overlap("/a", "/b")
    ours = [("dob", "/pifdi"), ("simulator", "/pifdi"), ("pifdi_orchestrator", "/pifdi")]
    own = {"dob": 1, "simulator": 1, "pifdi_orchestrator": 1}
    assert other_graph_nodes(ours + [("dob", "/other"), ("simulator", "/other")], own, "/pifdi") == []
    assert other_graph_nodes(ours + [("dob", "/")], own, "/pifdi") == ["/dob", "/pifdi/dob"]
    assert other_graph_nodes(ours + [("dob", "/pifdi")], own, "/pifdi") == ["/pifdi/dob"]


def test_bag_names_map_into_the_namespace_and_back():
    from pifdi_sim.graph.namespace import bag_topic, graph_topic
    assert graph_topic("/imu", "/pifdi") == "/pifdi/imu" and graph_topic("truth/wind", "/v1") == "/v1/truth/wind"
    assert graph_topic("/clock", "/pifdi") == "/clock" and graph_topic("/diagnostics", "/pifdi") == "/diagnostics"
    assert graph_topic("/imu", "/") == "/imu"
    assert bag_topic("/pifdi/fault_status", "/pifdi") == "/fault_status" and bag_topic("/imu", "/pifdi") == "/imu"


@pytest.mark.parametrize("cmd", ["pifdi-orchestrator", "pifdi-replay"])
def test_an_invalid_namespace_is_a_one_line_error(cmd, tmp_path):
    args = [str(gh.BIN / cmd), "--namespace", "/9lives"] + ([str(tmp_path)] if cmd == "pifdi-replay" else [])
    p = subprocess.run(args, capture_output=True, text=True, timeout=60, env=gh.graph_env(gh.new_domain_id()))
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert "argument --namespace: invalid namespace '/9lives': part '9lives'" in p.stderr, p.stderr


# ---------------------------------------------------------------- one graph run
def _watch(ctx, domain_out: dict, proc: subprocess.Popen, second_cmd, env):
    """Start ``second_cmd`` (the second graph, so both connect at once: one started while the
    other runs starved the first one's recorder on the 2 cores, 96 of 1501 truth samples lost),
    spin a test node (subscribed to /pifdi/fault_status and /fault_status) until ``proc``
    exits; the topics seen, the counts."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from pifdi_msgs.msg import FaultStatus
    from pifdi_estimators.ros.qos import data_qos
    node = Node("namespace_test_listener", context=ctx)
    counts = {"/pifdi/fault_status": 0, "/fault_status": 0}
    for t in counts:
        node.create_subscription(FaultStatus, t, lambda m, t=t: counts.__setitem__(t, counts[t] + 1), data_qos())
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    topics = set()
    second = subprocess.Popen(second_cmd, cwd=gh.REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True)
    t_end = time.monotonic() + 200
    while proc.poll() is None and time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
        topics |= {n for n, _ in node.get_topic_names_and_types()}
    for _ in range(20):                                  # what is still queued
        ex.spin_once(timeout_sec=0.05)
    node.destroy_node()
    domain_out.update(topics=topics, counts=counts, second=second)


@pytest.fixture(scope="module")
def ns_run(tmp_path_factory):
    from rclpy.context import Context
    import rclpy
    mp = pytest.MonkeyPatch()
    mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")     # the listener sees the graph's processes
    try:
        return _ns_run(tmp_path_factory, Context, rclpy)
    finally:
        mp.undo()


def _ns_run(tmp_path_factory, Context, rclpy):
    tmp = tmp_path_factory.mktemp("ns")
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    env = gh.graph_env(domain, tag)
    err, bag = tmp / "orchestrator.err", tmp / "bag"
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    t0 = time.monotonic()
    out: dict = {}
    try:
        with open(err, "w") as ferr:
            proc = subprocess.Popen(gh.orchestrator_cmd("--duration", str(DUR_S), "--no-figures", "--record", str(bag),
                                                        domain=domain),
                                    cwd=gh.REPO, env=env, stdout=subprocess.PIPE, stderr=ferr, text=True)
            second_cmd = gh.orchestrator_cmd("--namespace", "/other", "--duration", "1", "--no-figures", "-q",
                                             "--json", str(tmp / "other.json"), domain=domain)
            try:
                _watch(ctx, out, proc, second_cmd, gh.graph_env(domain, uuid.uuid4().hex))
                stdout, _ = proc.communicate(timeout=60)
                second = out["second"]
                s_out, s_err = second.communicate(timeout=60) if second else ("", "")
            finally:
                for p in (proc, out.get("second")):
                    if p is not None and p.poll() is None:
                        p.kill()
    finally:
        ctx.try_shutdown()
    wall = time.monotonic() - t0
    assert gh.wait_gone(tag, 10.0) == []
    print(f"namespace run: {wall:.1f} s wall")
    other = tmp / "other.json"
    out["second"] = (second.returncode if second else None, s_err,
                     json.loads(other.read_text()) if other.exists() else None)
    return dict(rc=proc.returncode, stdout=stdout, stderr=err.read_text(), bag=bag, domain=domain, **out)


def test_the_graph_publishes_under_pifdi_and_nothing_global(ns_run):
    r = ns_run
    assert r["rc"] == 0, r["stderr"][-3000:]
    print(r["counts"], sorted(r["topics"]))
    assert r["counts"]["/pifdi/fault_status"] > 0 and r["counts"]["/fault_status"] == 0, r["counts"]
    # every topic of the graph is under /pifdi except the domain-wide ones (the listener's own
    # /fault_status subscription shows as a topic: it has no publisher, counted 0 above)
    outside = ({t for t in r["topics"] if not t.startswith(("/pifdi/", "/other/"))}   # (/other: the second graph)
               - SHARED - {"/fault_status"})
    assert not outside, outside
    for t in ("/pifdi/imu", "/pifdi/odom", "/pifdi/cmd_wrench", "/pifdi/motor_commands", "/pifdi/disturbance",
              "/pifdi/wind_moment", "/pifdi/fault_residual", "/pifdi/truth/fault"):
        assert t in r["topics"], t
    assert "1501/1501 fault_status samples recorded" in r["stdout"], r["stdout"][-1500:]


def test_the_bag_keeps_the_names_without_the_namespace(ns_run):
    from pifdi_sim.graph.bags import bag_topics
    names = set(bag_topics(str(ns_run["bag"])))
    print(sorted(names))
    assert {"/imu", "/odom", "/cmd_wrench", "/motor_commands", "/fault_status", "/clock"} <= names
    assert not any(t.startswith("/pifdi") for t in names)


def test_a_second_graph_in_another_namespace_runs_beside_it(ns_run):
    """Both complete, nothing lost; their estimators share /clock (sim time), which they use
    only for log and /diagnostics stamps, not for the estimates (those follow the message
    stamps) or the stale timeouts (monotonic wall time)."""
    rc, err, res = ns_run["second"]
    assert rc == 0 and res is not None, err[-3000:]
    print(f"/other: {res['samples']}/{res['samples_expected']} samples, {res['wall_time_s']:.1f} s wall")
    assert res["samples"] == res["samples_expected"] == 501 and not res["messages_missing"]
    assert "another pifdi graph" not in err and "Traceback" not in err
    assert "/other/" in " ".join(sorted(ns_run["topics"]))
