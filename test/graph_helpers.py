"""Helpers for the node-graph tests (test/test_graph*.py): private DDS domains, the
orchestrator as a subprocess, processes left behind (/proc), temporary scenarios, and a
listener that runs as its own process (``python test/graph_helpers.py listen ...``)."""
from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
_counter = itertools.count()

# every topic the graph publishes: (bag name, type, per IMU sample?); the graph's names are
# under the orchestrator's --namespace (default /pifdi: /pifdi/imu), except /clock, /diagnostics
TOPICS = (
    ("/clock", "rosgraph_msgs/msg/Clock", True),
    ("/imu", "sensor_msgs/msg/Imu", True),
    ("/odom", "nav_msgs/msg/Odometry", True),
    ("/cmd_wrench", "geometry_msgs/msg/WrenchStamped", True),
    ("/motor_commands", "pifdi_msgs/msg/MotorCommands", True),
    ("/truth/wind", "geometry_msgs/msg/Vector3Stamped", True),
    ("/truth/wind_moment", "geometry_msgs/msg/WrenchStamped", True),
    ("/truth/fault_moment", "geometry_msgs/msg/WrenchStamped", True),
    ("/truth/fault", "pifdi_msgs/msg/FaultTruth", True),
    ("/truth/odometry", "nav_msgs/msg/Odometry", True),
    ("/attitude_setpoint", "geometry_msgs/msg/QuaternionStamped", True),
    ("/wind_velocity", "geometry_msgs/msg/Vector3Stamped", True),
    ("/wind_moment", "geometry_msgs/msg/WrenchStamped", True),
    ("/disturbance", "geometry_msgs/msg/WrenchStamped", True),
    ("/fault_residual", "geometry_msgs/msg/WrenchStamped", True),
    ("/fault_status", "pifdi_msgs/msg/FaultStatus", True),
    ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", False),
)


def new_domain_id() -> int:
    """A domain id for one test: 1..100, spread by pid and a counter."""
    return 1 + (os.getpid() * 13 + next(_counter) * 37) % 100


def graph_env(domain: int, tag: str | None = None) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1",
               PIFDI_TEST_TAG=tag or uuid.uuid4().hex)
    from pifdi_sim.graph.dds import discovery_profile
    discovery_profile(env, this_process=False)      # the orchestrator's own DDS profile, for nodes started here too
    return env


def orchestrator_cmd(*args: str, domain: int) -> list[str]:
    return [str(BIN / "pifdi-orchestrator"), "--domain-id", str(domain), *args]


def run_orchestrator(*args: str, domain: int, tag: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    return subprocess.run(orchestrator_cmd(*args, domain=domain), cwd=REPO, env=graph_env(domain, tag),
                          capture_output=True, text=True, timeout=timeout)


def start(cmd: list[str], *, domain: int, out_dir: Path, name: str):
    """``cmd`` started in the background on its own domain, its output into ``out_dir/name.out``
    and ``.err``: finish it with :func:`finish`."""
    files = open(out_dir / f"{name}.out", "w+"), open(out_dir / f"{name}.err", "w+")
    p = subprocess.Popen(cmd, cwd=REPO, env=graph_env(domain, uuid.uuid4().hex), stdout=files[0],
                         stderr=files[1], text=True)
    return p, cmd, files


def finish(started, timeout: float = 240.0) -> subprocess.CompletedProcess:
    """Wait for a process :func:`start` started (killed after ``timeout`` s): its CompletedProcess,
    as ``subprocess.run`` gives it."""
    p, cmd, files = started
    try:
        p.wait(timeout=timeout)
    finally:
        if p.poll() is None:
            p.kill()
    out, err = [f.seek(0) or f.read() for f in files]
    for f in files:
        f.close()
    return subprocess.CompletedProcess(cmd, p.returncode, out, err)


def tagged_pids(tag: str) -> list[int]:
    """Live processes (not zombies) whose environment carries PIFDI_TEST_TAG=tag."""
    want = f"PIFDI_TEST_TAG={tag}".encode()
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            env = (d / "environ").read_bytes()
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if want in env.split(b"\0") and state != "Z":
            out.append(int(d.name))
    return out


def cmdline(pid: int) -> str:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def wait_gone(tag: str, timeout: float = 10.0) -> list[int]:
    t_end = time.monotonic() + timeout
    while True:
        left = tagged_pids(tag)
        if not left or time.monotonic() > t_end:
            return left
        time.sleep(0.2)


def write_scenario(path: Path, **changes) -> Path:
    """config/scenarios/case1.yaml with top-level keys replaced (dicts merged one level)."""
    import yaml
    data = yaml.safe_load((REPO / "config" / "scenarios" / "case1.yaml").read_text())
    for k, v in changes.items():
        if isinstance(v, dict) and isinstance(data.get(k), dict):
            data[k] = {**data[k], **v}
        else:
            data[k] = v
    path.write_text(yaml.safe_dump(data))
    return path


# ---------------------------------------------------------------- listener process
def listen(out_path: str, duration_s: float, namespace: str = "/pifdi") -> None:
    """Subscribe to every topic of TOPICS (with its documented type) in ``namespace`` for
    ``duration_s`` and write counts, receive-time spans, fault_status and diagnostics
    transitions as JSON (keyed by the bag names of TOPICS)."""
    import importlib

    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from pifdi_sim.graph.namespace import graph_topic

    rclpy.init()
    node = Node("graph_test_listener")
    stats = {t: {"type": typ, "count": 0, "first": None, "last": None} for t, typ, _ in TOPICS}
    status_seq: list = []      # (stamp_s, state, detected, motor)
    diag_seq: list = []        # (level, message, {key: value})

    def counter(topic):
        st = stats[topic]

        def cb(msg):
            now = time.monotonic()
            st["count"] += 1
            if st["first"] is None:
                st["first"] = now
            st["last"] = now
            if topic == "/fault_status":
                m = msg
                s = (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, int(m.state), bool(m.detected),
                     int(m.faulty_motor))
                if not status_seq or status_seq[-1][1:] != s[1:]:
                    status_seq.append(s)
            elif topic == "/diagnostics":
                for d in msg.status:
                    diag_seq.append((int.from_bytes(d.level, "little") if isinstance(d.level, bytes) else int(d.level),
                                     d.name, d.hardware_id, d.message, {kv.key: kv.value for kv in d.values}))
        return cb

    for topic, typ, _ in TOPICS:
        pkg, _msg, cls = typ.split("/")
        T = getattr(importlib.import_module(f"{pkg}.msg"), cls)
        raw = topic not in ("/fault_status", "/diagnostics")
        qos = (QoSProfile(depth=1000) if topic != "/clock"
               else QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        node.create_subscription(T, graph_topic(topic, namespace), counter(topic), qos, raw=raw)
    ex = EventsExecutor()
    ex.add_node(node)
    t_end = time.monotonic() + duration_s
    try:
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
            if os.path.exists(out_path + ".stop"):
                break
    finally:
        Path(out_path).write_text(json.dumps({"topics": stats, "status": status_seq, "diagnostics": diag_seq}))
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    if len(sys.argv) in (4, 5) and sys.argv[1] == "listen":
        listen(sys.argv[2], float(sys.argv[3]), *sys.argv[4:])
    else:
        sys.exit("usage: graph_helpers.py listen OUT.json DURATION_S [NAMESPACE (default /pifdi)]")


def interrupt(p: subprocess.Popen, timeout: float = 30.0) -> int:
    """Ctrl-C a process (SIGINT) and wait for it; killed if it has not exited by ``timeout``
    (then TimeoutExpired). Returns its exit code."""
    try:
        p.send_signal(signal.SIGINT)
        return p.wait(timeout=timeout)
    finally:
        if p.poll() is None:
            p.kill()
