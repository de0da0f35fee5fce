"""The reconfiguration path and a clash of two graphs (issue 17), with real node processes.

One graph run (module fixture): lockstep, a complete failure of motor 2 at 2.5 s with
``controller.reconfigure_on_failure``; an intruder process (``python
test/test_reconfiguration_guard.py intrude OUT.json``) publishes fake ``fault_status``
("motor 3 complete failure") with the simulation's own stamps from 0.5 to 1.5 s, and one
stamped 100 s ahead, then leaves; meanwhile a second orchestrator is started on the same
domain. Before: motor 3 dropped from the allocation, the future stamp released lockstep,
and the second graph said only "the simulator refused to start: already started"."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_helpers as gh  # noqa: E402

FAULT_S, DUR_S = 2.5, 4.0
INTRUDE_S = (0.5, 1.5)           # simulated time span of the fake statuses [s]


def short_failure_scenario(path: Path, motor: int = 2) -> Path:
    """Case 1 without the gust, a complete failure of ``motor`` at FAULT_S, DUR_S long."""
    return gh.write_scenario(path, name="cf_short", duration_s=DUR_S, gusts=[],
                             fault={"mode": "complete_failure", "motor": motor, "t_start_s": FAULT_S},
                             phases={"P1": [0.0, FAULT_S], "P2": [FAULT_S, DUR_S]})


def wait_for_line(path: Path, text: str, timeout_s: float, proc: subprocess.Popen) -> None:
    t_end = time.monotonic() + timeout_s
    while text not in path.read_text():
        assert proc.poll() is None and time.monotonic() < t_end, path.read_text()[-3000:]
        time.sleep(0.1)


@pytest.fixture(scope="module")
def guarded_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("guard")
    domain, tag = gh.new_domain_id(), uuid.uuid4().hex
    env = gh.graph_env(domain, tag)
    err = tmp / "orchestrator.err"
    t0 = time.monotonic()
    with open(err, "w") as ferr:
        orch = subprocess.Popen(gh.orchestrator_cmd(
            "--scenario", str(short_failure_scenario(tmp / "cf.yaml")), "--pacing", "lockstep", "--no-figures",
            "--params", "config/presets/robust.yaml", "--set", "controller.reconfigure_on_failure=true",
            "--json", str(tmp / "run.json"), "-q", domain=domain), cwd=gh.REPO, env=env, stdout=subprocess.PIPE,
            stderr=ferr, text=True)
        try:
            intr = subprocess.Popen([sys.executable, __file__, "intrude", str(tmp / "intruder.json")], cwd=gh.REPO,
                                    env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            wait_for_line(err, "refusing to drop motor 3", 120.0, orch)
            second = gh.run_orchestrator("--scenario", "case1", "--no-figures", "-q", domain=domain,
                                         tag=uuid.uuid4().hex, timeout=60)
            out, _ = orch.communicate(timeout=240)
            intr_out, _ = intr.communicate(timeout=30)
        finally:
            for p in (orch, intr):
                if p.poll() is None:
                    p.kill()
    wall = time.monotonic() - t0
    assert gh.wait_gone(tag, 10.0) == []
    print(f"guarded run: {wall:.1f} s wall")
    return dict(rc=orch.returncode, stdout=out, stderr=err.read_text(), second=second, domain=domain,
                intruder=json.loads((tmp / "intruder.json").read_text()), intruder_out=intr_out,
                json_written=(tmp / "run.json").exists())


def test_a_fake_status_from_another_node_drops_no_motor(guarded_run):
    r = guarded_run
    err = r["stderr"]
    assert r["intruder"]["sent"] > 10, r["intruder_out"]
    refusals = re.findall(r"refusing to drop motor (\d)", err)
    assert refusals and set(refusals) == {"3"}, err[-4000:]
    assert "/pifdi/status_intruder" in err              # the writer is named
    assert "allocation reconfigured without it" not in err.split("refusing to drop motor 3")[0]
    assert not re.search(r"complete failure of motor 3 reported", err), err[-4000:]
    print(re.findall(r"refusing to drop motor 3.*", err)[:1])


def test_a_status_stamped_in_the_future_is_dropped_and_lockstep_holds(guarded_run):
    r = guarded_run
    err = r["stderr"]
    assert re.search(r"fault_status stamped 9\d\.\d{3} s after the newest sample published", err), err[-4000:]
    m = re.search(r"fault_status guard: (\d+) stamped in the future, (\d+) stale, (\d+) reconfigurations refused", err)
    assert m and int(m.group(1)) == 1 and int(m.group(2)) == 0 and int(m.group(3)) >= 10, err[-3000:]
    print(m.group(0))
    assert "fault_status lost" not in err       # the simulator took a status for every sample: lockstep held


def test_the_orchestrator_names_the_intruder_and_gives_no_results(guarded_run):
    r = guarded_run
    err = r["stderr"]
    assert r["rc"] == 1, err[-3000:]
    assert re.search(r"/pifdi/fault_status had writers other than /pifdi/fault_isolator during the run "
                     r"\(/pifdi/status_intruder\)", err), err[-3000:]
    assert "Traceback" not in err and "PI-FDI results" not in r["stdout"] and not r["json_written"]


def test_the_real_failure_is_acted_on_once_the_intruder_is_gone(guarded_run):
    err = guarded_run["stderr"]
    m = re.search(r"complete failure of motor 2 reported \(status stamped ([\d.]+) s\): allocation reconfigured "
                  r"without it at sample t = ([\d.]+) s", err)
    assert m, err[-4000:]
    t_status, t_sample = float(m.group(1)), float(m.group(2))
    print(f"motor 2 dropped at t = {t_sample:.3f} s, status stamped {t_status:.3f} s")
    assert FAULT_S < t_status <= t_sample <= t_status + 0.05


def test_a_second_graph_on_the_domain_is_named_as_such(guarded_run):
    p = guarded_run["second"]
    print(p.stderr[-400:])
    assert p.returncode == 2, p.stderr[-3000:]
    d = guarded_run["domain"]
    m = re.search(rf"another pifdi graph is running on ROS_DOMAIN_ID {d} \(nodes ([^)]*)\): use --domain-id or "
                  r"ROS_DOMAIN_ID", p.stderr)
    # the nodes seen: those of the first graph still up when the second looked (the first may be
    # ending its short run then, so not necessarily all five)
    named = set(m.group(1).split(", ")) if m else set()
    assert named and named <= {"/pifdi/simulator", "/pifdi/fault_isolator", "/pifdi/dob", "/pifdi/wind_ekf",
                               "/pifdi/pifdi_orchestrator"}, p.stderr[-3000:]
    assert "Traceback" not in p.stderr


# ---------------------------------------------------------------- the intruder process
def intrude(out_path: str) -> None:
    """Fake "motor 3 complete failure" statuses with the stamp of each /clock in INTRUDE_S
    (every 10th), one stamped 100 s ahead; then leave, write {"sent": n} to ``out_path``."""
    import rclpy
    from pifdi_msgs.msg import FaultStatus
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from pifdi_estimators.ros.qos import data_qos

    rclpy.init()
    node = Node("status_intruder", namespace="/pifdi")      # in the graph's (default) namespace
    pub = node.create_publisher(FaultStatus, "fault_status", data_qos())
    state = {"sent": 0, "ticks": 0, "future": False, "done": False}

    def fake(stamp) -> FaultStatus:
        return FaultStatus(header=type(FaultStatus().header)(stamp=stamp, frame_id="base_link_frd"),
                           state=FaultStatus.STATE_FAULT, detected=True, faulty_motor=3,
                           fault_kind=FaultStatus.KIND_COMPLETE_FAILURE, severity_fraction=1.0,
                           message="complete failure on motor 3 (fake)")

    def on_clock(msg):
        t = msg.clock.sec + msg.clock.nanosec * 1e-9
        state["ticks"] += 1
        if t > INTRUDE_S[1]:
            state["done"] = True
        elif t >= INTRUDE_S[0] and state["ticks"] % 10 == 0:
            pub.publish(fake(msg.clock))
            state["sent"] += 1
            if not state["future"]:
                future = type(msg.clock)(sec=msg.clock.sec + 100, nanosec=msg.clock.nanosec)
                pub.publish(fake(future))
                state["future"] = True

    node.create_subscription(Clock, "/clock", on_clock, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    t_end = time.monotonic() + 180
    while not state["done"] and time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()
    Path(out_path).write_text(json.dumps({"sent": state["sent"], "ticks": state["ticks"]}))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "intrude":
        intrude(sys.argv[2])
    else:
        sys.exit("usage: test_reconfiguration_guard.py intrude OUT.json")
