"""Record Case 1 (cut at 11.5 s) through the graph into an MCAP bag (one per module),
open it with rosbags and mcap, replay it into fresh estimator nodes and in-process, and
feed an FLU/ENU, best-effort, renamed copy of it through the frame/QoS/remap parameters."""
from __future__ import annotations

import json
import math
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_helpers as gh  # noqa: E402


def _run_tool(script, *args, tmp_path, timeout=240.0):
    import subprocess
    domain = gh.new_domain_id()
    return subprocess.run([str(gh.BIN / script), *args, "--domain-id", str(domain)], cwd=gh.REPO,
                          env=gh.graph_env(domain, uuid.uuid4().hex), capture_output=True, text=True, timeout=timeout)


gh.run_orchestrator_like = _run_tool


def _start_tool(script, *args, tmp_path):
    """``script`` started in the background on its own domain (output into files in tmp_path):
    finish it with :func:`graph_helpers.finish`, a CompletedProcess as from :func:`_run_tool`."""
    domain = gh.new_domain_id()
    return gh.start([str(gh.BIN / script), *args, "--domain-id", str(domain)], domain=domain, out_dir=tmp_path,
                    name=script)

from conftest import CASE1_BAG_S as CUT_S  # noqa: E402


@pytest.fixture(scope="module")
def recorded(case1_recorded):
    """The session's Case 1 bag (conftest.case1_recorded) and its live results."""
    return case1_recorded


def test_bag_opens_with_rosbags_and_mcap(recorded):
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader
    from pifdi_sim.graph.bags import GRAPH_TOPICS, ros_class
    bag, _ = recorded
    n = {}
    with AnyReader([bag]) as r:
        assert {c.topic for c in r.connections} == set(GRAPH_TOPICS)
        for con, _, raw in r.messages():
            m = r.deserialize(raw, con.msgtype)
            assert type(m).__name__ == con.msgtype.replace("/", "__")
            n[con.topic] = n.get(con.topic, 0) + 1
    assert n["/imu"] == n["/fault_status"] == int(round(CUT_S * 500)) + 1
    with open(next(bag.glob("*.mcap")), "rb") as f:
        reader = make_reader(f)
        k = 0
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "ros2msg" and schema.name == GRAPH_TOPICS[channel.topic]
            m = deserialize_message(message.data, ros_class(schema.name))
            assert type(m).__name__ == schema.name.split("/")[-1]
            k += 1
    assert k == sum(n.values())


def test_in_process_replay_matches_live(recorded):
    from pifdi_sim.graph.bags import bag_run_info
    from pifdi_sim.graph.replay import analyse_bag, replay_params, results
    bag, live = recorded
    params = replay_params(bag)
    m, text = results(analyse_bag(bag, params), params, bag_run_info(bag), "in-process")
    print(text)
    assert m["detection_time_s"] == pytest.approx(live["detection_time_s"], abs=1e-9)
    assert m["isolated_motor"] == live["isolated_motor"] == 1
    assert m["severity_fraction"] == pytest.approx(live["severity_fraction"], abs=1e-9)


def test_graph_replay_matches_live(recorded, tmp_path):
    bag, live = recorded
    js = tmp_path / "replay.json"
    p = gh.run_orchestrator_like("pifdi-replay", str(bag), "--json", str(js), "-q", tmp_path=tmp_path)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    r = json.loads(js.read_text())
    print(f"live: {live['detection_time_s']} {live['isolated_motor']} {live['severity_fraction']}; "
          f"replay: {r['detection_time_s']} {r['isolated_motor']} {r['severity_fraction']} ({r['wall_time_s']:.1f} s)")
    assert r["samples"] == int(round(CUT_S * 500)) + 1, p.stderr[-3000:]
    assert not r["lost"], p.stderr[-3000:]
    assert r["detection_time_s"] == pytest.approx(live["detection_time_s"], abs=1e-9)
    assert r["isolated_motor"] == live["isolated_motor"]
    assert r["severity_fraction"] == pytest.approx(live["severity_fraction"], abs=1e-9)


def _flu_copy(src, dst, t0_s, native_dst):
    """REP-103 copy of the inputs from t0_s on, under MAVROS-like names, best-effort QoS;
    and the native window for comparison."""
    from rclpy.serialization import deserialize_message, serialize_message
    from pifdi_estimators.frames import flu_enu_to_frd_ned_quat, frd_to_flu
    from pifdi_sim.graph.bags import bag_run_info, read_bag, ros_class, write_bag
    names = {"/imu": "/mavros/imu/data", "/odom": "/mavros/local_position/odom", "/cmd_wrench": "/fc/cmd_wrench",
             "/motor_commands": "/fc/motor_commands"}
    keep = list(names) + ["/truth/fault", "/truth/wind", "/truth/odometry", "/attitude_setpoint",
                          "/truth/wind_moment", "/truth/fault_moment"]
    flu, nat = [], []

    def q_set(q, arr):
        q.w, q.x, q.y, q.z = (float(x) for x in arr)

    def v_set(v, arr):
        v.x, v.y, v.z = (float(x) for x in arr)

    for topic, mt, t, data in read_bag(src, keep):
        if t < t0_s * 1e9:
            continue
        nat.append((topic, mt, t, data))
        if topic not in names:
            flu.append((topic, mt, t, data))
            continue
        m = deserialize_message(data, ros_class(mt))
        if topic == "/imu":
            o = m.orientation
            q_set(o, flu_enu_to_frd_ned_quat(np.array([[o.w, o.x, o.y, o.z]]))[0])
            for v in (m.angular_velocity, m.linear_acceleration):
                v_set(v, frd_to_flu(np.array([v.x, v.y, v.z])))
        elif topic == "/odom":
            o = m.pose.pose.orientation
            q_set(o, flu_enu_to_frd_ned_quat(np.array([[o.w, o.x, o.y, o.z]]))[0])
            v = m.twist.twist.linear
            v_set(v, frd_to_flu(np.array([v.x, v.y, v.z])))
        elif topic == "/cmd_wrench":
            for v in (m.wrench.force, m.wrench.torque):
                v_set(v, frd_to_flu(np.array([v.x, v.y, v.z])))
        flu.append((names[topic], mt, t, serialize_message(m)))
    info = bag_run_info(src)
    write_bag(dst, flu, run_info=info, qos={n: "best_effort" for n in names.values()})
    write_bag(native_dst, nat, run_info=info)
    return names


def test_flu_enu_best_effort_bag_gives_the_same_diagnosis(recorded, tmp_path):
    from pifdi_sim.graph.bags import bag_run_info
    from pifdi_sim.graph.replay import analyse_bag, replay_params, results
    bag, _ = recorded
    names = _flu_copy(bag, tmp_path / "flu_bag", 8.0, tmp_path / "native_bag")
    js = tmp_path / "flu.json"
    args = [str(tmp_path / "flu_bag"), "--json", str(js), "-q", "--player-qos", "best_effort",
            "--set", "input_frame=flu_enu"]
    for k, v in names.items():
        args += ["--map", f"{v}:={k}"]
    for t in ("imu", "odom", "cmd_wrench", "motor_commands"):
        args += ["--set", f"input_qos.{t}=best_effort"]
    through_graph = _start_tool("pifdi-replay", *args, tmp_path=tmp_path)
    params = replay_params(tmp_path / "native_bag")      # the in-process reference meanwhile
    ref, _ = results(analyse_bag(tmp_path / "native_bag", params), params, bag_run_info(bag), "native window")
    p = gh.finish(through_graph)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    r = json.loads(js.read_text())
    print(f"native window: {ref['detection_time_s']} {ref['isolated_motor']} {ref['severity_fraction']}; "
          f"FLU/ENU best effort: {r['detection_time_s']} {r['isolated_motor']} {r['severity_fraction']}")
    assert math.isfinite(ref["detection_time_s"])
    assert r["detection_time_s"] == pytest.approx(ref["detection_time_s"], abs=0.002 + 1e-9)
    assert r["isolated_motor"] == ref["isolated_motor"] == 1
    assert abs(r["severity_fraction"] - ref["severity_fraction"]) * 100 <= 0.5


def _jittered_copy(src, dst, t0_s, native_dst, shift_ns=700_000):
    """The inputs from t0_s on with the odometry and command stamps shifted by shift_ns, as
    an autopilot's topics would be (each with its own stamp); and the native window."""
    from rclpy.serialization import deserialize_message, serialize_message
    from pifdi_sim.graph.bags import bag_run_info, read_bag, ros_class, write_bag
    shifted = ("/odom", "/cmd_wrench", "/motor_commands")
    keep = ["/imu", *shifted, "/truth/fault", "/truth/wind", "/truth/odometry", "/attitude_setpoint",
            "/truth/wind_moment", "/truth/fault_moment"]
    out, nat = [], []
    for topic, mt, t, data in read_bag(src, keep):
        if t < t0_s * 1e9:
            continue
        nat.append((topic, mt, t, data))
        if topic in shifted:
            m = deserialize_message(data, ros_class(mt))
            ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec + shift_ns
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            data = serialize_message(m)
        out.append((topic, mt, t, data))
    info = bag_run_info(src)
    write_bag(dst, out, run_info=info)
    write_bag(native_dst, nat, run_info=info)


def test_latest_pairing_diagnoses_inputs_with_their_own_stamps(recorded, tmp_path):
    """Autopilot topics are not stamped together: exact pairing finds nothing, sync_mode=latest
    (odometry and commands held, within sync_max_age_s) gives the native diagnosis."""
    from pifdi_sim.graph.bags import bag_run_info
    from pifdi_sim.graph.replay import analyse_bag, replay_params, results
    bag, _ = recorded
    _jittered_copy(bag, tmp_path / "jit_bag", 8.0, tmp_path / "native_bag")
    params = replay_params(tmp_path / "native_bag")
    info = bag_run_info(bag)
    ref, _ = results(analyse_bag(tmp_path / "native_bag", params), params, info, "native")
    exact = analyse_bag(tmp_path / "jit_bag", params)
    assert len(exact["fault_status"]) == 0                      # nothing pairs by exact stamp
    latest = analyse_bag(tmp_path / "jit_bag", params, opts={"sync_mode": "latest", "sync_max_age_s": 0.005})
    m, _ = results(latest, params, info, "latest")
    print(f"native: {ref['detection_time_s']} {ref['isolated_motor']} {ref['severity_fraction']}; "
          f"latest: {m['detection_time_s']} {m['isolated_motor']} {m['severity_fraction']}")
    assert len(latest["fault_status"]) >= 0.99 * len(analyse_bag(tmp_path / "native_bag", params)["fault_status"])
    # the held odometry/commands lag the IMU by up to one sample here (their stamps are 0.7 ms
    # later, so the previous sample's values are used): a few samples of extra latency at most
    assert m["detection_time_s"] == pytest.approx(ref["detection_time_s"], abs=0.010)
    assert m["isolated_motor"] == ref["isolated_motor"] == 1
    assert abs(m["severity_fraction"] - ref["severity_fraction"]) * 100 <= 1.0


def test_per_motor_normalised_commands_give_the_same_diagnosis(recorded):
    """command_source=motors with normalised outputs through the thrust curve (what autopilots
    expose) instead of the torque/thrust wrench: the same diagnosis in-process."""
    from pifdi_sim.graph.bags import bag_run_info
    from pifdi_sim.graph.replay import analyse_bag, replay_params, results
    bag, live = recorded
    params = replay_params(bag)
    opts = {"command_source": "motors", "motor_command_units": "normalized"}
    m, _ = results(analyse_bag(bag, params, opts=opts), params, bag_run_info(bag), "motors")
    assert m["detection_time_s"] == pytest.approx(live["detection_time_s"], abs=1e-9)
    assert m["isolated_motor"] == live["isolated_motor"] == 1
    assert m["severity_fraction"] == pytest.approx(live["severity_fraction"], abs=1e-6)


def test_interrupted_graph_replay_stops_its_nodes_and_exits_130(recorded, tmp_path):
    """Ctrl-C (SIGINT) mid-replay: the estimator nodes and the bag player are stopped, the
    replay exits 130. Started with SIGINT ignored, as a non-interactive shell starts a
    background job: the replay sets its handler itself."""
    import signal
    import subprocess
    import time
    bag, _ = recorded
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    log = open(tmp_path / "replay.log", "w+")
    p = subprocess.Popen([str(gh.BIN / "pifdi-replay"), str(bag), "--domain-id", str(domain)], cwd=gh.REPO,
                         env=gh.graph_env(domain, tag), stdout=log, stderr=subprocess.STDOUT, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and len([q for q in gh.tagged_pids(tag) if q != p.pid]) < 4:
            assert p.poll() is None, log.read()
            time.sleep(0.2)
        time.sleep(2.0)
    finally:
        rc = gh.interrupt(p)
    log.seek(0)
    text = log.read()
    assert rc == 130, text
    assert "interrupted; the nodes are stopped" in text
    assert gh.wait_gone(tag, 10.0) == []


def _motors_only_copy(src, dst, t0_s):
    """The bag from t0_s on without /cmd_wrench: the inputs an autopilot log gives (pifdi-import)."""
    from pifdi_sim.graph.bags import bag_run_info, read_bag, write_bag
    write_bag(dst, [r for r in read_bag(src) if r[0] != "/cmd_wrench" and r[2] >= t0_s * 1e9],
              run_info=bag_run_info(src))


def test_graph_replay_of_a_motors_only_bag_with_a_geometry_from_a_file(recorded, tmp_path):
    """command_source=motors and no /cmd_wrench in the bag: the graph replay does not wait for a
    /cmd_wrench link (it stopped at "replay graph not connected: ['/cmd_wrench']"); the
    geometry is named from a geometries file of one's own (airframe.geometry_file), which the
    nodes must read as the in-process run does. Same declaration and severity both ways."""
    import yaml
    from pifdi_sim.graph import replay
    bag, _ = recorded
    _motors_only_copy(bag, tmp_path / "motors_bag", 8.0)
    presets = yaml.safe_load((gh.REPO / "config" / "geometries.yaml").read_text())
    (tmp_path / "geoms.yaml").write_text(yaml.safe_dump({"my_hexa": presets["hexa_x"]}))
    params = tmp_path / "motors.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "command_source": "motors", "motor_command_units": "normalized",
        "airframe": {"geometry": "my_hexa", "geometry_file": str(tmp_path / "geoms.yaml")}}}}))
    args = [str(tmp_path / "motors_bag"), "--params", str(params), "-q"]
    through_graph = _start_tool("pifdi-replay", *args, "--json", str(tmp_path / "graph.json"), tmp_path=tmp_path)
    assert replay.main(args + ["--in-process", "--json", str(tmp_path / "ref.json")]) == 0     # meanwhile
    p = gh.finish(through_graph)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    ref, r = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("ref", "graph"))
    print(f"in-process: {ref['detection_time_s']} {ref['isolated_motor']} {ref['severity_fraction']}; "
          f"graph: {r['detection_time_s']} {r['isolated_motor']} {r['severity_fraction']} ({r['wall_time_s']:.1f} s)")
    assert math.isfinite(ref["detection_time_s"]) and ref["isolated_motor"] == 1
    assert not r["lost"], p.stderr[-3000:]
    assert r["detection_time_s"] == pytest.approx(ref["detection_time_s"], abs=1e-9)
    assert r["isolated_motor"] == ref["isolated_motor"]
    assert r["severity_fraction"] == pytest.approx(ref["severity_fraction"], abs=1e-9)
