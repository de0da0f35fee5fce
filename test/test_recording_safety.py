"""A --record bag that survives (issue 17, "Recording that survives"): a real
``pifdi-orchestrator --record`` (Case 1, lockstep) killed with SIGKILL mid-run keeps what it
recorded up to the last second, and replays (in process and through the graph) with a warning
naming what was recovered; SIGTERM closes the bag (summary, metadata.yaml); a --record path that
exists or cannot be written is one error line and exit 2 before any node starts. A listener
process (test/graph_helpers.py listen) counts what the simulator published, for the loss.
Before these changes the bag was written only at the end: SIGKILL and SIGTERM left no file at
all, and an unwritable path ran the whole graph, then ended in a traceback."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_helpers as gh  # noqa: E402

pytestmark = pytest.mark.full
RATE_HZ = 500.0
KILL_AT_BYTES = 4_000_000      # stop the run once the bag file holds this much (about 2 s simulated),
MID_CHUNK_S = 0.7              # and this much wall time later (chunks are flushed every 1 s of wall time here)


def _stop_when_recorded(tmp, sig, listen: bool):
    """Record Case 1 into tmp/bag, send ``sig`` to the orchestrator once its MCAP holds
    KILL_AT_BYTES; (bag, exit code, orchestrator output, the listener's counts or None)."""
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    env, bag, out = gh.graph_env(domain, tag), tmp / "bag", tmp / "listen.json"
    listener = None
    args = ["--duration", "30", "--no-figures", "--record", str(bag)]
    if listen:
        listener = subprocess.Popen([sys.executable, str(gh.REPO / "test" / "graph_helpers.py"), "listen", str(out),
                                     "300"], cwd=gh.REPO, env=env)
        args += ["--extra-subscribers", "1"]
    log = open(tmp / "orchestrator.log", "w+")
    p = subprocess.Popen(gh.orchestrator_cmd(*args, domain=domain), cwd=gh.REPO, env=env, stdout=log,
                         stderr=subprocess.STDOUT, text=True)
    try:
        t_end = time.monotonic() + 150
        mcap = bag / "bag.mcap"
        while p.poll() is None and time.monotonic() < t_end and (
                not mcap.exists() or mcap.stat().st_size < KILL_AT_BYTES):
            time.sleep(0.1)
        time.sleep(MID_CHUNK_S)         # the file grows by whole chunks: stop between two, not just after one
        assert p.poll() is None, "the run ended before the bag grew"
        p.send_signal(sig)
        rc = p.wait(timeout=60)
        own = {listener.pid} if listener else set()
        t_end = time.monotonic() + 15
        while set(gh.tagged_pids(tag)) - own and time.monotonic() < t_end:
            time.sleep(0.2)
        left = set(gh.tagged_pids(tag)) - own
        counts = None
        if listener:
            Path(str(out) + ".stop").write_text("")
            listener.wait(timeout=30)
            counts = {t: v["count"] for t, v in json.loads(out.read_text())["topics"].items()}
    finally:
        for q in [p] + ([listener] if listener else []):
            if q.poll() is None:
                q.kill()
    log.seek(0)
    assert not left, f"node processes left: {[gh.cmdline(x) for x in left]}"
    return bag, rc, log.read(), counts


@pytest.fixture(scope="module")
def stopped(tmp_path_factory):
    """The three recordings stopped by a signal: SIGKILL with the listener first, alone, then
    SIGTERM and SIGINT side by side (each on its own domain; threads that wait on their
    processes): {signal: run}. The SIGKILL run is alone because its loss is measured against
    the listener: with three graphs on two cores the recorder fell behind the listener by
    more than half a second (seen twice), which is load, not what the kill loses."""
    from concurrent.futures import ThreadPoolExecutor
    out = {signal.SIGKILL: _stop_when_recorded(tmp_path_factory.mktemp("killed"), signal.SIGKILL, True)}
    with ThreadPoolExecutor(2) as ex:
        futures = {sig: ex.submit(_stop_when_recorded, tmp_path_factory.mktemp("terminated"), sig, False)
                   for sig in (signal.SIGTERM, signal.SIGINT)}
    out.update({sig: f.result() for sig, f in futures.items()})
    return out


@pytest.fixture(scope="module")
def killed(stopped):
    return stopped[signal.SIGKILL]


@pytest.fixture(params=[signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT (Ctrl-C)"])
def terminated(stopped, request):
    return stopped[request.param]


def _counts(bag):
    from collections import Counter
    from pifdi_sim.graph.bags import read_bag
    return Counter(r[0] for r in read_bag(bag))


def test_sigkill_loses_at_most_the_last_second(killed):
    from pifdi_sim.graph.bags import bag_run_info, read_bag
    bag, rc, text, heard = killed
    n = _counts(bag)
    lost_s = (heard["/imu"] - n["/imu"]) / RATE_HZ
    print(f"SIGKILL: exit {rc}; the listener heard {heard['/imu']} /imu, the bag holds {n['/imu']} "
          f"(lost {lost_s:.3f} s simulated), {sum(n.values())} messages on {len(n)} topics")
    assert rc == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()              # killed: no summary, no metadata.yaml
    # the listener is a reference that can only undercount: a reader process that lags behind
    # the recorder loses what was still in flight to it when the SIGKILL took its writers down
    # (seen once: the bag 30 samples ahead of it with 8 samples in flight, three graphs side by
    # side), so the bag may hold up to a quarter second more than it heard
    assert n["/imu"] >= RATE_HZ and -0.25 <= lost_s <= 1.0
    stamps = [r[2] for r in read_bag(bag, ["/imu"])]
    assert stamps == [round(k * 1e9 / RATE_HZ) for k in range(len(stamps))]     # nothing missing before
    info = bag_run_info(bag)
    assert info["scenario"] == "case1" and info["params"]["fdi.rate_hz"] == RATE_HZ


def test_a_killed_recording_replays_in_process_and_through_the_graph_with_a_warning(killed, tmp_path):
    bag, _, _, _ = killed
    n = _counts(bag)
    res, procs = {}, {}
    for mode in ("graph", "in-process"):          # side by side (the graph's lockstep processes take turns)
        domain = gh.new_domain_id()
        out, err = open(tmp_path / f"{mode}.out", "w+"), open(tmp_path / f"{mode}.err", "w+")
        cmd = [str(gh.BIN / "pifdi-replay"), str(bag), "--json", str(tmp_path / f"{mode}.json"),
               "--domain-id", str(domain)] + (["--in-process"] if mode == "in-process" else [])
        procs[mode] = (subprocess.Popen(cmd, cwd=gh.REPO, env=gh.graph_env(domain), stdout=out, stderr=err,
                                        text=True), out, err)
    try:
        for q, _, _ in procs.values():
            q.wait(timeout=240)
    finally:
        for q, _, _ in procs.values():
            if q.poll() is None:
                q.kill()
    for mode in ("in-process", "graph"):
        q, out, err = procs[mode]
        stdout, stderr = out.seek(0) or out.read(), err.seek(0) or err.read()
        out.close()
        err.close()
        assert q.returncode == 0, stdout[-2000:] + stderr[-3000:]
        warn = [x for x in stderr.splitlines() if "truncated MCAP" in x]
        print(f"{mode}: {warn[0] if warn else 'no warning'}")
        assert len(warn) == 1 and f"recovered {sum(n.values())} messages" in warn[0], stderr[-3000:]
        res[mode] = json.loads((tmp_path / f"{mode}.json").read_text())
    g, ip = res["graph"], res["in-process"]
    print(f"samples: in-process {ip['samples']}, graph {g['samples']} of {n['/imu']} /imu")
    assert n["/imu"] - 1 <= g["samples"] == ip["samples"]     # the last sample may have lost its odometry
    assert (g["declaration_time_s"], g["declared_motor"]) == (ip["declaration_time_s"], ip["declared_motor"])


def test_sigterm_or_ctrl_c_closes_the_bag(terminated):
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader
    from pifdi_sim.graph.bags import bag_source, message_time_ns, read_bag, ros_class
    bag, rc, text, _ = terminated
    line = [x for x in text.splitlines() if x.startswith("bag: ")]
    print(f"stopped by a signal: exit {rc}; {line}")
    assert rc == 130 and len(line) == 1
    assert bag_source(bag)[0] == "rosbag2"                      # metadata.yaml and a complete MCAP
    with AnyReader([bag]) as r:
        total = r.message_count
        assert {c.topic for c in r.connections} >= {"/imu", "/fault_status", "/truth/fault"}
    assert line[0] == f"bag: {bag} (mcap, {total} messages)" and total == sum(_counts(bag).values())
    # the stamps the writer thread read from the CDR bytes are the messages' own
    assert all(t == message_time_ns(topic, deserialize_message(data, ros_class(mt)))
               for topic, mt, t, data in read_bag(bag))


@pytest.mark.parametrize("case, says", [
    ("exists already", "exists already (a bag is written into a new directory)"),
    ("under a regular file", "is not a directory"),
])
def test_a_bad_record_path_is_one_error_line_before_any_node_starts(tmp_path, case, says):
    (tmp_path / "file").write_text("")
    (tmp_path / "bag").mkdir()
    path = tmp_path / ("bag" if case == "exists already" else "file/sub/bag")
    domain = gh.new_domain_id()
    p = subprocess.run(gh.orchestrator_cmd("--duration", "0.2", "--no-figures", "--record", str(path), domain=domain),
                       cwd=gh.REPO, env=gh.graph_env(domain), capture_output=True, text=True, timeout=240)
    lines = p.stderr.strip().splitlines()
    print(f"{case}: exit {p.returncode}: {lines}")
    assert p.returncode == 2 and len(lines) == 1        # no "scenario ..., ROS_DOMAIN_ID" line: nothing started
    assert lines[0].startswith("[ERROR]") and says in lines[0]
