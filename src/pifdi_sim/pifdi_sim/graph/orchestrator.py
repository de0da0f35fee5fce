"""``pifdi-orchestrator``: run a scenario through the pifdi ROS 2 node graph.

Starts each node as its own process (pifdi-simulator, pifdi-wind-ekf, pifdi-dob,
pifdi-fault-isolator; with ``--fdi-process single`` pifdi-fdi instead of the last three)
with the project's params files, on a DDS domain of its own (``--domain-id``, else the
shell's ROS_DOMAIN_ID when set, else one from the pid; ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unless told otherwise), records
the estimators' outputs and the truth topics with its own node, waits until the graph is
connected, starts the simulator (its ~/start service), shows progress and at the end
prints the Case 1 results table built from what the graph published, writes the figures
and, on request, JSON.

If a node dies, the orchestrator names it and its exit reason, stops the others and
exits non-zero (2 when the node rejected its parameters, else 1). Every node runs in the
ROS namespace ``--namespace`` (default /pifdi: /pifdi/imu, /pifdi/fault_status; /clock and
/diagnostics stay global); the bag of ``--record`` keeps the names without it. Another pifdi
graph already on the domain in the same namespace (or one inside the other): exit 2 before
any node starts, naming the domain and its nodes; graphs in namespaces apart may share a domain.
More samples lost on a recorded topic than ``--max-loss`` allows (default none): the
results are printed, then exit 3 naming the counts. Ctrl-C stops
everything (exit 130). Every child runs in its own process group, which is killed
on the way out; children also get SIGTERM if the orchestrator itself dies.
"""
from __future__ import annotations

import argparse
import collections
import ctypes
import logging
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from ..nodes.status_guard import ForeignWriterWatch, qualified
from .lockstep import AUTO_LOCKSTEP_WINDOW, lockstep_window
from .losses import LossCounts
from .namespace import add_namespace_argument, graph_topic, namespaces_overlap

log = logging.getLogger("pifdi.orchestrator")

NODES = (  # (node name, console script, uses sim time)
    ("simulator", "pifdi-simulator", False),
    ("wind_ekf", "pifdi-wind-ekf", True),
    ("dob", "pifdi-dob", True),
    ("fault_isolator", "pifdi-fault-isolator", True),
)
#: --fdi-process single: the three estimator stages in one process (pifdi-fdi, node "fdi")
SINGLE_NODES = (NODES[0], ("fdi", "pifdi-fdi", True))
GRAPH_NODES = {"separate": NODES, "single": SINGLE_NODES}
#: the node whose fault_status the simulator acts on and the recorder trusts, per --fdi-process
STATUS_NODE = {"separate": "fault_isolator", "single": "fdi"}

# (topic, min publishers, min subscribers) the graph needs before the run can start; these and
# OWN_SUBSCRIBERS are the bag's names, the graph's are under --namespace (namespace.graph_topic)
CONNECTIONS = (
    ("/imu", 1, 2), ("/odom", 1, 1), ("/cmd_wrench", 1, 2), ("/motor_commands", 1, 1),
    ("/disturbance", 1, 2), ("/wind_moment", 1, 2), ("/fault_status", 1, 2),
)

# every topic of the graph with the number of subscribers the graph itself has on it
# (orchestrator included); --extra-subscribers N waits for N more on each
OWN_SUBSCRIBERS = {
    "/clock": 3, "/imu": 2, "/odom": 1, "/cmd_wrench": 2, "/motor_commands": 1, "/truth/wind": 1,
    "/truth/wind_moment": 1, "/truth/fault_moment": 1, "/truth/fault": 1, "/truth/odometry": 1,
    "/attitude_setpoint": 1, "/wind_velocity": 1, "/wind_moment": 2, "/disturbance": 2, "/fault_residual": 1,
    "/fault_status": 2, "/diagnostics": 0,
}

#: --fdi-process single: readers the graph has fewer than the separate nodes (one node reads /imu and
#: /cmd_wrench once and runs on /clock once; /disturbance and /wind_moment stay inside it)
SINGLE_FEWER_SUBSCRIBERS = {"/clock": 2, "/imu": 1, "/cmd_wrench": 1, "/disturbance": 1, "/wind_moment": 1}


def graph_readers(fdi_process: str = "separate") -> tuple[tuple, dict[str, int]]:
    """(CONNECTIONS, OWN_SUBSCRIBERS) of the graph with ``--fdi-process``."""
    fewer = SINGLE_FEWER_SUBSCRIBERS if fdi_process == "single" else {}
    return (tuple((t, p, s - fewer.get(t, 0)) for t, p, s in CONNECTIONS),
            {t: n - fewer.get(t, 0) for t, n in OWN_SUBSCRIBERS.items()})


def _is_truth(topic: str) -> bool:
    """A simulator topic for evaluation only (not published with --no-truth)."""
    t = topic.lstrip("/")
    return t.startswith("truth/") or t == "attitude_setpoint"


EXIT_NODE_FAILED = 1
EXIT_CONFIG = 2
EXIT_LOST = 3
EXIT_INTERRUPTED = 130

#: node names (any namespace) that tell another pifdi graph is on the domain
GRAPH_NODE_NAMES = tuple(name for name, _, _ in NODES + SINGLE_NODES[1:]) + ("bag_player", "pifdi_orchestrator",
                                                                              "pifdi_replay")
CLASH_DISCOVERY_S = 0.5   # how long to look for another graph before starting the nodes [s, wall]
CLASH_SETTLE_S = 1.0      # found one: name it once no more of its nodes appeared for this long [s, wall]


QUIET_S = 4.0        # drain: give up on a missing recording after this long without news [s]

class GraphClash(RuntimeError):
    """Another pifdi graph on this run's ROS_DOMAIN_ID in an overlapping namespace (the same,
    or one inside the other: namespace.namespaces_overlap), whose nodes and topics it shares."""

    def __init__(self, domain: int, nodes: list[str], namespace: str = "/"):
        super().__init__(f"another pifdi graph is running on ROS_DOMAIN_ID {domain} (nodes {', '.join(nodes)}): "
                         f"use --domain-id or ROS_DOMAIN_ID, or a --namespace apart from {namespace} (neither "
                         "inside the other)")


def other_graph_nodes(names_and_namespaces, own: dict[str, int], namespace: str = "/") -> list[str]:
    """The pifdi graph nodes (absolute names) seen beyond ``own`` {name: how many are ours} in a
    namespace that overlaps ``namespace`` (a graph in a namespace apart is no clash)."""
    seen: dict[str, list[str]] = {}
    for name, ns in names_and_namespaces:
        if name in GRAPH_NODE_NAMES and namespaces_overlap(ns, namespace):
            seen.setdefault(name, []).append(qualified(ns, name))
    return sorted({n for name, full in seen.items() if len(full) > own.get(name, 0) for n in full})


class NodeFailed(RuntimeError):
    def __init__(self, child: "Child", reason: str):
        self.child, self.reason = child, reason
        super().__init__(f"node '{child.name}' ({child.script}, pid {child.pid}) {reason}")


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"was killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}"


def _pdeathsig():
    """In the child before exec: own session, SIGTERM when the orchestrator dies."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except Exception:
        pass


class Child:
    """One node process; its output is collected (last lines kept) and forwarded."""

    def __init__(self, name: str, script: str, cmd: list[str], env: dict, echo: str):
        self.name, self.script = name, script
        self.lines: collections.deque[str] = collections.deque(maxlen=40)
        self.echo = echo   # 'all' | 'warn' | 'none'
        self.proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=_pdeathsig,
                                     text=True, errors="replace", bufsize=1)
        self.pid = self.proc.pid
        self.stopping = False
        self._reader = threading.Thread(target=self._read, name=f"out-{name}", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            if self.echo == "all" or (self.echo == "warn" and any(
                    k in line for k in ("[WARN]", "[ERROR]", "[FATAL]", "Traceback", "Error"))):
                sys.stderr.write(f"[{self.name}] {line}\n")
                sys.stderr.flush()

    def poll(self):
        return self.proc.poll()

    def signal_group(self, sig) -> None:
        try:
            os.killpg(self.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def tail(self, n: int = 15) -> str:
        self._reader.join(timeout=1.0)
        return "\n".join(f"    [{self.name}] {x}" for x in list(self.lines)[-n:])


def stop_children(children: list[Child], grace_s: float = 5.0) -> None:
    """SIGINT every process group, then SIGTERM, then SIGKILL; reap everything."""
    for ch in children:
        ch.stopping = True
    for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        alive = [ch for ch in children if ch.poll() is None]
        for ch in alive:
            ch.signal_group(sig)
        t_end = time.monotonic() + wait
        while alive and time.monotonic() < t_end:
            alive = [ch for ch in alive if ch.poll() is None]
            time.sleep(0.02)
    for ch in children:
        # the group may still hold grandchildren (none expected): make sure it is gone
        ch.signal_group(signal.SIGKILL)
        try:
            ch.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            pass


def default_domain_id() -> int:
    """A domain id for this run: 1..100 from the pid (Fast DDS ports stay valid below 101)."""
    return 1 + os.getpid() % 100


# the largest ROS_DOMAIN_ID whose DDS ports fit (ROS 2 docs; 0..101 avoid Linux's ephemeral ports)
DOMAIN_ID_MAX = 232


def run_domain_id(option: int | None, environ=os.environ) -> int:
    """The run's ROS_DOMAIN_ID: ``--domain-id`` if given, else ``ROS_DOMAIN_ID`` of the
    environment if set (the shell's domain, as a ROS 2 launch would use it), else
    :func:`default_domain_id`. ValueError naming the source for a value outside 0..232."""
    if option is not None:
        value, where = option, "--domain-id"
    elif environ.get("ROS_DOMAIN_ID", "").strip():
        where = "ROS_DOMAIN_ID"
        try:
            value = int(environ["ROS_DOMAIN_ID"].strip())
        except ValueError:
            raise ValueError(f"ROS_DOMAIN_ID must be an integer 0..{DOMAIN_ID_MAX}, got "
                             f"{environ['ROS_DOMAIN_ID']!r}") from None
    else:
        return default_domain_id()
    if not 0 <= value <= DOMAIN_ID_MAX:
        raise ValueError(f"{where} must be 0..{DOMAIN_ID_MAX} (0..101 on Linux keeps DDS off the ephemeral "
                         f"ports), got {value}")
    return int(value)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="pifdi-orchestrator", formatter_class=argparse.RawDescriptionHelpFormatter,
        description=__doc__,
        epilog="examples:\n"
               "  pifdi-orchestrator                         # Case 1, lockstep, table + figures in out/case1_graph\n"
               "  pifdi-orchestrator --pacing realtime --realtime-factor 0.5 --json out/graph.json\n"
               "  pifdi-orchestrator --scenario my.yaml --seed 7 --no-figures --set detector.threshold_n_m=0.1\n")
    ap.add_argument("--scenario", default="case1",
                    help="scenario name in config/scenarios or a YAML path (default: case1)")
    ap.add_argument("--seed", type=int, default=None, help="trial seed (default: the scenario's)")
    ap.add_argument("--duration", type=float, default=None, metavar="S",
                    help="simulate only the first S seconds (default: the scenario's duration)")
    ap.add_argument("--pacing", choices=("lockstep", "realtime"), default="lockstep",
                    help="lockstep: the next sample waits for the isolator's status of the last one (default); "
                         "realtime: the simulator publishes on the wall clock")
    ap.add_argument("--realtime-factor", type=float, default=1.0, metavar="X",
                    help="realtime pacing: simulated seconds per wall second (default 1.0)")
    ap.add_argument("--params", action="append", default=[], metavar="FILE",
                    help="extra ROS 2 params file given to every node after config/{airframe,sim,fdi}.yaml "
                         "(repeatable)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override one parameter in every node, e.g. --set detector.threshold_n_m=0.1 (repeatable)")
    ap.add_argument("--figures", metavar="DIR", default="out/case1_graph",
                    help="directory for the PNG figures (default: out/case1_graph)")
    ap.add_argument("--no-figures", action="store_true", help="do not write figures")
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    ap.add_argument("--domain-id", type=int, default=None, metavar="N",
                    help="ROS_DOMAIN_ID of the run (default: ROS_DOMAIN_ID of the environment when set, "
                         "else one derived from the pid, 1..100)")
    add_namespace_argument(ap)
    ap.add_argument("--discovery-range", default="LOCALHOST", choices=("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT"),
                    help="ROS_AUTOMATIC_DISCOVERY_RANGE of the run (default: LOCALHOST)")
    ap.add_argument("--connect-timeout", type=float, default=60.0, metavar="S",
                    help="give up when the graph is not connected after S seconds (default 60)")
    ap.add_argument("--lockstep-timeout", type=float, default=10.0, metavar="S",
                    help="lockstep: the simulator gives up when a sample's fault_status takes longer (default 10)")
    ap.add_argument("--lockstep-window", default="auto", metavar="N",
                    help="lockstep: IMU samples in flight before the simulator waits for a fault_status (auto: "
                         f"{AUTO_LOCKSTEP_WINDOW}, or 1 when a node takes fault_status back: wind_ekf.measurement "
                         "body_3d or controller.reconfigure_on_failure; 1: one at a time; the same results "
                         "either way without that feedback)")
    _add_graph_arguments(ap)
    return ap


def _add_graph_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of the graph's make-up, its outputs and recording (build_parser's second half)."""
    ap.add_argument("--extra-subscribers", type=int, default=0, metavar="N",
                    help="start only when every topic also has N subscribers outside the graph "
                         "(an external recorder or monitor), so they miss nothing (default 0)")
    ap.add_argument("--fdi-process", choices=("separate", "single"), default="separate",
                    help="separate: the wind EKF, DOB and fault isolator as three node processes (default, the "
                         "design's graph); single: the three stages in one process (pifdi-fdi, node 'fdi': the "
                         "same topics and messages, fewer DDS hops; the simulator acts on fdi's fault_status)")
    ap.add_argument("--no-truth", action="store_true",
                    help="the simulator publishes only the estimators' inputs (no truth topics, as in deployment); "
                         "the results are a summary instead of the Case 1 table")
    ap.add_argument("--clock-rate", type=float, default=0.0, metavar="HZ",
                    help="publish /clock at most this often in simulated time (default 0: every IMU sample)")
    ap.add_argument("--precompute", action="store_true",
                    help="simulate the whole trial before starting, so publishing is not limited by the plant's cost")
    ap.add_argument("--max-loss", type=float, default=0.0, metavar="X",
                    help="samples a recorded topic may lose (fault_status and the estimators' outputs; every topic "
                         "with --record): below 1 a fraction of the samples, else a count; more -> exit 3 naming "
                         "the counts (default 0: none)")
    ap.add_argument("--node-output", choices=("all", "warn", "none"), default="warn",
                    help="which lines of the nodes' output to show (default: warnings and errors)")
    ap.add_argument("--record", metavar="DIR",
                    help="record every topic of the run into a rosbag2 bag DIR (must not exist; checked before "
                         "any node starts), written while the run goes: SIGKILL loses at most the last second, "
                         "SIGTERM / Ctrl-C close the bag; replay it with pifdi-replay")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                    help="storage of the --record bag (default: mcap)")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress output")


def node_command(script: str, name: str, sim_time: bool, param_files: list[str], sets: list[str],
                 extra: list[str], namespace: str = "/") -> list[str]:
    """The command line of one node: named ``name`` in ``namespace`` (``-r __ns:=``)."""
    exe = str(Path(sys.executable).parent / script)
    cmd = [exe, "--ros-args", "-r", f"__ns:={namespace}", "-r", f"__node:={name}"]
    for f in param_files:
        cmd += ["--params-file", f]
    if sim_time:
        cmd += ["-p", "use_sim_time:=true"]
    for s in sets:
        k, v = s.split("=", 1)
        cmd += ["-p", f"{k.strip()}:={v.strip()}"]
    return cmd + extra


class Orchestrator:
    def __init__(self, args):
        self.args = args
        self.children: list[Child] = []
        self.node = None
        self.bag = self.sink = None      # --record: bags.BagStream, recording.BagSink
        fdi = getattr(args, "fdi_process", "separate")
        self.nodes = GRAPH_NODES[fdi]
        self.status_node = STATUS_NODE[fdi]
        # writers on /fault_status other than the isolator
        self.writer_watch = ForeignWriterWatch(self._own_isolator()[0])
        self.connections, self.own_subscribers = graph_readers(fdi)

    # ------------------------------------------------------------ set-up
    def param_files(self) -> list[str]:
        from ..config_paths import default_param_files, find_params_file
        files = [str(p) for p in default_param_files()] + [str(find_params_file(p).resolve()) for p in self.args.params]
        for f in files:
            if not Path(f).is_file():
                raise FileNotFoundError(f"params file not found: {f}")
        return files

    def start_nodes(self, env: dict, files: list[str]) -> None:
        a = self.args
        for name, script, sim_time in self.nodes:
            extra = []
            if name == "simulator":
                extra = ["-p", f"scenario:={self.scenario_path}", "-p", f"pacing:={a.pacing}",
                         "-p", f"realtime_factor:={float(a.realtime_factor)!r}",
                         "-p", f"lockstep_timeout_s:={float(a.lockstep_timeout)!r}",
                         "-p", f"lockstep_window:={self.window}",
                         "-p", "start_settle_s:=0.0"]      # wait_connected checks every link before ~/start
                if a.seed is not None:
                    extra += ["-p", f"seed:={int(a.seed)}"]
                if a.duration is not None:
                    extra += ["-p", f"duration_s:={float(a.duration)!r}"]
                if a.precompute:
                    extra += ["-p", "precompute:=true"]
                if a.no_truth:
                    extra += ["-p", "publish_truth:=false"]
                if a.clock_rate:
                    extra += ["-p", f"clock_rate_hz:={float(a.clock_rate)!r}"]
                if self.status_node != STATUS_NODE["separate"]:
                    extra += ["-p", f"status_publisher:={self.status_node}"]
            cmd = node_command(script, name, sim_time, files, a.set, extra, a.namespace)
            self.children.append(Child(name, script, cmd, env, a.node_output))
            log.debug("started %s (pid %d): %s", name, self.children[-1].pid, " ".join(cmd))

    def check_children(self, finished_ok=("simulator",)) -> Child | None:
        """Raise NodeFailed for a child that died; return the simulator when it exited 0."""
        done = None
        for ch in self.children:
            code = ch.poll()
            if code is None or ch.stopping:
                continue
            if code == 0 and ch.name in finished_ok:
                done = ch
                continue
            raise NodeFailed(ch, describe_exit(code))
        return done

    def spin(self, t: float = 0.05) -> None:
        self.executor.spin_once(timeout_sec=t)

    def wait_connected(self, client) -> None:
        t_end = time.monotonic() + self.args.connect_timeout
        last_report = time.monotonic()
        while True:
            self.check_children()
            self._check_no_other_graph({name: 1 for name, _, _ in self.nodes} | {self.node.get_name(): 1})
            missing = []
            for bag_name, n_pub, n_sub in self.connections:
                topic = graph_topic(bag_name, self.args.namespace)
                p, s = self.node.count_publishers(topic), self.node.count_subscribers(topic)
                if p < n_pub or s < n_sub:
                    missing.append(f"{topic} ({p}/{n_pub} pub, {s}/{n_sub} sub)")
            missing += [f"{t} (not matched)" for t in self.node.unmatched()]
            required = self._required_subscribers()
            if self.args.extra_subscribers:
                for topic, n in required.items():
                    s = self.node.count_subscribers(topic)
                    if s < n:
                        missing.append(f"{topic} ({s}/{n} sub)")
            if not client.service_is_ready():
                missing.append(f"{client.srv_name} service")
            if not missing:
                # the recorder sees every reader; the writers must have matched them too
                # (discovery is not symmetric, and a reliable volatile writer drops what it
                # publishes before it has matched a reader): their own counts, on /diagnostics
                missing = self.watch.unmatched(required)
            if not missing:
                # and every other reader it sees, for a while (one with an incompatible QoS never matches)
                self.watch.wait_for_the_rest(self.spin, self.check_children, log)
                return
            if time.monotonic() > t_end:
                raise TimeoutError("graph not connected after %.0f s: %s" % (self.args.connect_timeout,
                                                                           ", ".join(missing)))
            if time.monotonic() - last_report > 10.0:
                log.info("waiting for: %s", ", ".join(missing))
                last_report = time.monotonic()
            self.spin(0.05)

    def _required_subscribers(self) -> dict[str, int]:
        """{topic: subscribers} the run needs: the graph's own (OWN_SUBSCRIBERS, the recorder's
        with --record) plus --extra-subscribers."""
        a, out = self.args, {}
        for topic, own in self.own_subscribers.items():
            if a.no_truth and _is_truth(topic):
                continue
            own += int(bool(a.record) and topic.lstrip("/") in self.node.raw
                       and topic.lstrip("/") not in ("fault_status", "fault_residual", "disturbance",
                                                     "wind_moment", "wind_velocity") and not topic.startswith("/truth")
                       and topic != "/attitude_setpoint")
            out[graph_topic(topic, a.namespace)] = own + a.extra_subscribers
        return out

    def call_start(self, client) -> None:
        from std_srvs.srv import Trigger
        fut = client.call_async(Trigger.Request())
        t_end = time.monotonic() + 10.0
        while not fut.done():
            self.check_children()
            if time.monotonic() > t_end:
                raise TimeoutError("the simulator did not answer ~/start within 10 s")
            self.spin(0.05)
        res = fut.result()
        if not res.success:
            self._check_no_other_graph({name: 1 for name, _, _ in self.nodes} | {self.node.get_name(): 1})
            raise RuntimeError(f"the simulator refused to start: {res.message}")
        log.info("%s", res.message)

    # ------------------------------------------------------------ run
    def run(self) -> int:
        try:
            scenario, files = self._load_config()
            self.bag = self._open_bag(scenario, files)     # the --record path is tried before any node starts
        except (FileNotFoundError, ValueError) as exc:
            log.error("%s", exc)
            return EXIT_CONFIG
        env = self._ros_environment(scenario)
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        try:
            wall_run = self._run_graph(scenario, files, env)
        except GraphClash as exc:
            log.error("%s", exc)
            stop_children(self.children)
            return EXIT_CONFIG
        except NodeFailed as exc:
            ch = exc.child
            log.error("%s; stopping the other nodes", exc)
            sys.stderr.write(f"last output of '{ch.name}':\n{ch.tail()}\n")
            code = ch.poll()
            stop_children(self.children)
            return EXIT_CONFIG if code == 2 else EXIT_NODE_FAILED
        except (TimeoutError, RuntimeError) as exc:
            log.error("%s", exc)
            stop_children(self.children)
            return EXIT_NODE_FAILED
        except KeyboardInterrupt:
            log.warning("interrupted; stopping the nodes")
            stop_children(self.children)
            return EXIT_INTERRUPTED
        finally:
            if any(ch.poll() is None for ch in self.children):
                stop_children(self.children)
            self._close_bag()
        try:
            return self.report(scenario, files, wall_run)
        finally:
            from .recording import finish_ros
            finish_ros(self.node, log)

    def _load_config(self):
        """(scenario, params files) of the run; every name and value checked before any node starts."""
        from ..experiments.scenario import load_scenario, resolve_scenario_path
        self.scenario_path = str(resolve_scenario_path(self.args.scenario).resolve())
        self.domain_id = run_domain_id(self.args.domain_id)
        scenario = load_scenario(self.scenario_path)
        files = self.param_files()
        params = self._params(files)          # names and values checked before any node starts
        from ..plant.simulation import check_estimator_rate
        check_estimator_rate(params)
        self.window = 1
        if self.args.pacing == "lockstep":
            self.window = lockstep_window(params, self.args.lockstep_window, "simulator")
        return scenario, files

    def _ros_environment(self, scenario) -> dict:
        """The children's environment (private domain, discovery range); also set in this process."""
        a = self.args
        domain = self.domain_id
        env = dict(os.environ)
        env.update(ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0",
                   RCUTILS_LOGGING_BUFFERED_STREAM="0")
        if a.discovery_range == "SYSTEM_DEFAULT":
            env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = a.discovery_range
        os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID",)})
        if "ROS_AUTOMATIC_DISCOVERY_RANGE" in env:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
        else:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        from .dds import discovery_profile
        pacing = a.pacing + (f" ({self.window} sample{'' if self.window == 1 else 's'} in flight)"
                             if a.pacing == "lockstep" else "")
        log.info("scenario %s, pacing %s, ROS_DOMAIN_ID=%d, discovery %s, namespace %s; %s", scenario.name, pacing,
                 domain, a.discovery_range, a.namespace, discovery_profile(env))
        return env

    def _run_graph(self, scenario, files, env) -> float:
        """Start, connect and run the graph, drain the recording, stop the nodes; the run's wall time [s]."""
        from ..cli_common import Progress
        a = self.args
        t_wall0 = time.monotonic()
        client = self._start_graph(env, files)
        self.wait_connected(client)
        log.info("graph connected after %.1f s; starting the simulator", time.monotonic() - t_wall0)
        self.call_start(client)
        t_run0 = time.monotonic()
        duration = a.duration if a.duration is not None else scenario.duration_s
        prog = Progress(f"{scenario.name} graph ({a.pacing})", not a.quiet)
        self._follow_run(prog, files, duration)
        wall_run = time.monotonic() - t_run0
        self._drain_recording(self._expected_samples(files, duration))
        prog.done()
        t_stop = time.monotonic()
        stop_children(self.children)
        log.info("run %.1f s, nodes stopped in %.1f s", wall_run, time.monotonic() - t_stop)
        return wall_run

    def _start_graph(self, env, files):
        """The recorder node, its executor and the nodes' processes; the client of the simulator's ~/start."""
        from std_srvs.srv import Trigger
        from pifdi_estimators.ros.runner import make_executor
        from .recording import ALL_TOPICS, RECORDED_TOPICS, GraphRecorder, WriterMatchWatch
        a = self.args
        topics = ALL_TOPICS if a.record else RECORDED_TOPICS
        if a.no_truth:
            topics = tuple(t for t in topics if not _is_truth(t))
        self.node = GraphRecorder(topics=topics, namespace=a.namespace)
        if self.bag is not None:
            from .recording import BagSink
            self.sink = BagSink(self.node, self.bag, log)
        self.watch = WriterMatchWatch(self.node, [name for name, _, _ in self.nodes], a.namespace)
        self.executor = make_executor()
        self.executor.add_node(self.node)
        client = self.node.create_client(Trigger, "simulator/start")      # in the graph's namespace
        t_end = time.monotonic() + CLASH_DISCOVERY_S       # another graph's nodes, before ours start
        while time.monotonic() < t_end:
            self._check_no_other_graph({self.node.get_name(): 1})
            self.spin(0.05)
        self.start_nodes(env, files)
        return client

    def _check_no_other_graph(self, own: dict[str, int]) -> None:
        """GraphClash when the domain shows pifdi graph nodes beyond ``own`` {name: ours}."""
        def seen():
            return other_graph_nodes(self.node.get_node_names_and_namespaces(), own, self.args.namespace)
        other = seen()
        if other:
            # the rest of that graph's nodes, to name them all: until none is new for CLASH_SETTLE_S
            # (discovery brings them one participant at a time; 3 s at most)
            t_end, t_quiet = time.monotonic() + 3.0, time.monotonic() + CLASH_SETTLE_S
            while time.monotonic() < min(t_end, t_quiet):
                self.spin(0.05)
                now = seen()
                if len(now) > len(other):
                    other, t_quiet = now, time.monotonic() + CLASH_SETTLE_S
            raise GraphClash(int(os.environ.get("ROS_DOMAIN_ID", "0")), other, self.args.namespace)

    def _follow_run(self, prog, files, duration) -> None:
        """Dispatch the recorder's messages and show progress until the simulator exits 0."""
        dt = None    # the simulator's sample count (same arithmetic)
        sim_done = None
        while sim_done is None:
            sim_done = self.check_children()
            t_check = time.monotonic() + 0.05      # dispatch for 50 ms between checks: at 500 Hz a
            self.spin(0.05)                          # check per message cost a tenth of a core
            while time.monotonic() < t_check:
                self.spin(max(0.0, t_check - time.monotonic()))
            self._note_status_writers()
            n = self.node.count("fault_status")
            if dt is None and n > 1:
                dt = 1.0 / self._imu_rate(files)
            if dt:
                prog(n, int(round(duration / dt)) + 1)

    def _note_status_writers(self) -> None:
        """Remember every writer on fault_status other than the graph's isolator (rclpy gives
        no writer per message, so the recorder cannot tell their statuses from the isolator's)."""
        own, topic = self._own_isolator()
        endpoints = [(qualified(i.node_namespace, i.node_name), bytes(i.endpoint_gid).hex())
                     for i in self.node.get_publishers_info_by_topic(topic)]
        for name, gid in self.writer_watch.update(endpoints, time.monotonic()):
            log.warning("%s has a writer other than %s: %s (gid %s)", topic, own, name, gid)

    def _own_isolator(self) -> tuple[str, str]:
        """(the graph's isolator, its fault_status topic), both absolute in --namespace."""
        return qualified(self.args.namespace, self.status_node), graph_topic("fault_status", self.args.namespace)

    def _drain_recording(self, n_expected: int) -> None:
        """Dispatch what is still queued for the recorder, until every topic has ``n_expected``."""
        # (until every topic is complete, or nothing new arrived for QUIET_S: longer than a
        # reliable writer's repair of a lost sample, and in a complete run nothing more comes,
        # so the estimators' "no data" statuses, due stale_timeout_s later, are not recorded)
        t_end = time.monotonic() + 10.0
        last_total, t_last_new = -1, time.monotonic()
        while time.monotonic() < t_end:
            self.check_children()
            counts = {t: self.node.count(t) for t in self.node.raw if t != "/diagnostics"}
            if all(c >= n_expected for c in counts.values()):
                break
            total = sum(counts.values())
            if total != last_total:
                last_total, t_last_new = total, time.monotonic()
            elif time.monotonic() - t_last_new > QUIET_S:
                short = {t: c for t, c in counts.items() if c < n_expected}
                log.warning("recording incomplete after the run (expected %d each): %s", n_expected, short)
                break
            self.spin(0.05)

    def _params(self, files):
        """The run's parameters, every file and --set checked against the schema."""
        from ..cli_common import parse_overrides
        from ..parameters import run_params
        return run_params(files, parse_overrides(self.args.set))

    def _imu_rate(self, files) -> float:
        from ..plant.sensors import SensorConfig
        return SensorConfig.from_params(self._params(files)).imu_rate_hz

    def _expected_samples(self, files, duration) -> int:
        return int(round(duration * self._imu_rate(files))) + 1

    def _open_bag(self, scenario, files):
        """The --record bag, opened now (``None`` without --record): a path that exists or
        cannot be written is a one-line error (BagError) before anything starts. Its messages
        are written while they come (recording.BagSink), its run info first."""
        from .bags import BagStream
        a = self.args
        self.sink = None
        if not a.record:
            return None
        run_info = dict(scenario=scenario.name, scenario_path=self.scenario_path,
                        phases={k: list(v) for k, v in scenario.phases.items()},
                        seed=a.seed if a.seed is not None else scenario.seed,
                        duration_s=a.duration if a.duration is not None else scenario.duration_s,
                        pacing=a.pacing, imu_rate_hz=self._imu_rate(files), params=self._params(files))
        return BagStream(a.record, storage=a.storage, run_info=run_info, pace_topic="/imu")

    def _close_bag(self) -> None:
        """Write the rest of the --record bag and close it (after a failure or an interruption too)."""
        from .bags import BagError
        bag, self.bag = getattr(self, "bag", None), None
        if bag is None:
            return
        a, t0 = self.args, time.monotonic()
        try:
            n = self.sink.close() if self.sink is not None else bag.close()
        except BagError as exc:
            log.error("%s", exc)
            return
        log.info("recorded %d messages into %s (%s); closed in %.1f s", n, a.record, a.storage, time.monotonic() - t0)
        print(f"bag: {a.record} ({a.storage}, {n} messages)", flush=True)

    # ------------------------------------------------------------ results
    def report(self, scenario, files, wall_run: float) -> int:
        from pifdi_estimators.params import ParameterError
        from pifdi_estimators.pipeline import FdiConfig
        from .recording import build_record
        from ..experiments.case1_metrics import case1_metrics, results_table, write_json
        import numpy as np
        a = self.args
        try:
            cfg = FdiConfig.from_params(self._params(files))
        except ParameterError as exc:
            log.error("%s", exc)
            return EXIT_CONFIG
        msgs = self.node.decode()
        if self.writer_watch.foreign:
            own, topic = self._own_isolator()
            log.error("%s had writers other than %s during the run (%s): the recording holds their statuses "
                      "too, so no results are given", topic, own, ", ".join(self.writer_watch.foreign))
            return EXIT_NODE_FAILED
        duration = a.duration if a.duration is not None else scenario.duration_s
        n_expected = self._expected_samples(files, duration)
        if not msgs.get("fault_status"):
            return self._nothing_recorded(LossCounts(n_expected, {t: len(d) for t, d in msgs.items()}))
        rec, info = build_record(msgs, cfg)
        losses = LossCounts(n_expected, dict(info["counts"]))
        lost = losses.lost()
        if lost:
            log.warning("messages missing from the recording: %s", losses.describe())
        sim_t = float(rec["t_s"][-1] - rec["t_s"][0])
        run_info = dict(mode=f"graph-{a.pacing}", wall_time_s=wall_run, samples=info["samples"],
                        samples_expected=n_expected, messages_missing=lost, simulated_s=sim_t)
        try:
            m = case1_metrics(rec, phases=scenario.phases, fault_t_s=info["fault_t_s"],
                              fault_motor=info["fault_motor"], fault_fraction=info["fault_fraction"],
                              threshold_n_m=rec["threshold_n_m"], arm_time_s=cfg.detector.arm_time_s)
        except (ValueError, IndexError) as exc:
            # e.g. a run cut before (or too soon after) the fault: no Case 1 table
            log.warning("no Case 1 table for this run (%s); summary only", exc)
            t_det = rec["detection_time_s"]
            det = (f"{t_det:.3f} s, motor {rec['detected_motor']}" if math.isfinite(t_det) else "none")
            print(f"{scenario.name} (ROS 2 graph, {a.pacing}): {info['samples']}/{n_expected} samples, "
                  f"max residual {float(np.nanmax(rec['residual_norm_n_m'])):.3f} N m, detection {det}")
            if a.json:
                Path(a.json).parent.mkdir(parents=True, exist_ok=True)
                write_json(a.json, dict(run_info, detection_time_s=float(t_det),
                                        isolated_motor=int(rec["detected_motor"])))
            return self._loss_verdict(losses)
        m.update(run_info)
        seed = a.seed if a.seed is not None else scenario.seed
        print(results_table(m, f"{scenario.name} (ROS 2 graph, {a.pacing}, seed {seed})"))
        print(f"\nsimulated {sim_t:.1f} s in {wall_run:.1f} s wall ({sim_t / max(wall_run, 1e-9):.2f}x real time); "
              f"{info['samples']}/{n_expected} fault_status samples recorded")
        self._write_outputs(m, rec, scenario, info)
        return self._loss_verdict(losses)

    def _write_outputs(self, m, rec, scenario, info) -> None:
        """The Case 1 figures (unless --no-figures; a run with a fault) and the --json file."""
        from ..experiments.case1_metrics import write_json
        a = self.args
        if not a.no_figures and math.isfinite(info["fault_t_s"]):
            from ..experiments.figures import write_case1_figures
            paths = write_case1_figures(rec, scenario.phases, info["fault_t_s"], m["threshold_n_m"], a.figures,
                                        m["detection_time_s"])
            m["figures"] = paths
            print("figures: " + ", ".join(paths))
        if a.json:
            Path(a.json).parent.mkdir(parents=True, exist_ok=True)
            write_json(a.json, m)
            print(f"results: {a.json}")

    def _nothing_recorded(self, losses) -> int:
        """No fault_status reached the recorder: no results; EXIT_LOST naming the counts (every
        sample of fault_status is lost, whatever ``--max-loss`` allows)."""
        log.error("no fault_status message was recorded, so no results are given; lost: %s",
                  losses.describe())
        return self._loss_verdict(losses) or EXIT_LOST

    def _loss_verdict(self, losses) -> int:
        """EXIT_LOST (naming the counts) when a topic lost more samples than --max-loss allows, else 0."""
        over = losses.exceeded(self.args.max_loss)
        if not over:
            return 0
        log.error("lost more samples than --max-loss %g allows (%d a topic): %s", self.args.max_loss,
                  losses.allowed(self.args.max_loss), losses.describe(over))
        return EXIT_LOST


def install_stop_signals() -> None:
    """SIGINT and SIGTERM raise KeyboardInterrupt in the main thread, so a harness stops its
    nodes and exits 130 on either. SIGINT is set explicitly: a process started in the
    background by a non-interactive shell inherits it ignored, and Python leaves it so."""
    def on_term(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    for s in args.set:
        if "=" not in s:
            raise SystemExit(f"--set expects NAME=VALUE, got {s!r}")
    if not (args.max_loss >= 0):
        raise SystemExit(f"--max-loss must be >= 0, got {args.max_loss:g}")
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, stream=sys.stderr,
                        format="[%(levelname)s] [orchestrator]: %(message)s")
    orch = Orchestrator(args)
    install_stop_signals()
    try:
        return orch.run()
    except KeyboardInterrupt:
        stop_children(orch.children)
        return EXIT_INTERRUPTED


def cli() -> None:
    """The ``pifdi-orchestrator`` entry point: :func:`main`, then exit at once (recording.exit_now)."""
    code = main()
    from .recording import exit_now
    exit_now(code)


if __name__ == "__main__":
    cli()
