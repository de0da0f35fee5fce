"""Bad input into the real estimator node processes (pifdi-wind-ekf, pifdi-dob,
pifdi-fault-isolator), from a test publisher process (test/bad_input_helpers.py):
NaN/inf in every input, duplicate and out-of-order stamps, a stamp jumping back (reset),
input rates far from fdi.rate_hz, a silent input. No crash, no false fault, the
diagnostics name the input. Each test on its own ROS_DOMAIN_ID, LOCALHOST discovery.

Time, plausibility and the latched fault (issue 17): stray wall-clock stamps and a flood of
them, implausible values and foreign frame_ids, a paused DOB (a forward gap), a declared
fault through silence, a restart and ``~/reset``, and a real Case 1 bag with 2 s cut, in
process and through the graph. Each failed before: a reset per stray, a false or a missed
declaration, a forgotten fault, no start-up status; the figures of each are in
docs/ros_graph.md ("Bad input: the cases and their outcomes")."""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bad_input_helpers as bi  # noqa: E402
import graph_helpers as gh  # noqa: E402

NODES = (("wind_ekf", "pifdi-wind-ekf"), ("dob", "pifdi-dob"), ("fault_isolator", "pifdi-fault-isolator"))


def _run(tmp_path, mode, extra=(), pid_of=None):
    """The three nodes, then the injector process in ``mode`` (given the pid of node
    ``pid_of``): (its JSON: statuses, diagnostics, marks; {node: its log})."""
    import os
    import signal
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    env = gh.graph_env(domain, tag)
    procs, logs = {}, {}
    try:
        for name, script in NODES:
            logs[name] = open(tmp_path / f"{name}.log", "w+")
            procs[name] = subprocess.Popen([str(gh.BIN / script), "--ros-args", "-p", "stale_timeout_s:=1.0",
                                            "-p", "diagnostic_period_s:=0.5", *extra], cwd=gh.REPO, env=env,
                                           stdout=logs[name], stderr=subprocess.STDOUT, start_new_session=True)
        out = tmp_path / "inject.json"
        pid = [str(procs[pid_of].pid)] if pid_of else []
        inj = subprocess.run([sys.executable, str(Path(__file__).parent / "bad_input_helpers.py"), "inject", mode,
                              str(out), *pid], cwd=gh.REPO, env=env, capture_output=True, text=True, timeout=120)
        assert inj.returncode == 0, inj.stdout + inj.stderr
        alive = {n: p.poll() for n, p in procs.items()}
        assert all(v is None for v in alive.values()), alive    # no crash
        res = json.loads(out.read_text())
    finally:
        for p in procs.values():
            try:
                os.killpg(p.pid, signal.SIGCONT)      # (a paused node)
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        for p in procs.values():
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    assert gh.wait_gone(tag, 10.0) == []
    text = {n: (tmp_path / f"{n}.log").read_text() for n, _ in NODES}
    return res, text


#: the injector tests: their mode and _run options. The module fixture `injected` runs the
#: selected ones three at a time (each its own nodes and domain; an injector run is paced by its
#: wall clock and keeps less than half a core busy), the longest first.
MODES = {"test_a_declared_fault_stays_through_silence_and_a_restart_until_reset": ("latch", {}),
         "test_a_paused_dob_re_arms_the_estimators_with_a_warning_instead_of_declaring": ("pause", {"pid_of": "dob"}),
         "test_stray_wall_clock_stamps_neither_reset_the_estimators_nor_hide_the_fault": ("stray", {}),
         "test_implausible_values_and_foreign_frames_are_rejected_or_named_with_their_reason": ("implausible", {}),
         "test_low_rate_warns_and_silent_input_goes_stale": ("rate_silent", {}),
         "test_nan_duplicates_out_of_order_and_reset": ("faults", {})}


@pytest.fixture(scope="module")
def injected(request, tmp_path_factory):
    """``injected(mode)``: _run's (results, logs) of that mode, from the runs started for the
    selected tests of this module, three at a time."""
    from concurrent.futures import ThreadPoolExecutor
    selected = {getattr(i, "originalname", i.name) for i in request.session.items
                if getattr(i, "module", None) is request.module}
    ex = ThreadPoolExecutor(3)
    futures = {mode: ex.submit(_run, tmp_path_factory.mktemp(mode), mode, **kw)
               for test, (mode, kw) in MODES.items() if test in selected}
    yield lambda mode: futures[mode].result()
    ex.shutdown(wait=True)


def _last(diags, name, after=0.0):
    d = [x for x in diags if x[2] == name and x[0] >= after]
    assert d, (name, sorted({x[2] for x in diags}))
    return d[-1]


def test_nan_duplicates_out_of_order_and_reset(injected):
    res, logs = injected("faults")
    st, dg = res["status"], res["diagnostics"]
    assert st, "no fault_status at all"
    assert not any(s[2] for s in st), [s for s in st if s[2]][:3]           # no false fault
    assert all(s[4] is not None and math.isfinite(s[4]) for s in st if not s[5].startswith("no data"))
    # every NaN/inf input is rejected and counted, by the node that reads it
    # (the NaN is in the gyro, which only the DOB reads)
    for node, topic in (("dob", "/imu"), ("wind_ekf", "/odom"), ("wind_ekf", "/cmd_wrench"),
                        ("dob", "/cmd_wrench"), ("fault_isolator", "/motor_commands")):
        d = _last(dg, f"{node}: input {topic}")
        assert int(d[4]["rejected_nonfinite"]) >= 1, (node, topic, d)
    assert any(x[1] == 1 and "rejected" in x[3] for x in dg if x[2] == "dob: input /imu"), "no WARN"
    d = _last(dg, "wind_ekf: input /imu")
    assert int(d[4]["dropped_out_of_order"]) >= 2, d                       # duplicate + out of order
    assert "sample rejected" in logs["dob"] and "duplicate stamp" in logs["wind_ekf"]
    # the stamp jumping back reset every node, and the chain runs on after it
    for node in ("wind_ekf", "dob"):
        assert int(_last(dg, f"{node}: input /imu")[4]["resets"]) >= 1
    assert int(_last(dg, "fault_isolator: fault isolation")[4]["resets"]) >= 1
    assert "estimators reset" in logs["fault_isolator"]
    stamps = [s[0] for s in st]
    k = max(i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1] - 1.0)
    assert stamps[k] < 0.1 and len(stamps) - k > 250, (stamps[k], len(stamps) - k)


def test_low_rate_warns_and_silent_input_goes_stale(injected):
    res, logs = injected("rate_silent")
    st, dg = res["status"], res["diagnostics"]
    t_silent = res["marks"]["silent_wall"]
    assert not any(s[2] for s in st)
    rate_warn = [x for x in dg if x[0] < t_silent and x[2] == "wind_ekf: input /imu" and x[1] == 1]
    assert rate_warn and "rate" in rate_warn[-1][3], [x[1:4] for x in dg if x[2] == "wind_ekf: input /imu"][:6]
    assert abs(float(rate_warn[-1][4]["rate_hz"]) - 100.0) < 5.0
    # odom silent: that input goes STALE, the isolator says "no data", no fault
    stale = [x for x in dg if x[0] > t_silent and x[2] == "wind_ekf: input /odom" and x[1] == 3]
    assert stale, [x[1:4] for x in dg if x[2] == "wind_ekf: input /odom"][-4:]
    iso = [x for x in dg if x[0] > t_silent + 1.5 and x[2] == "fault_isolator: fault isolation"]
    assert iso and iso[-1][1] == 3 and iso[-1][4]["state"] == "NO_DATA", iso[-1:]
    nodata = [s for s in st if s[1] == 0 and s[5].startswith("no data")]
    assert nodata and "/wind_moment" in nodata[-1][5], st[-3:]
    # the other inputs keep flowing and are fine
    assert any(x[1] == 0 for x in dg if x[2] == "wind_ekf: input /imu" and x[0] > t_silent + 1.2)


def test_invalid_edge_parameter_is_refused_by_name(tmp_path):
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    p = subprocess.run([str(gh.BIN / "pifdi-dob"), "--ros-args", "-p", "input_frame:=xyz"], cwd=gh.REPO,
                       env=gh.graph_env(domain, tag), capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "parameter 'input_frame'" in p.stdout + p.stderr and "frd_ned" in p.stdout + p.stderr


# ------------------------------------------------------------------ issue 17: time, plausibility, latch
WALL, KIND = 7, 6          # indices in a status row (bad_input_helpers._status_row, + wall time)


def _first(statuses):
    """The first declared status row, None when none is."""
    return next((s for s in statuses if s[2]), None)


def _summary(case, res, inputs=()):
    """One line of a case's figures (docs/ros_graph.md's table): the first declaration, the
    resets of each node and the counts of ``inputs`` [(node, topic, (key, ...))]."""
    st, dg = res["status"], res["diagnostics"]
    got = _first(st)
    last = {x[2]: x[4] for x in dg}
    resets = {n: last.get(f"{n}: {'fault isolation' if n == 'fault_isolator' else 'input /imu'}", {}).get("resets")
              for n, _ in NODES}
    counts = {f"{n} {t}": {k: last.get(f"{n}: input {t}", {}).get(k, "-") for k in keys} for n, t, keys in inputs}
    print(f"[{case}] declared: {got[5] if got else 'none'}; resets {resets}; {counts}")


def _named(dg, name, level, text):
    """The statuses ``name`` at ``level`` whose message contains ``text``."""
    return [x for x in dg if x[2] == name and x[1] == level and text in x[3]]


def test_stray_wall_clock_stamps_neither_reset_the_estimators_nor_hide_the_fault(injected):
    """One Imu stamped with the wall clock and rejected for its NaN, one valid, then a flood
    through the fault at 2.0 s: a NaN wall-clock Imu after every sample for 2 s of stamps
    (1000) and 20 valid ones. Failed before: the rejected sample's stamp was kept and the next
    real sample "jumped back": both estimators reset once per stray, the fault never declared."""
    res, logs = injected("stray")
    _summary("stray", res, [("dob", "/imu", ("rejected_nonfinite", "stray_stamps")),
                            ("wind_ekf", "/imu", ("stray_stamps",))])
    st, dg = res["status"], res["diagnostics"]
    ref, got = _first(bi.in_process("stray")), _first(st)
    print(f"declared {got[:4] if got else None} (without the intruder {ref[:4]})")
    assert got is not None, "the fault was never declared"
    assert got[0] == pytest.approx(ref[0], abs=1e-6) and got[3] == ref[3], (got, ref)   # as without the intruder
    for node in ("wind_ekf", "dob"):
        assert _last(dg, f"{node}: input /imu")[4]["resets"] == "0"
    assert _last(dg, "fault_isolator: fault isolation")[4]["resets"] == "0"
    dob, wind = _last(dg, "dob: input /imu")[4], _last(dg, "wind_ekf: input /imu")[4]
    print({k: dob[k] for k in ("rejected_nonfinite", "stray_stamps")}, {"wind stray_stamps": wind["stray_stamps"]})
    assert int(dob["rejected_nonfinite"]) == 1001 and int(dob["stray_stamps"]) == 21
    assert int(wind["stray_stamps"]) == 1022      # the wind node does not read the gyro: its NaN is no reason
    assert _named(dg, "dob: input /imu", 1, "stray stamps dropped") and \
        _named(dg, "dob: input /imu", 1, "samples rejected or dropped (NaN or infinite value)")
    assert "stray stamps dropped" in logs["wind_ekf"] and "estimators reset" not in logs["dob"]


def test_implausible_values_and_foreign_frames_are_rejected_or_named_with_their_reason(injected):
    """A command torque of 1e308 N m (50 samples), a gyro of 1e4 rad/s (10), an all-zero
    attitude quaternion, a motor thrust of 1e6 N (10) and an Imu in frame 'base_link' (20) in
    fault-free flight, then the fault at 2.0 s. Failed before: the finite 1e308 passed, the
    DOB's state went infinite and the real fault was never declared."""
    res, logs = injected("implausible")
    _summary("implausible", res, [(n, t, ("rejected_implausible", "frame_mismatches", "last_rejection"))
                                  for n, t in (("dob", "/cmd_wrench"), ("dob", "/imu"), ("wind_ekf", "/imu"),
                                               ("fault_isolator", "/motor_commands"))])
    st, dg = res["status"], res["diagnostics"]
    ref, got = _first(bi.in_process("implausible")), _first(st)
    print(f"declared {got[:4] if got else None} (in-process {ref[:4]})")
    assert got is not None and got[0] == pytest.approx(ref[0], abs=1e-6) and got[3] == ref[3], (got, ref)
    assert all(math.isfinite(s[4]) for s in st if not s[5].startswith("no data"))
    want = {("dob", "/cmd_wrench"): (50, "torque 1e+308 N m beyond input_limits.torque_n_m (1000 N m)"),
            ("wind_ekf", "/cmd_wrench"): (50, "torque 1e+308 N m beyond input_limits.torque_n_m (1000 N m)"),
            ("dob", "/imu"): (10, "gyro rate 1e+04 rad/s beyond input_limits.angular_rate_rad_s (100 rad/s)"),
            ("wind_ekf", "/imu"): (1, "attitude quaternion of norm 0, off 1 by more than"),
            ("fault_isolator", "/motor_commands"): (10, "motor thrust 1e+06 N beyond input_limits.motor_thrust_n")}
    for (node, topic), (n, reason) in want.items():
        kv = _last(dg, f"{node}: input {topic}")[4]
        assert int(kv["rejected_implausible"]) == n and reason in kv["last_rejection"], (node, topic, kv)
        assert _named(dg, f"{node}: input {topic}", 1, reason), (node, topic)
    for node in ("wind_ekf", "dob"):          # frame_check warn (default): counted, named, the samples used
        assert int(_last(dg, f"{node}: input /imu")[4]["frame_mismatches"]) == 20
        assert _named(dg, f"{node}: input /imu", 1, "frame_id 'base_link' is not in body_frame_ids (base_link_frd)")
    assert "beyond input_limits.torque_n_m" in logs["dob"]


def test_a_paused_dob_re_arms_the_estimators_with_a_warning_instead_of_declaring(injected):
    """The DOB process stopped (SIGSTOP) for 500 samples of a rolling hover (1 s of stamps,
    2.5 s of wall time), then continued: its inputs and the isolator's disturbance jump
    forward. Failed before: the DOB took the gap as one time step (a false declaration after
    it in process, "complete failure on motor 3" in the issue), and nothing said why."""
    res, logs = injected("pause")
    _summary("pause", res, [("dob", "/imu", ("last_reset",)), ("fault_isolator", "/disturbance", ("last_reset",))])
    st, dg = res["status"], res["diagnostics"]
    ref, got = _first(bi.in_process("pause")), _first(st)
    print(f"declared {got[:4] if got else None} (without the pause {ref[:4]})")
    assert got is not None and got[0] >= 3.5 and got[3] == ref[3], got          # after the fault, none before
    # the isolator's /disturbance always jumps; the DOB's own inputs jump when its reader queue
    # dropped part of the backlog, and not when DDS delivered all of it after SIGCONT (its burst
    # of outputs then overflows the isolator's queue instead): either way the gap is named
    assert "stamps of '/disturbance' jumped forward by" in logs["fault_isolator"], logs["fault_isolator"][-2000:]
    assert _named(dg, "fault_isolator: input /disturbance", 1, "estimators re-armed")
    dob_jumped = any(f"stamps of '{t}' jumped forward by" in logs["dob"] for t in ("/imu", "/cmd_wrench"))
    print(f"the DOB's own inputs jumped: {dob_jumped}")
    if dob_jumped:
        assert any(_named(dg, f"dob: input {t}", 1, "estimators re-armed") for t in ("/imu", "/cmd_wrench"))
    assert int(_last(dg, "fault_isolator: fault isolation")[4]["resets"]) >= 1
    silent = [s for s in st if s[5].startswith("no data: /disturbance silent")]
    assert silent and not any(s[2] for s in silent)                            # said while it was silent


def test_a_declared_fault_stays_through_silence_and_a_restart_until_reset(injected):
    """NO_DATA from start-up; a fault declared; all inputs silent (the status keeps state
    NO_DATA with detected, motor and kind); the stream restarted from stamp 0 without the
    fault (the estimators re-armed, the fault latched); ~/reset clears it. Failed before:
    no status before the first input, and "no data" with detected false, motor 0."""
    res, logs = injected("latch")
    st, dg, mk = res["status"], res["diagnostics"], res["marks"]
    _summary("latch", res)
    for a, b in (("start_wall", "stream_wall"), ("silent_wall", "restart_wall"), ("restart_wall", "reset_wall"),
                 ("after_reset_wall", "end_wall")):
        seen = [s for s in st if mk[a] + 0.5 < s[WALL] < mk.get(b, math.inf)]
        print(f"[latch] {a}: {len(seen)} statuses; last: state {seen[-1][1]}, detected {seen[-1][2]}, motor "
              f"{seen[-1][3]}, '{seen[-1][5]}'" if seen else f"[latch] {a}: no status")
    print(f"[latch] ~/reset: {mk.get('reset_response')}")

    def between(a, b, margin=0.0):
        return [s for s in st if mk[a] + margin < s[WALL] < mk[b]]
    early = between("start_wall", "stream_wall")
    assert early and all(s[1] == 0 and not s[2] and s[5].startswith("no data: no input yet") for s in early)
    got = _first(between("stream_wall", "silent_wall"))
    assert got is not None and got[0] >= 2.0, got
    motor, kind = got[3], got[KIND]
    silent = between("silent_wall", "restart_wall", 1.2)
    assert silent and all(s[1] == 0 and s[2] and (s[3], s[KIND]) == (motor, kind) and "; fault kept: " in s[5]
                          for s in silent), silent[:2]
    iso = [x for x in dg if x[2] == "fault_isolator: fault isolation" and mk["silent_wall"] + 1.2 < x[0]
           < mk["restart_wall"]]
    assert iso and iso[-1][1] == 2 and iso[-1][4]["motor"] == str(motor) and iso[-1][4]["state"] == "NO_DATA"
    restarted = [s for s in between("restart_wall", "reset_wall", 0.3) if s[0] < 1.5]
    assert restarted and all(s[1] == 2 and s[2] and s[3] == motor and "latched until ~/reset" in s[5]
                             for s in restarted), restarted[:2]
    ok, text = mk["reset_response"]
    assert ok and text.startswith("fault cleared (") and f"motor {motor}" in text
    after = [s for s in st if s[WALL] > mk["after_reset_wall"] + 0.3 and not s[5].startswith("no data")]
    assert after and not any(s[2] for s in after) and after[-1][1] == 1        # re-armed, no fault
    assert "fault cleared" in logs["fault_isolator"]


# ------------------------------------------------------------------ a real bag with 2 s cut
@pytest.fixture(scope="module")
def case1_bag(case1_recorded):
    """The session's Case 1 bag recorded through the graph (conftest.case1_recorded)."""
    return case1_recorded[0]


def _cut(src, dst, t0_s, t1_s):
    from pifdi_sim.graph.bags import bag_run_info, read_bag, write_bag
    shutil.rmtree(dst, ignore_errors=True)
    write_bag(dst, [r for r in read_bag(src) if not t0_s * 1e9 <= r[2] < t1_s * 1e9], run_info=bag_run_info(src))
    return dst


def _start_replay(tmp_path, bag, name, *args):
    """pifdi-replay of ``bag`` started (its output into files): finish it with :func:`_replayed`."""
    js, domain = tmp_path / f"{name}.json", gh.new_domain_id()
    cmd = [str(gh.BIN / "pifdi-replay"), str(bag), "--json", str(js), "--node-output", "warn",
           "--domain-id", str(domain), *args]
    return gh.start(cmd, domain=domain, out_dir=tmp_path, name=name), js


def _replayed(started):
    """(its --json results, its stdout + stderr) of a replay :func:`_start_replay` started."""
    proc, js = gh.finish(started[0], timeout=300), started[1]
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads(js.read_text()), proc.stdout + proc.stderr


def _replay(tmp_path, bag, name, *args):
    return _replayed(_start_replay(tmp_path, bag, name, *args))


def test_a_bag_with_2_s_cut_re_arms_in_process_and_through_the_graph(case1_bag, tmp_path):
    """Case 1 recorded through the graph with [6, 8) s cut from every topic. Failed before:
    "thrust fault on motor 3: 70.7 % (1.26 N) lost, declared at 8.008 s", in process and
    through the graph. Now the estimators re-arm at the gap, say so, and the real fault (10 s)
    is declared as in the whole bag; the graph gives what the in-process replay gives."""
    cut = _cut(case1_bag, tmp_path / "cut", 6.0, 8.0)
    through_graph = _start_replay(tmp_path, cut, "graph")      # (its lockstep processes take turns:)
    whole, _ = _replay(tmp_path, case1_bag, "whole", "--in-process")     # the in-process replays meanwhile
    ip, ip_out = _replay(tmp_path, cut, "in_process", "--in-process")
    graph, graph_out = _replayed(through_graph)
    print(f"[cut] whole / cut in process / cut graph: "
          f"{[(r['detection_time_s'], r['isolated_motor'], r['severity_fraction']) for r in (whole, ip, graph)]}; "
          f"graph lost: {graph.get('lost')}; {[x for x in graph_out.splitlines() if 'jumped' in x][:2]}")
    assert whole["detection_time_s"] == pytest.approx(10.05, abs=0.01) and whole["isolated_motor"] == 1
    for r in (ip, graph):
        assert r["detection_time_s"] == pytest.approx(whole["detection_time_s"], abs=1e-9)
        assert r["isolated_motor"] == 1
    assert graph["severity_fraction"] == pytest.approx(ip["severity_fraction"], abs=1e-9)
    for out in (ip_out, graph_out):
        assert "jumped forward by 2.002 s (5.998 -> 8.000 s" in out and "estimators reset and re-armed" in out
