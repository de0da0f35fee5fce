"""Bad input into the real estimator node processes (pifdi-wind-ekf, pifdi-dob,
pifdi-fault-isolator), from a test publisher process (test/bad_input_helpers.py):
NaN/inf in every input, duplicate and out-of-order stamps, a stamp jumping back (reset),
input rates far from fdi.rate_hz, a silent input. No crash, no false fault, the
diagnostics name the input. Each test on its own ROS_DOMAIN_ID, LOCALHOST discovery."""
from __future__ import annotations

import json
import math
import subprocess
import sys
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_helpers as gh  # noqa: E402

NODES = (("wind_ekf", "pifdi-wind-ekf"), ("dob", "pifdi-dob"), ("fault_isolator", "pifdi-fault-isolator"))


def _run(tmp_path, mode, extra=()):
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
        inj = subprocess.run([sys.executable, str(Path(__file__).parent / "bad_input_helpers.py"), "inject", mode,
                              str(out)], cwd=gh.REPO, env=env, capture_output=True, text=True, timeout=90)
        assert inj.returncode == 0, inj.stdout + inj.stderr
        alive = {n: p.poll() for n, p in procs.items()}
        assert all(v is None for v in alive.values()), alive    # no crash
        res = json.loads(out.read_text())
    finally:
        for p in procs.values():
            try:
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


def _last(diags, name, after=0.0):
    d = [x for x in diags if x[2] == name and x[0] >= after]
    assert d, (name, sorted({x[2] for x in diags}))
    return d[-1]


def test_nan_duplicates_out_of_order_and_reset(tmp_path):
    res, logs = _run(tmp_path, "faults")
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


def test_low_rate_warns_and_silent_input_goes_stale(tmp_path):
    res, logs = _run(tmp_path, "rate_silent")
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
