"""The pifdi node graph as real processes over DDS (each test on its own ROS_DOMAIN_ID,
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).

1. Case 1 (cut at 11.5 s: it still contains the gust, the fault at 10 s, the detection
   and the severity read 1 s later) through the graph in lockstep gives the detection
   time, the motor and the severity of the in-process run of the same scenario and seed.
2. A separate subscriber process receives every topic with its documented type and rate;
   fault_status and /diagnostics go from OK to ERROR at the detection, naming the motor.
3. Killing a node mid-run makes the orchestrator exit non-zero naming it, with nothing
   left behind; Ctrl-C stops everything; an invalid parameter is rejected by name.
"""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_helpers as gh  # noqa: E402
from conftest import CASE1_BAG_S as CUT_S  # noqa: E402  (the shared recorded Case 1 is cut there too)

DUR_S, FAULT_S = 4.0, 2.5


def _fail_msg(proc) -> str:
    return f"rc={proc.returncode}\n--- stdout\n{proc.stdout[-4000:]}\n--- stderr\n{proc.stderr[-6000:]}"


# ---------------------------------------------------------------- 1. equivalence
def _in_process(params, sc):
    """The scenario in-process: (its data, the wall time [s])."""
    from pifdi_sim.plant.simulation import run_in_process
    t0 = time.monotonic()
    data = run_in_process(params, sc)
    return data, time.monotonic() - t0


@pytest.mark.parametrize("preset", [None, "config/presets/robust.yaml"], ids=["paper", "robust"])
def test_case1_graph_matches_in_process(tmp_path, preset, request):
    """Paper-faithful defaults, and the robust preset, whose isolator pairs the wind node's
    air_data (airspeed schedule, sign test) and whose wind node takes fault_status back.
    The paper-faithful run is the session's recorded Case 1 (conftest.case1_recorded: the
    same lockstep run, cut at CUT_S, recording too)."""
    from pifdi_sim.experiments.case1 import metrics_for
    from pifdi_sim.experiments.scenario import load_scenario
    from pifdi_sim.plant.simulation import merged_params

    sc = load_scenario("case1")
    sc.duration_s = CUT_S
    params = merged_params([str(gh.REPO / preset)] if preset else [])
    t0 = time.monotonic()
    if preset is None:
        g = request.getfixturevalue("case1_recorded")[1]
        wall_graph = time.monotonic() - t0
        data, wall_ip = _in_process(params, sc)
    else:
        # the graph in its own processes, the in-process run here meanwhile (lockstep: the
        # graph's processes take turns, they leave a core free most of the time)
        domain, tag = gh.new_domain_id(), uuid.uuid4().hex
        out = tmp_path / "graph.json"
        cmd = gh.orchestrator_cmd("--scenario", "case1", "--duration", str(CUT_S), "--pacing", "lockstep",
                                  "--no-figures", "--json", str(out), "-q", "--params", str(gh.REPO / preset),
                                  domain=domain)
        with open(tmp_path / "orch.out", "w+") as fo, open(tmp_path / "orch.err", "w+") as fe:
            p = subprocess.Popen(cmd, cwd=gh.REPO, env=gh.graph_env(domain, tag), stdout=fo, stderr=fe, text=True)
            try:
                data, wall_ip = _in_process(params, sc)
                p.wait(timeout=240)
            finally:
                if p.poll() is None:
                    p.kill()
            wall_graph = time.monotonic() - t0
            fo.seek(0)
            fe.seek(0)
            proc = subprocess.CompletedProcess(cmd, p.returncode, fo.read(), fe.read())
        assert proc.returncode == 0, _fail_msg(proc)
        assert "PI-FDI results" in proc.stdout
        g = json.loads(out.read_text())
    m = metrics_for(data, sc, params)
    print(f"graph: t_det {g['detection_time_s']} motor {g['isolated_motor']} severity {g['severity_fraction']} "
          f"({wall_graph:.1f} s wall); in-process: t_det {m['detection_time_s']} motor {m['isolated_motor']} "
          f"severity {m['severity_fraction']} ({wall_ip:.1f} s wall)")

    assert g["samples"] == g["samples_expected"] == int(round(CUT_S * 500)) + 1
    assert not g["messages_missing"]
    assert math.isfinite(m["detection_time_s"]) and g["detection_time_s"] is not None
    assert abs(g["detection_time_s"] - m["detection_time_s"]) <= 0.002 + 1e-9
    assert g["isolated_motor"] == m["isolated_motor"] == 1
    assert abs(g["severity_fraction"] - m["severity_fraction"]) * 100 <= 0.5
    # the rest of the table agrees too (same inputs, same core)
    assert g["p2_max_residual_n_m"] == pytest.approx(m["p2_max_residual_n_m"], abs=1e-3)
    assert g["baseline_false_alarm"] == m["baseline_false_alarm"]
    if preset:   # the scheduled threshold is in force in the graph: faster than the paper's 0.05 s here
        assert g["detection_time_s"] - 10.0 < 0.03


def _short_scenario(tmp_path):
    """Case 1 shortened: no gust, fault at FAULT_S, DUR_S long."""
    return gh.write_scenario(tmp_path / "short.yaml", name="short_fault", duration_s=DUR_S,
                             wind={"gusts": []}, fault={"t_start_s": FAULT_S},
                             phases={"P1": [0.0, FAULT_S], "P3": [FAULT_S, DUR_S]})


def _run_with_listener(tmp_path, *orch_args):
    """The orchestrator (waiting for one extra subscriber) with graph_helpers' listener as its
    own process on the same private domain, which both take from the shell's ROS_DOMAIN_ID
    as a ROS user's tools would (no --domain-id; the orchestrator waits for the listener, so a
run on another domain would time out): (orchestrator process, listener results)."""
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    listen_out = tmp_path / "listen.json"
    env = gh.graph_env(domain, tag)
    listener = subprocess.Popen([sys.executable, str(Path(gh.__file__)), "listen", str(listen_out), "90"],
                                cwd=gh.REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:       # (no head start for the listener: the orchestrator waits for it, --extra-subscribers)
        proc = subprocess.run([str(gh.BIN / "pifdi-orchestrator"), *orch_args, "--no-figures",
                               "--extra-subscribers", "1"],
                              cwd=gh.REPO, env=env, capture_output=True, text=True, timeout=150)
        assert proc.returncode == 0, _fail_msg(proc)
        Path(str(listen_out) + ".stop").write_text("")
        listener.wait(timeout=20)
    finally:
        if listener.poll() is None:
            listener.kill()
    return proc, json.loads(listen_out.read_text())


# ---------------------------------------------------------------- 2. topics, types, rates, diagnostics
def test_external_subscriber_sees_every_topic_and_the_fault(tmp_path):
    # a short variant: no gust, fault at 2.5 s, 4 s long; real-time pacing at a quarter of
    # real time, which the 2-core test machine sustains with this extra subscriber
    factor = 0.25
    proc, res = _run_with_listener(tmp_path, "--scenario", str(_short_scenario(tmp_path)), "--pacing", "realtime",
                                   "--realtime-factor", str(factor), "--max-loss", "0.03", "-q")
    n_samples = int(round(DUR_S * 500)) + 1
    rate = 500 * factor
    print(proc.stdout[-300:], res["status"][:3])
    print({t: (st["count"], round(st["count"] / max(st["last"] - st["first"], 1e-9), 1))
           for t, st in res["topics"].items() if st["count"]})
    for topic, typ, per_sample in gh.TOPICS:
        st = res["topics"][topic]
        assert st["count"] > 0, f"{topic} ({typ}) never received"
        span = st["last"] - st["first"]
        if topic == "/clock":   # best effort (as rclpy's time source subscribes): losses allowed
            assert st["count"] >= 0.5 * n_samples, f"{topic}: {st['count']} of {n_samples}"
        elif per_sample:
            assert st["count"] >= 0.97 * n_samples, f"{topic}: {st['count']} of {n_samples}"
            assert st["count"] / span == pytest.approx(rate, rel=0.25), f"{topic}: {st['count'] / span:.0f} Hz"
        else:   # /diagnostics: each node ~1 Hz of wall time, plus one per state change and the outputs
            # statuses of the writer matches at start-up (74 in 18.4 s seen once: 4.0 was too tight); a
            # flood would be the sample rate (125 Hz here)
            assert 0.5 <= st["count"] / max(span, 1.0) <= 6.0, f"{topic}: {st['count']} in {span:.1f} s"
    # fault_status: NO_DATA (arming) -> OK -> FAULT on motor 1 after the injection
    states = [(s[1], s[3]) for s in res["status"]]
    assert states[0][0] in (0, 1) and (1, 0) in states, states
    fault = [s for s in res["status"] if s[1] == 2]
    assert fault and fault[0][3] == 1 and FAULT_S <= fault[0][0] < FAULT_S + 0.5, res["status"]
    i_ok = states.index((1, 0))
    assert states.index((2, 1)) > i_ok
    # diagnostics: OK before, ERROR naming the motor after
    diags = [d for d in res["diagnostics"] if d[1] == "fault_isolator: fault isolation"]
    assert diags and all(d[2] for d in diags)
    levels = [d[0] for d in diags]
    assert 0 in levels and 2 in levels, levels
    first_err = levels.index(2)
    assert levels.index(0) < first_err
    err = diags[first_err]
    assert err[4]["motor"] == "1" and "motor 1" in err[3], err
    assert {"motor", "severity", "residual", "threshold"} <= set(err[4])


def test_deployment_inputs_only_no_truth_and_a_slower_clock(tmp_path):
    """--no-truth --clock-rate 100: the simulator publishes only what an autopilot gives the
    estimators, /clock at 100 Hz of simulated time; the FDI result still comes, every sample."""
    out = tmp_path / "run.json"
    proc, res = _run_with_listener(tmp_path, "--scenario", str(_short_scenario(tmp_path)), "--no-truth",
                                   "--clock-rate", "100", "--json", str(out))
    r = json.loads(out.read_text())
    n = int(round(DUR_S * 500)) + 1
    counts = {t: st["count"] for t, st in res["topics"].items()}
    print(proc.stdout[-400:], counts)
    assert "samples" in proc.stdout and "detection" in proc.stdout      # the summary, not the Case 1 table
    assert r["samples"] == r["samples_expected"] == n and not r["messages_missing"]
    assert r["isolated_motor"] == 1 and FAULT_S <= r["detection_time_s"] < FAULT_S + 0.5
    for t in ("/truth/wind", "/truth/wind_moment", "/truth/fault_moment", "/truth/fault", "/truth/odometry",
              "/attitude_setpoint"):
        assert counts[t] == 0, t
    for t in ("/imu", "/odom", "/cmd_wrench", "/motor_commands", "/wind_moment", "/disturbance", "/fault_status"):
        assert counts[t] >= n, (t, counts[t])        # (+ the isolator's "no data" statuses after the end)
    n_clock = int(DUR_S * 100) + 1                   # one per 10 ms of simulated time
    assert 0.5 * n_clock <= counts["/clock"] <= n_clock, counts["/clock"]   # best effort: losses allowed


# ---------------------------------------------------------------- runs that mostly wait, side by side
# The foreign reader's run waits out the soft match wait (5 s); the killed-node and Ctrl-C runs
# wait for their start, then 2 s. The module fixture `waiting_runs` runs those of the selected
# tests side by side (threads waiting on their processes; each run its own domain and tag).
WAITING = {}      # test name -> the function of its run (tmp_path -> what the test asserts on)


def _waiting(fn):
    WAITING[fn.__name__.lstrip("_")] = fn
    return fn


@pytest.fixture(scope="module")
def waiting_runs(request, tmp_path_factory):
    """``waiting_runs(test name)``: that test's run, from those started for the selected tests."""
    from concurrent.futures import ThreadPoolExecutor
    selected = {getattr(i, "originalname", i.name) for i in request.session.items
                if getattr(i, "module", None) is request.module}
    wanted = [name for name in WAITING if name in selected]
    ex = ThreadPoolExecutor(max(1, len(wanted)))
    futures = {name: ex.submit(WAITING[name], tmp_path_factory.mktemp(name[:40])) for name in wanted}
    yield lambda name: futures[name].result()
    ex.shutdown(wait=True)


@_waiting
def _test_a_foreign_reader_that_never_matches_delays_the_start_with_a_warning(tmp_path):
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    env = gh.graph_env(domain, tag)
    code = ("import rclpy, time\n"
            "from rclpy.qos import QoSProfile, DurabilityPolicy\n"
            "from sensor_msgs.msg import Imu\n"
            "rclpy.init(); n = rclpy.create_node('foreign_reader')\n"
            "n.create_subscription(Imu, '/pifdi/imu', lambda m: None, QoSProfile(depth=10, "
            "durability=DurabilityPolicy.TRANSIENT_LOCAL))\n"
            "t = time.monotonic()\n"
            "while time.monotonic() - t < 90: rclpy.spin_once(n, timeout_sec=0.1)\n")
    reader = subprocess.Popen([sys.executable, "-c", code], cwd=gh.REPO, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(2.0)
        out = tmp_path / "run.json"
        proc = subprocess.run(gh.orchestrator_cmd("--scenario", str(_short_scenario(tmp_path)), "--duration", "1",
                                                  "--no-figures", "--json", str(out), "--connect-timeout", "40",
                                                  domain=domain),
                              cwd=gh.REPO, env=env, capture_output=True, text=True, timeout=150)
    finally:
        reader.kill()
        reader.wait(timeout=10)
    return proc, out


def test_a_foreign_reader_that_never_matches_delays_the_start_with_a_warning(waiting_runs):
    """A subscriber outside the graph with an incompatible QoS (transient-local on the
    volatile /pifdi/imu: the default namespace) is seen but never matched: the run starts after a bounded wait, names it
    in a warning, and still records every sample."""
    proc, out = waiting_runs("test_a_foreign_reader_that_never_matches_delays_the_start_with_a_warning")
    assert proc.returncode == 0, _fail_msg(proc)
    assert ("not every subscriber is matched" in proc.stderr
            and "/pifdi/imu (simulator's writer matched 2 of 3" in proc.stderr), _fail_msg(proc)
    r = json.loads(out.read_text())
    assert r["samples"] == r["samples_expected"] == 501 and not r["messages_missing"]


# ---------------------------------------------------------------- 3. failures
def _start_orchestrator(tmp_path, domain, tag, *args):
    scen = gh.write_scenario(tmp_path / "long.yaml", name="long", duration_s=60.0)
    log = open(tmp_path / "orch.log", "w+")
    p = subprocess.Popen(gh.orchestrator_cmd("--scenario", str(scen), "--no-figures", *args, domain=domain),
                         cwd=gh.REPO, env=gh.graph_env(domain, tag), stdout=log, stderr=subprocess.STDOUT, text=True)
    t_end = time.monotonic() + 90
    while time.monotonic() < t_end:
        log.seek(0)
        text = log.read()
        if "started:" in text:
            break
        assert p.poll() is None, text
        time.sleep(0.2)
    else:
        p.kill()
        pytest.fail("the run did not start:\n" + text)
    time.sleep(2.0)      # mid-run
    return p, log


def _node_pid(tag, script):
    pids = [pid for pid in gh.tagged_pids(tag) if script in gh.cmdline(pid)]
    assert len(pids) == 1, (script, [(p, gh.cmdline(p)) for p in gh.tagged_pids(tag)])
    return pids[0]


def test_online_calibration_reports_its_convergence_on_diagnostics(tmp_path):
    """Robust preset with calibration.online and the truth plant's C_moment 20 % above the
    nominal one: the isolator's "wind-moment calibration" status (recorded in the bag) is
    WARN before it has learnt, then OK "converged" with the estimate 1.2 x nominal. With
    lag_calibration.online and the rotors 1.5 x slower than the model (30 ms against 20), its
    "rotor-lag calibration" status reports each motor's time constant moving from the model's
    towards the truth."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    from pifdi_sim.graph.bags import read_bag

    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    bag = tmp_path / "bag"
    proc = gh.run_orchestrator("--scenario", "case1", "--duration", "6", "--params",
                               str(gh.REPO / "config/presets/robust.yaml"), "--set", "calibration.online=true",
                               "--set", "truth.c_moment_scale=1.2", "--set", "lag_calibration.online=true",
                               "--set", "truth.rotor_time_constant_scale=[1.5]", "--no-figures",
                               "--record", str(bag), "-q",
                               domain=domain, tag=tag)
    assert proc.returncode == 0, _fail_msg(proc)
    cal, lag = [], []
    for _, _, _, data in read_bag(str(bag), ["/diagnostics"]):
        for st in deserialize_message(data, DiagnosticArray).status:
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)   # byte field
            entry = (level, st.message, {kv.key: kv.value for kv in st.values})
            if st.name == "fault_isolator: wind-moment calibration":
                cal.append(entry)
            elif st.name == "fault_isolator: rotor-lag calibration":
                lag.append(entry)
    assert len(cal) >= 3, proc.stderr[-3000:]
    assert cal[0][0] == 1 and cal[0][1].startswith(("not excited yet", "converging")), cal[0]   # WARN first
    level, msg, kv = cal[-1]
    assert level == 0 and msg.startswith("converged on x, y"), msg          # OK
    ratio = [float(x) for x in kv["c_over_nominal"].split()]
    assert ratio[0] == pytest.approx(1.2, abs=0.02) and ratio[1] == pytest.approx(1.2, abs=0.02)
    # no fault in 6 s: still learning at the end (a status may fall in a short freeze, when the
    # statistic crosses the freeze level, so the last few are looked at, not only the last one)
    assert int(kv["updates"]) >= 1000, kv
    assert any(e[2]["learning"] == "true" for e in cal[-3:]), [e[2]["learning"] for e in cal]
    print("learning:", "".join("1" if e[2]["learning"] == "true" else "0" for e in cal))
    assert len(lag) >= 3 and lag[0][0] == 1, lag[:1]                    # WARN: no data / learning first
    first = [float(x) for x in lag[1][2]["time_constant_ms"].split()]
    last = [float(x) for x in lag[-1][2]["time_constant_ms"].split()]
    assert len(last) == 6 and lag[-1][2]["model_ms"] == "20.0"
    assert all(22.0 < x <= 40.0 for x in last) and sum(last) > sum(first), (first, last)


def test_closing_the_loop_through_the_graph_holds_a_failure_position_hold_cannot(tmp_path):
    """Robust preset, motor 6 out at 4 s in Case 1's 10 m/s wind (no gust): the isolator
    reports a complete failure on fault_status, the simulator node drops the motor from its
    allocation and, with failure_strategy drift, the vehicle keeps its altitude within 1 m
    (measured through the graph: 0.23 m; holding the position, weathervane, 1.97 m: no
    thrust split balances this wind moment, test_reconfiguration)."""
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    sc = gh.write_scenario(tmp_path / "cf.yaml", name="complete_failure_m6", duration_s=8.0,
                           wind={"gusts": []}, fault={"mode": "complete_failure", "motor": 6, "t_start_s": 4.0},
                           phases={"P1": [0.0, 4.0], "P3": [4.0, 8.0]})
    out = tmp_path / "cf.json"
    proc = gh.run_orchestrator("--scenario", str(sc), "--params", str(gh.REPO / "config/presets/robust.yaml"),
                               "--set", "controller.reconfigure_on_failure=true",
                               "--set", "controller.failure_strategy=drift", "--no-figures", "--json", str(out),
                               domain=domain, tag=tag)
    assert proc.returncode == 0, _fail_msg(proc)
    g = json.loads(out.read_text())
    print(f"motor {g['isolated_motor']} at {g['detection_time_s']} s, "
          f"altitude loss {g['altitude_loss_after_fault_m']:.3f} m, "
          f"{g['max_position_error_m']:.1f} m from the hold point")
    assert g["isolated_motor"] == 6 and 4.0 <= g["detection_time_s"] < 4.05
    assert "allocation reconfigured without it" in proc.stdout + proc.stderr, _fail_msg(proc)
    assert g["altitude_loss_after_fault_m"] < 1.0, g["altitude_loss_after_fault_m"]
    assert g["samples"] == g["samples_expected"]


@_waiting
def _test_killed_node_is_named_and_nothing_is_left(tmp_path):
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    p, log = _start_orchestrator(tmp_path, domain, tag)
    try:
        import os
        os.kill(_node_pid(tag, "pifdi-dob"), signal.SIGKILL)
        rc = p.wait(timeout=40)
    finally:
        if p.poll() is None:
            p.kill()
    log.seek(0)
    left = gh.wait_gone(tag, 10.0)
    return rc, log.read(), left, [gh.cmdline(x) for x in left]


def test_killed_node_is_named_and_nothing_is_left(waiting_runs):
    rc, text, left, cmds = waiting_runs("test_killed_node_is_named_and_nothing_is_left")
    assert rc != 0, text
    assert "node 'dob'" in text and "SIGKILL" in text, text
    assert left == [], cmds


@_waiting
def _test_ctrl_c_stops_everything(tmp_path):
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    p, log = _start_orchestrator(tmp_path, domain, tag)
    rc = gh.interrupt(p)
    log.seek(0)
    return rc, log.read(), gh.wait_gone(tag, 10.0)


def test_ctrl_c_stops_everything(waiting_runs):
    rc, text, left = waiting_runs("test_ctrl_c_stops_everything")
    assert rc == 130, text
    assert left == []


def test_invalid_parameter_is_rejected_by_name(tmp_path):
    """Checked against the schema before any node starts (a node given it refuses it too:
    test_parameters)."""
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    dob:\n      tau_s: -1\n")
    t0 = time.monotonic()
    proc = gh.run_orchestrator("--params", str(bad), "--no-figures", domain=domain, tag=tag, timeout=90)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 2, _fail_msg(proc)
    assert "parameter 'dob.tau_s'" in text and "must be > 0" in text, text
    assert time.monotonic() - t0 < 60
    assert gh.wait_gone(tag, 10.0) == []
