"""The three estimator stages in one process (pifdi-fdi, ``pifdi-orchestrator --fdi-process
single``) against the three separate nodes, both real processes over DDS.

One lockstep run of Case 1 cut at CASE1_BAG_S (the fault at 10 s, its declaration and the
severity read after it) with the single process, recorded into a bag, beside the session's
recorded run of the same scenario through the separate nodes (conftest.case1_recorded):

1. fault_status (state, detected, motor, kind, severity, residual) and fault_residual, and
   the other stage outputs, are the separate nodes' at every stamp, to 1e-9;
2. every estimator output topic has one publisher, the node /pifdi/fdi, all through the run
   (a probe process watches the graph), and none of the separate nodes is on the domain;
3. /diagnostics carries the separate nodes' statuses under their names, the node-level ones
   ("<node>: outputs", ...) under fdi's.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_helpers as gh  # noqa: E402
from conftest import CASE1_BAG_S  # noqa: E402

OUTPUTS = ("/wind_velocity", "/wind_moment", "/disturbance", "/fault_residual", "/fault_status")
NS = "/pifdi"      # the orchestrator's default namespace


# ---------------------------------------------------------------- probe process
def probe(out_path: str, timeout_s: float) -> None:
    """Separate process: until ``out_path``.stop exists, every 0.2 s the publishers (absolute
    node names; an endpoint whose node is not known yet is counted, not named) of each
    estimator output and the nodes of the domain; writes their union and the largest
    publisher count seen per topic as JSON."""
    import os
    import rclpy
    from rclpy.node import Node
    from pifdi_sim.nodes.status_guard import UNKNOWN_NODE
    rclpy.init()
    node = Node("fdi_test_probe")
    pubs: dict[str, set] = {t: set() for t in OUTPUTS}
    most = dict.fromkeys(OUTPUTS, 0)
    nodes: set = set()
    t_end = time.monotonic() + timeout_s
    try:
        while time.monotonic() < t_end and not os.path.exists(out_path + ".stop"):
            for t in OUTPUTS:
                info = node.get_publishers_info_by_topic(NS + t)
                most[t] = max(most[t], len(info))
                pubs[t].update(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in info
                               if i.node_name != UNKNOWN_NODE)      # its node not discovered yet
            nodes.update(f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces())
            time.sleep(0.2)
    finally:
        Path(out_path).write_text(json.dumps({"publishers": {t: sorted(v) for t, v in pubs.items()},
                                              "most": most, "nodes": sorted(nodes)}))
        node.destroy_node()
        rclpy.try_shutdown()


# ---------------------------------------------------------------- the single-process run
@pytest.fixture(scope="module")
def single_run(tmp_path_factory):
    """(bag, --json results, probe JSON, wall time [s]) of the single-process run."""
    d = tmp_path_factory.mktemp("fdi_single")
    bag, js, seen = d / "bag", d / "live.json", str(d / "probe.json")
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    env = gh.graph_env(domain, tag)
    pr = subprocess.Popen([sys.executable, __file__, "probe", seen, "300"], env=env, cwd=gh.REPO)
    t0 = time.monotonic()
    try:
        p = subprocess.run(gh.orchestrator_cmd("--fdi-process", "single", "--duration", str(CASE1_BAG_S),
                                               "--no-figures", "--json", str(js), "--record", str(bag), "-q",
                                               domain=domain),
                           cwd=gh.REPO, env=env, capture_output=True, text=True, timeout=240)
        wall = time.monotonic() - t0
        Path(seen + ".stop").write_text("")
        pr.wait(timeout=30)
    finally:
        if pr.poll() is None:
            pr.kill()
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    print(f"single-process graph run: {wall:.1f} s wall")
    return bag, json.loads(js.read_text()), json.loads(Path(seen).read_text()), wall


def _by_stamp(bag, topic: str) -> dict:
    from pifdi_sim.graph.bags import decode_bag
    from pifdi_sim.graph.recording import index_by_stamp
    return index_by_stamp(topic, decode_bag(bag, [topic]).get(topic, []))


def _close(a, b) -> bool:
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-9


def _status_key(s):
    return (s.state, s.detected, s.faulty_motor, s.fault_kind, s.message)


def _status_values(s):
    r = s.residual_n_m
    return (s.severity_fraction, s.severity_n, s.residual_norm_n_m, s.threshold_n_m, r.x, r.y, r.z,
            *s.isolation_scores)


def _vector(topic: str, m):
    if topic == "/wind_velocity":
        return (m.vector.x, m.vector.y, m.vector.z)
    t = m.wrench.torque
    return (t.x, t.y, t.z)


def test_single_process_gives_the_separate_nodes_statuses_and_residuals(single_run, case1_recorded):
    bag1, res1, _, _ = single_run
    bag3, res3 = case1_recorded
    n = int(round(CASE1_BAG_S * 500)) + 1
    s1, s3 = _by_stamp(bag1, "/fault_status"), _by_stamp(bag3, "/fault_status")
    assert len(s1) == len(s3) == n and s1.keys() == s3.keys()
    assert any(s.detected for s in s3.values())                # the fault is declared in the compared span
    diff = [k for k in s3 if _status_key(s1[k]) != _status_key(s3[k])
            or not all(map(_close, _status_values(s1[k]), _status_values(s3[k])))]
    assert not diff, f"{len(diff)} statuses differ, first at {diff[0] * 1e-9:.4f} s"
    for topic in ("/fault_residual", "/disturbance", "/wind_moment", "/wind_velocity"):
        a, b = _by_stamp(bag1, topic), _by_stamp(bag3, topic)
        assert a.keys() == b.keys() and len(a) == n, topic
        bad = [k for k in b if not all(map(_close, _vector(topic, a[k]), _vector(topic, b[k])))]
        assert not bad, f"{topic}: {len(bad)} samples differ"
    for key in ("detection_time_s", "isolated_motor", "severity_fraction"):
        assert res1[key] == res3[key], key
    assert not res1["messages_missing"]


def test_every_output_has_one_publisher_the_fdi_node(single_run):
    _, _, seen, _ = single_run
    for topic in OUTPUTS:
        assert seen["publishers"][topic] == [f"{NS}/fdi"], (topic, seen)
        assert seen["most"][topic] == 1, (topic, seen)
    assert f"{NS}/fdi" in seen["nodes"] and f"{NS}/simulator" in seen["nodes"]
    assert not {f"{NS}/{n}" for n in ("wind_ekf", "dob", "fault_isolator")} & set(seen["nodes"]), seen["nodes"]


def _status_names(bag) -> set:
    from pifdi_sim.graph.bags import decode_bag
    return {st.name for arr in decode_bag(bag, ["/diagnostics"]).get("/diagnostics", []) for st in arr.status
            if not st.name.startswith("simulator")}


def test_diagnostics_has_the_separate_nodes_statuses(single_run, case1_recorded):
    one, three = _status_names(single_run[0]), _status_names(case1_recorded[0])
    per_node = ("outputs", "input publishers", "live parameters")
    stages = {n for n in three if n.split(": ", 1)[1] not in per_node}
    assert "fault_isolator: fault isolation" in stages and f"wind_ekf: input {NS}/imu" in stages
    assert one == stages | {f"fdi: {what}" for what in per_node}


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "probe":
        probe(sys.argv[2], float(sys.argv[3]))
    else:
        sys.exit("usage: test_fdi_process.py probe OUT.json TIMEOUT_S")


def test_a_graph_replay_through_the_single_process_gives_the_in_process_replay(case1_recorded, tmp_path):
    """``pifdi-replay --fdi-process single``: the first 3 s of the session's Case 1 bag through
    pifdi-fdi (one process) and the bag player over DDS give the in-process replay's results,
    every field to 1e-9, with no sample lost; the replay says which processes it started."""
    from pifdi_sim.graph.bags import bag_run_info, read_bag, write_bag
    cut = tmp_path / "first_3_s"
    write_bag(cut, [r for r in read_bag(case1_recorded[0]) if r[2] < 3e9], run_info=bag_run_info(case1_recorded[0]))
    out = {}
    for mode, args in (("graph", ["--fdi-process", "single", "--domain-id", str(gh.new_domain_id())]),
                       ("in_process", ["--in-process"])):
        js = tmp_path / f"{mode}.json"
        p = subprocess.run([str(gh.BIN / "pifdi-replay"), str(cut), "--json", str(js), *args], cwd=gh.REPO,
                           env=gh.graph_env(gh.new_domain_id(), uuid.uuid4().hex), capture_output=True, text=True,
                           timeout=240)
        assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
        out[mode] = (json.loads(js.read_text()), p.stderr)
    graph, ip = out["graph"][0], out["in_process"][0]
    assert "estimator processes: fdi (pifdi-fdi)" in out["graph"][1]
    assert graph["lost"] == {} and graph["samples"] == ip["samples"] > 1000
    compared = 0
    for key in sorted(set(ip) - {"mode", "wall_time_s", "lost", "bag"}):
        a, b = graph[key], ip[key]
        if isinstance(b, float) and math.isfinite(b):
            assert a == pytest.approx(b, abs=1e-9), key
            compared += 1
        else:
            assert a == b, key
    assert compared >= 3          # p1_max_residual_n_m (every status), the attitude errors, ...
