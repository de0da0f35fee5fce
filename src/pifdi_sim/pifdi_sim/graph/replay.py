"""``pifdi-replay BAG``: feed a recorded bag into the estimators and print the results table.

Two ways, same table (built like the live run's: :func:`recording.build_record` and
:func:`case1_metrics.case1_metrics`):

* through the node graph (default): starts pifdi-wind-ekf, pifdi-dob,
  pifdi-fault-isolator (with ``--fdi-process single`` pifdi-fdi, the three stages in one
  process, instead) and pifdi-bag-player as processes on a private DDS domain
  (lockstep: nothing is dropped), records the estimators' outputs with the
  orchestrator's recorder; the truth topics and the run info come from the bag;
* ``--in-process``: no DDS at all; the bag is read with rosbags and the messages go
  through the same estimator classes the nodes wrap (pifdi_estimators.nodes.*Estimator:
  same edge conversion, same core stages) — for fast regression tests.

A bag without the simulator's truth (a flight log from pifdi-import) gets the log report
instead of the table (:mod:`.log_report`): the declaration (time, motor, kind, severity at
+0.5 s and +1 s), with ``--fault-time T [--fault-motor N]`` the false alarms before T and
the latency, the log's own events (/log_events) beside it; ``--json`` holds it under
``log_report``, ``--png`` draws the residual, the threshold and the events.

The parameters are the project's params files, then the ones stored in the bag (the
recorded run's), then ``--params`` / ``--set``. ``--map FROM:=TO`` renames bag topics to
the estimators' inputs (/imu, /odom, /cmd_wrench, /motor_commands), ``--set
input_frame=flu_enu`` etc. set the edge parameters of the nodes.
"""
from __future__ import annotations

import argparse
import contextlib
import gc
import logging
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .lockstep import AUTO_LOCKSTEP_WINDOW, lockstep_window

log = logging.getLogger("pifdi.replay")


# ------------------------------------------------------------------ parameters
def replay_params(bag, extra_files=(), sets: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """config/ defaults, the bag's recorded params, extra files, overrides (flat dict)."""
    from pifdi_estimators.params import load_params

    from ..config_paths import default_param_files
    from .bags import bag_run_info
    p = load_params(default_param_files())
    p.update(bag_run_info(bag).get("params") or {})
    if extra_files:
        p.update(load_params(extra_files))
    p.update(sets or {})
    return p


def parse_sets(items) -> dict[str, Any]:
    """``--set NAME=VALUE`` items (values parsed as YAML), as for the other commands."""
    from ..cli_common import parse_overrides
    return parse_overrides(items)


def write_params_file(path: Path, flat: Mapping[str, Any]) -> Path:
    """A ROS 2 params file (``/**``) with the flat dotted parameters nested."""
    import yaml
    from pifdi_estimators.params import nest
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": nest(flat)}}))
    return path


# ------------------------------------------------------------------ in-process
def edge_options(params: Mapping[str, Any]) -> dict[str, Any]:
    """The edge options (sync_mode, thrust_curve.*, input_qos.*, ...) among the flat ``params``."""
    from pifdi_estimators.ros.parameters import edge_defaults
    known = edge_defaults(("imu", "odom", "cmd_wrench", "motor_commands"))
    return {k: v for k, v in params.items() if k in known}


def analyse_bag(bag, params: Mapping[str, Any], topic_map: Mapping[str, str] | None = None,
                opts: Mapping[str, Any] | None = None, fast: bool = True) -> dict[str, dict[int, Any]]:
    """Run the bag's inputs through the estimator classes in this process.

    Returns {topic: {stamp_ns: message}} like GraphRecorder.decode(): the estimators'
    outputs plus the bag's truth topics. ``fast`` (the default): only the estimators' input
    topics (:func:`graph_links`) and the truth are read, decoded from their CDR bytes into
    light objects (:data:`pifdi_estimators.ros.cdr.BAG_READERS`; rclpy for bytes those do not
    read, counted in a log line), and the estimators' WrenchStamped / Vector3Stamped outputs
    are such objects too (what the next node reads from the bytes the node publishes);
    fault_status and air_data stay rclpy messages. ``fast=False``: every message through
    rclpy (the message path). Both feed the same front end and stages: the same outputs."""
    from pifdi_estimators.ros.parameters import edge_defaults, check_edge_options
    from .recording import RECORDED_TOPICS, index_by_stamp

    o = edge_defaults(("imu", "odom", "cmd_wrench", "motor_commands"))
    o.update(opts or {})
    check_edge_options(o)
    out: dict[str, list] = {t: [] for t in RECORDED_TOPICS}
    route = _estimator_routes(params, o, out, light=fast)
    truth = {"/" + t for t in RECORDED_TOPICS if t.startswith("truth/") or t == "attitude_setpoint"}
    with cyclic_gc_paused():
        if fast:
            inputs = {t for t, _, _ in graph_links({**params, **o}) if t.lstrip("/") not in ESTIMATOR_OUTPUTS}
            _feed_light(bag, dict(topic_map or {}), route, truth, out, inputs | set(route))
        else:
            _feed_bag(bag, dict(topic_map or {}), route, truth, out)
    return {t: index_by_stamp(t, lst) for t, lst in out.items()}


@contextlib.contextmanager
def cyclic_gc_paused():
    """Python's cyclic garbage collector off for the block (restored after it, as it was).

    A replay keeps every output and truth message it makes (about a million small objects
    for 20 s at 500 Hz), so each of the collector's passes over the older generations
    walks all of them: a third of the fast path's wall time on the Case 1 bag
    (docs/benchmarks.md). The replay itself makes almost no cyclic garbage (a few thousand
    objects for that bag), which reference counting does not free anyway; with the
    collector off they wait for the next pass after the block. Results are unchanged."""
    was_on = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_on:
            gc.enable()


def _light_outputs(est) -> None:
    """``est`` emits its WrenchStamped / Vector3Stamped outputs as cdr's light objects."""
    from pifdi_estimators.ros import cdr
    est.emit_wrench = lambda name, ns, frame, torque, force=(0.0, 0.0, 0.0): est.emit(
        name, cdr.light_wrench_stamped(ns, frame, force, torque))
    est.emit_vector3 = lambda name, ns, frame, v: est.emit(name, cdr.light_vector3_stamped(ns, frame, v))


def _estimator_routes(params, o, out: dict[str, list], light: bool = False) -> dict[str, list]:
    """The three estimators wired as in the graph (outputs into ``out``; ``light``: as
    :func:`_light_outputs`); {input topic: handlers}."""
    from pifdi_estimators.nodes.dob_node import DobEstimator
    from pifdi_estimators.nodes.fault_isolator_node import IsolatorEstimator
    from pifdi_estimators.nodes.wind_ekf_node import WindEstimator
    elog = logging.getLogger("pifdi.replay.estimators")
    wind, dob, iso = WindEstimator(params, o, elog), DobEstimator(params, o, elog), IsolatorEstimator(params, o, elog)
    for est in (wind, dob, iso) if light else ():
        _light_outputs(est)
    h_iso_wind, h_iso_dist = iso.handler("wind"), iso.handler("dist")

    h_iso_air = iso.handler("air") if "air" in iso.input_types else None

    def wind_emit(name, m):
        if name == "air_data":
            if h_iso_air is not None:
                h_iso_air(m)
            return
        out[name].append(m)
        if name == "wind_moment":
            h_iso_wind(m)

    def dob_emit(name, m):
        out[name].append(m)
        h_iso_dist(m)

    wind.emit, dob.emit = wind_emit, dob_emit

    def iso_emit(name, m):
        out[name].append(m)
        if name == "fault_status" and wind.needs_fault_status:
            wind.on_fault_status(m)            # the graph's feedback edge (body_3d)

    iso.emit = iso_emit
    cmd_topic = "/cmd_wrench" if o["command_source"] == "wrench" else "/motor_commands"
    route: dict[str, list] = {"/imu": [wind.handler("imu"), dob.handler("imu")], "/odom": [wind.handler("odom")],
                              cmd_topic: [wind.handler("cmd"), dob.handler("cmd")]}
    route.setdefault("/motor_commands", []).append(iso.handler("motors"))
    battery = [e.handler("battery") for e in (wind, dob, iso) if "battery" in e.input_types]   # reference voltage
    route.update({"/battery": battery} if battery else {})
    return route


def _feed_bag(bag, tmap: Mapping[str, str], route: Mapping[str, list], truth: set[str],
              out: dict[str, list]) -> None:
    """Read the bag in order: inputs (renamed by ``tmap``) to their handlers, truth topics into ``out``."""
    from rclpy.serialization import deserialize_message
    from .bags import read_bag, ros_class
    classes: dict[str, Any] = {}
    for topic, msgtype, _, data in read_bag(bag):
        name = tmap.get(topic, topic)
        if name not in route and name not in truth:
            continue
        cls = classes.get(msgtype) or classes.setdefault(msgtype, ros_class(msgtype))
        m = deserialize_message(data, cls)
        if name in truth:
            out[name[1:]].append(m)
        else:
            for h in route[name]:
                h(m)


def _feed_light(bag, tmap: Mapping[str, str], route: Mapping[str, list], truth: set[str],
                out: dict[str, list], inputs: set[str]) -> None:
    """:func:`_feed_bag` reading only the ``inputs`` and ``truth`` topics (estimator names;
    the bag's renamed by ``tmap``), decoded by cdr's readers (rclpy where they do not apply)."""
    from pifdi_estimators.ros.cdr import BAG_READERS, read_light
    from rclpy.serialization import deserialize_message
    from .bags import read_bag, ros_class
    plan: dict[str, tuple] = {}     # bag topic -> (fast reader or None, rclpy class, handlers, truth list or None)
    wanted = {t for t in _bag_names(bag, tmap) if tmap.get(t, t) in inputs or tmap.get(t, t) in truth}
    slow = 0
    for topic, msgtype, _, data in read_bag(bag, wanted):
        step = plan.get(topic)
        if step is None:
            name = tmap.get(topic, topic)
            step = plan[topic] = (BAG_READERS.get(msgtype), ros_class(msgtype), route.get(name, ()),
                                  out[name[1:]] if name in truth else None)
        read, cls, handlers, sink = step
        m = read_light(read, data) if read is not None else None
        if m is None:
            slow += 1
            m = deserialize_message(data, cls)
        if sink is not None:
            sink.append(m)
        else:
            for h in handlers:
                h(m)
    if slow:
        log.info("in-process replay: %d messages decoded by rclpy (no fast reader for their type, or not "
                 "little-endian CDR)", slow)


def _bag_names(bag, tmap: Mapping[str, str]) -> set[str]:
    """The bag topics that could be renamed to an estimator input or a truth topic: every
    ``tmap`` source and the graph's own names (no second open of the bag to list them)."""
    from .bags import GRAPH_TOPICS, INPUT_TYPES
    return set(tmap) | set(GRAPH_TOPICS) | set(INPUT_TYPES)


# ------------------------------------------------------------------ table
def results(msgs, params, run_info: Mapping[str, Any], title: str) -> tuple[dict, str]:
    """(metrics, text): the Case 1 table when the bag has the truth and phases, else a summary
    of the declaration (:func:`summary`). Both carry ``declaration_time_s`` and
    ``declared_motor`` (the first status with ``detected``); the table's ``isolated_motor``
    is the isolation at the end, as the live run reports it."""
    from pifdi_estimators.pipeline import FdiConfig
    from .recording import build_record
    from ..experiments.case1_metrics import case1_metrics, results_table
    cfg = FdiConfig.from_params(params)
    rec, info = build_record(msgs, cfg)
    phases = {k: tuple(v) for k, v in (run_info.get("phases") or {}).items()}
    declared = dict(declaration_time_s=float(rec["declaration_time_s"]), declared_motor=int(rec["declared_motor"]))
    try:
        if not phases or not math.isfinite(info["fault_t_s"]):
            raise ValueError("no truth / phases in the bag")
        m = case1_metrics(rec, phases=phases, fault_t_s=info["fault_t_s"], fault_motor=info["fault_motor"],
                          fault_fraction=info["fault_fraction"], threshold_n_m=rec["threshold_n_m"],
                          arm_time_s=cfg.detector.arm_time_s)
        m.update(samples=info["samples"], case1_table=True, **declared)
        return m, results_table(m, title)
    except (ValueError, IndexError, KeyError) as exc:
        return summary(msgs, rec, info, title, str(exc), declared)


def summary(msgs, rec, info, title: str, why: str, declared: Mapping[str, Any]) -> tuple[dict, str]:
    """(metrics, line) without the Case 1 truth: the detection is the declaration (its time,
    motor and kind), the severity that 1 s after it with the motor and kind reported then
    (None, printed n/a, when not reached or not finite); ``motor_at_end`` is the last status' motor."""
    from .log_report import build_report, fmt_percent
    d = build_report(msgs)["declaration"]
    sev = (d["severity"][-1] if d is not None else
           {"fraction": None, "n": None, "after_s": 1.0, "motor": None, "kind": None})
    m = dict(samples=info["samples"], detection_time_s=declared["declaration_time_s"],
             isolated_motor=declared["declared_motor"], declared_kind=d["kind"] if d is not None else None,
             severity_fraction=sev["fraction"], severity_n=sev["n"], severity_reported_after_s=sev["after_s"],
             severity_motor=sev["motor"], severity_kind=sev["kind"],
             motor_at_end=int(rec["detected_motor"]), case1_table=False, **declared)
    det = (f"declared at {d['t_s']:.3f} s, motor {d['motor']}, {d['kind']}, severity at +{sev['after_s']:g} s "
           f"{fmt_percent(sev['fraction'])}" if d is not None else "no declaration")
    return m, (f"{title}: {info['samples']} samples, max residual "
               f"{float(np.nanmax(rec['residual_norm_n_m'])):.3f} N m, {det} ({why})")


# ------------------------------------------------------------------ through the graph
ESTIMATOR_OUTPUTS = ("disturbance", "wind_moment", "air_data", "fault_status")   # topics the graph makes itself


def graph_links(params: Mapping[str, Any], available=None,
                fdi_process: str = "separate") -> tuple[tuple[str, int, int], ...]:
    """(topic, publishers, subscribers) of every link of the replay graph for these parameters:
    the bag inputs as the estimator nodes subscribe them (their own ``input_topics``:
    ``command_source`` picks /cmd_wrench or /motor_commands, the isolator reads
    /motor_commands too, /battery with ``thrust_curve.reference_voltage_v``), then the
    estimators' outputs (the next node and the replay's recorder; /fault_status: the bag
    player's lockstep). With ``available`` (the topics the player plays), an input it does
    not play is left out (no publisher to wait for). ``fdi_process`` single: one process
    reads each input once and /disturbance, /wind_moment only go to the recorder."""
    from pifdi_estimators.nodes import dob_node, fault_isolator_node, wind_ekf_node
    from pifdi_estimators.ros.parameters import edge_defaults
    opts = edge_defaults()
    opts.update({k: v for k, v in params.items() if k in opts})
    subs: dict[str, int] = {}
    for mod in (wind_ekf_node, dob_node, fault_isolator_node):
        for topic in mod.input_topics(opts):
            if topic not in ESTIMATOR_OUTPUTS:
                subs["/" + topic] = subs.get("/" + topic, 0) + 1
    inner = 2
    if fdi_process == "single":
        subs, inner = dict.fromkeys(subs, 1), 1
    elif fdi_process != "separate":
        raise ValueError(f"fdi_process must be separate or single, got {fdi_process!r}")
    inputs = tuple((t, 1, n) for t, n in subs.items() if available is None or t in available)
    return inputs + (("/disturbance", 1, inner), ("/wind_moment", 1, inner), ("/fault_status", 1, 2))


def missing_inputs(links, available, tmap: Mapping[str, str]) -> tuple[list[str], list[str]]:
    """(required, optional): the estimators' input topics of ``links`` that the bag (topics
    ``available``, renamed by ``tmap``) lacks; required are the IMU, odometry and command
    topics, optional the held side inputs (/battery: the thrust scale stays 1 without it)."""
    from .bags import INPUT_TOPICS
    have = {tmap.get(t, t) for t in available}
    lacking = [t for t, _, _ in links if t not in have and t.lstrip("/") not in ESTIMATOR_OUTPUTS]
    return [t for t in lacking if t in INPUT_TOPICS], [t for t in lacking if t not in INPUT_TOPICS]


class GraphReplay:
    """The estimator nodes + the bag player as processes; the orchestrator's recorder."""

    def __init__(self, args, params_file: Path, player_file: Path, links):
        self.args, self.params_file, self.player_file = args, params_file, player_file
        # (topic, publishers, subscribers) of the graph (graph_links(), bag names) as named in --namespace
        from .namespace import graph_topic
        self.links = tuple((graph_topic(t, args.namespace), p, n) for t, p, n in links)
        from .orchestrator import GRAPH_NODES
        # the orchestrator's graph for --fdi-process without its simulator: (node name, console script)
        self.estimators = tuple((name, script) for name, script, _ in GRAPH_NODES[args.fdi_process]
                                if name != "simulator")
        self.children = []

    def run(self, n_expected: int) -> dict[str, dict[int, Any]]:
        from .orchestrator import NodeFailed, stop_children
        from ..config_paths import default_param_files
        files = [str(p) for p in default_param_files()] + [str(self.params_file)]
        env = self._environment()
        node, watch, ex = self._init_ros()
        try:
            client = self._start_children(node, files, env)
            self._wait_connected(node, watch, ex, client)
            self._play(node, ex, client, n_expected)
            stop_children(self.children)
            return node.decode()
        except NodeFailed as exc:
            sys.stderr.write(f"{exc}\n{exc.child.tail()}\n")
            raise
        finally:
            stop_children(self.children)
            from .recording import finish_ros
            finish_ros(node, log)

    def _environment(self) -> dict:
        """The children's environment (private domain, localhost discovery); also set in this process."""
        a = self.args
        domain = a.domain_id        # checked, and the environment's or the pid's filled in, by _inputs
        env = dict(os.environ)
        env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1",
                   RCUTILS_COLORIZED_OUTPUT="0", RCUTILS_LOGGING_BUFFERED_STREAM="0")
        os.environ.update(ROS_DOMAIN_ID=env["ROS_DOMAIN_ID"], ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        from .dds import discovery_profile
        log.info("graph replay on ROS_DOMAIN_ID=%s; %s", env["ROS_DOMAIN_ID"], discovery_profile(env))
        return env

    def _init_ros(self):
        """rclpy, the recorder of the estimators' outputs, its writer-match watch and its executor."""
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        from pifdi_estimators.ros.runner import make_executor
        from .recording import GraphRecorder, WriterMatchWatch
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        node = GraphRecorder("pifdi_replay", topics=("fault_status", "fault_residual", "disturbance", "wind_moment",
                                                      "wind_velocity"), namespace=self.args.namespace)
        watch = WriterMatchWatch(node, [name for name, _ in self.estimators] + ["bag_player"], self.args.namespace)
        ex = make_executor()
        ex.add_node(node)
        return node, watch, ex

    def _start_children(self, node, files, env):
        """Start the estimators and the bag player; the client of the player's ~/start."""
        from std_srvs.srv import Trigger
        from .orchestrator import Child, node_command
        a = self.args
        log.info("estimator processes: %s", ", ".join(f"{name} ({script})" for name, script in self.estimators))
        for name, script in self.estimators:
            cmd = node_command(script, name, True, files, [], [], a.namespace)
            self.children.append(Child(name, script, cmd, env, a.node_output))
        cmd = node_command("pifdi-bag-player", "bag_player", False, files + [str(self.player_file)], [], [],
                           a.namespace)
        self.children.append(Child("bag_player", "pifdi-bag-player", cmd, env, a.node_output))
        return node.create_client(Trigger, "bag_player/start")       # in the graph's namespace

    def _check(self) -> bool:
        """Raise NodeFailed for a child that died; True when the bag player exited 0."""
        from .orchestrator import NodeFailed, describe_exit
        done = False
        for ch in self.children:
            code = ch.poll()
            if code is None:
                continue
            if code == 0 and ch.name == "bag_player":
                done = True
                continue
            raise NodeFailed(ch, describe_exit(code))
        return done

    def _wait_connected(self, node, watch, ex, client) -> None:
        """Wait (60 s at most) until every link of the graph is matched and the player's ~/start is ready."""
        t_end = time.monotonic() + 60
        links = self.links
        # the graph's own readers per topic (the writers must match these; others, for a while)
        required = {t: s for t, _, s in links}

        def missing():
            # the readers this node sees, then every writer's own matched count (/diagnostics)
            return (node.unmatched() + [t for t, p, s in links
                                        if node.count_publishers(t) < p or node.count_subscribers(t) < s]
                    or watch.unmatched(required))
        while missing() or not client.service_is_ready():
            self._check()
            if time.monotonic() > t_end:
                raise TimeoutError(f"replay graph not connected: {missing()}")
            ex.spin_once(timeout_sec=0.05)
        watch.wait_for_the_rest(lambda: ex.spin_once(timeout_sec=0.05), self._check, log)

    def _play(self, node, ex, client, n_expected: int) -> None:
        """Start the player, spin until it exits 0, then (5 s at most) until every output is complete."""
        from std_srvs.srv import Trigger
        fut = client.call_async(Trigger.Request())
        while not fut.done():
            self._check()
            ex.spin_once(timeout_sec=0.05)
        t0 = time.monotonic()
        while not self._check():
            ex.spin_once(timeout_sec=0.05)
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end and any(node.count(t) < n_expected for t in node.raw):
            ex.spin_once(timeout_sec=0.05)
        self.wall_s = time.monotonic() - t0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pifdi-replay", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", help="rosbag2 bag directory (MCAP or sqlite3), or a single .mcap file; a truncated "
                                "MCAP (a killed recording) is read up to its last complete chunk")
    ap.add_argument("--in-process", action="store_true", help="analyse the bag in this process, without DDS")
    ap.add_argument("--map", action="append", default=[], metavar="FROM:=TO",
                    help="rename a bag topic to an estimator input, e.g. --map /mavros/imu/data:=/imu (repeatable)")
    ap.add_argument("--params", action="append", default=[], metavar="FILE", help="extra params file (repeatable)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="parameter of the estimators, e.g. --set input_frame=flu_enu --set input_qos.imu=best_effort")
    ap.add_argument("--player-qos", choices=("reliable", "best_effort"), default="reliable",
                    help="QoS the bag player publishes with (default reliable)")
    ap.add_argument("--json", metavar="PATH", help="also write the results (and the log report) as JSON")
    ap.add_argument("--fault-time", type=float, default=None, metavar="T",
                    help="the fault's time in the bag's (the log's) time [s]: declarations before it are false "
                         "alarms, the latency is counted from it")
    ap.add_argument("--fault-motor", type=int, default=None, metavar="N",
                    help="the faulty motor (1-based, the autopilot's numbering), checked against the declaration")
    ap.add_argument("--png", metavar="PATH", help="write a figure: residual norm, threshold, declaration, fault "
                                                 "time and the log's events")
    ap.add_argument("--event-window", type=float, default=None, metavar="S",
                    help="mark the log events within S seconds of the declaration (default 2)")
    ap.add_argument("--domain-id", type=int, default=None, metavar="N",
                    help="graph replay: ROS_DOMAIN_ID (default: the environment's when set, else one from the pid)")
    ap.add_argument("--lockstep-window", default="auto", metavar="N",
                    help="graph replay: IMU samples in flight before the player waits for a fault_status (auto: "
                         f"{AUTO_LOCKSTEP_WINDOW}, or 1 when the wind EKF takes fault_status back with "
                         "wind_ekf.measurement body_3d; 1: one at a time)")
    ap.add_argument("--fdi-process", choices=("separate", "single"), default="separate",
                    help="graph replay: the estimator stages as three nodes (separate, default) or in one process "
                         "(single: pifdi-fdi)")
    from .namespace import add_namespace_argument
    add_namespace_argument(ap, "the replay graph's nodes (the bag's /imu is played on NS/imu)")
    ap.add_argument("--node-output", choices=("all", "warn", "none"), default="warn")
    ap.add_argument("-q", "--quiet", action="store_true")
    return ap


class _ExitCode(Exception):
    """A replay step failed (already logged): :func:`main` returns ``code``."""

    def __init__(self, code: int):
        super().__init__(code)
        self.code = code


def main(argv=None) -> int:
    from .bags import bag_run_info
    a = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING if a.quiet else logging.INFO, stream=sys.stderr,
                        format="[%(levelname)s] [replay]: %(message)s")
    try:
        tmap, sets, params = _inputs(a)
        run_info = bag_run_info(a.bag)
        name = run_info.get("scenario", Path(a.bag).name)
        t0 = time.monotonic()
        if a.in_process:
            mode, msgs, lost = "in-process replay", _replay_in_process(a, params, tmap, sets), None
        else:
            mode, (msgs, lost) = "ROS 2 graph replay", _replay_through_graph(a, params, tmap)
    except _ExitCode as exc:
        return exc.code
    wall = time.monotonic() - t0
    title = f"{name} ({mode} of {Path(a.bag).name})"
    m, text = results(msgs, params, run_info, title)
    text = _log_output(a, msgs, m, text, title)
    _write_results(a, m, text, mode, wall, lost)
    return 0


def _inputs(a) -> tuple[dict, dict, dict]:
    """(topic map, --set overrides, merged parameters) of the command line; _ExitCode(2), after
    one error line, for a path that is not a readable bag (bags.BagError: missing, empty,
    random bytes, truncated before its first complete chunk, a directory without a bag), a bad
    option, or a bag without the inputs the estimators read or with one of another type."""
    from .bags import bag_topics, parse_topic_map

    def fail(msg, *args):
        log.error(msg, *args)
        raise _ExitCode(2)
    try:
        topics = bag_topics(a.bag)     # a truncated MCAP: read up to its last complete chunk, with a warning
        tmap = parse_topic_map(a.map)
        sets = parse_sets(a.set)
        params = replay_params(a.bag, a.params, sets)
        if not a.in_process:
            from .orchestrator import run_domain_id
            a.domain_id = run_domain_id(a.domain_id)
    except (ValueError, FileNotFoundError) as exc:
        fail("%s", exc)
    if a.fault_time is not None and not math.isfinite(a.fault_time):
        fail("--fault-time must be a finite time [s], got %s", a.fault_time)
    if a.fault_motor is not None and (a.fault_time is None or a.fault_motor < 1):
        fail("--fault-motor N (N >= 1) goes with --fault-time T, got --fault-motor %s%s", a.fault_motor,
             "" if a.fault_time is not None else " without --fault-time")
    if a.event_window is not None and not a.event_window >= 0:
        fail("--event-window must be >= 0 s, got %s", a.event_window)
    problem = input_topics_problem(params, topics, tmap)
    if problem:
        fail("%s", problem)
    problem = input_rate_problem(params, _lock_stamps(a.bag, {v: k for k, v in tmap.items()}.get("/imu", "/imu")))
    if problem:
        fail("%s", problem)
    return tmap, sets, params


def input_topics_problem(params: Mapping[str, Any], topics: Mapping[str, str], tmap: Mapping[str, str]) -> str | None:
    """The bag's topics ({topic: type}, renamed by ``tmap``) against the inputs the estimators
    read with these ``params`` (:func:`graph_links`): "topic /odom missing: ..." or "/imu is
    geometry_msgs/msg/WrenchStamped, expected sensor_msgs/msg/Imu" (every one named), else
    None; a missing optional input (/battery) is only logged."""
    links = graph_links(params)
    lacking, optional = missing_inputs(links, topics, tmap)
    if optional:
        log.warning("the bag has no %s: the estimators run without it", ", ".join(optional))
    if lacking:
        return (f"topic{'s' if len(lacking) > 1 else ''} {', '.join(lacking)} missing: the bag has no "
                f"{', '.join(lacking)}, which the estimators read with command_source="
                f"{params.get('command_source', 'wrench')} (bag topics: {', '.join(sorted(topics))}; "
                "--map FROM:=TO renames one)")
    wrong = wrong_types(links, topics, tmap)
    return "; ".join(wrong) if wrong else None


def wrong_types(links, topics: Mapping[str, str], tmap: Mapping[str, str]) -> list[str]:
    """"/imu is geometry_msgs/msg/WrenchStamped, expected sensor_msgs/msg/Imu" for each input
    of ``links`` that the bag (``topics`` {topic: type}, renamed by ``tmap``) holds with
    another type than the estimator nodes subscribe it with (bags.INPUT_TYPES)."""
    from .bags import INPUT_TYPES
    have = {tmap.get(t, t): (t, mt) for t, mt in topics.items()}
    out = []
    for t, _, _ in links:
        if t in have and t in INPUT_TYPES and have[t][1] != INPUT_TYPES[t]:
            src, mt = have[t]
            out.append(f"{t if src == t else f'{src} (as {t})'} is {mt}, expected {INPUT_TYPES[t]}")
    return out


def input_rate_problem(params: Mapping[str, Any], imu_stamps_ns) -> str | None:
    """The estimators' time constants against the bag's real IMU rate (the median interval of
    its stamps): the error FdiConfig gives for that rate (a dob.tau_s shorter than one sample,
    a wind bandwidth above Nyquist), else None; a ``fdi.rate_hz`` off the real rate by more than
    ``rate_tolerance`` is only logged (dt comes from the stamps)."""
    from pifdi_estimators.config import FdiConfig
    from pifdi_estimators.params import ParameterError
    if len(imu_stamps_ns) < 3:
        return None
    dt = float(np.median(np.diff(np.asarray(imu_stamps_ns, dtype=np.int64)))) * 1e-9
    if dt <= 0:
        return None
    rate = 1.0 / dt
    set_rate = float(params.get("fdi.rate_hz", 500.0))
    if abs(set_rate - rate) > float(params.get("rate_tolerance", 0.25)) * rate:
        log.warning("fdi.rate_hz is %g Hz but the bag's IMU runs at %.3g Hz (set fdi.rate_hz %.4g)", set_rate, rate,
                    rate)
    try:
        FdiConfig.from_params({**params, "fdi.rate_hz": rate})
    except ParameterError as exc:
        return f"the bag's IMU runs at {rate:.4g} Hz: {exc}"
    return None


def _log_output(a, msgs, m: dict, text: str, title: str) -> str:
    """The log report (:mod:`.log_report`) into ``m["log_report"]``, the PNG with ``--png``; the
    text to print: the report's block for a bag without the Case 1 truth (a flight log), the
    table followed by the block with ``--fault-time``, else the table alone."""
    from . import log_report
    from .bags import bag_run_info, bag_topics, decode_bag
    events = decode_bag(a.bag, ["/log_events"]).get("/log_events", []) if "/log_events" in bag_topics(a.bag) else []
    window = log_report.EVENT_WINDOW_S if a.event_window is None else a.event_window
    injections = (bag_run_info(a.bag).get("source") or {}).get("injections") or []     # pifdi-import's
    rep = log_report.build_report(msgs, events, fault_time_s=a.fault_time, fault_motor=a.fault_motor,
                                  window_s=window, injections=injections)
    m["log_report"] = rep
    if a.png:
        log.info("figure: %s", log_report.write_png(a.png, msgs, rep, title))
    block = log_report.report_text(rep, title)
    if not m.get("case1_table"):
        return block
    return text + "\n\n" + block if a.fault_time is not None else text


def _replay_in_process(a, params, tmap, sets) -> dict[str, dict[int, Any]]:
    """The bag through the estimator classes; _ExitCode(2) on bad edge options. The edge options
    come from the merged parameters (config, the bag's, ``--params``, ``--set``), as the graph's."""
    edge = edge_options(params)
    edge.update({k: v for k, v in sets.items() if "." not in k or k.startswith(("input_qos.", "thrust_curve."))})
    from pifdi_estimators.params import ParameterError
    try:
        return analyse_bag(a.bag, params, tmap, edge)
    except ParameterError as exc:
        log.error("%s", exc)
        raise _ExitCode(2) from None


def _replay_through_graph(a, params, tmap) -> tuple[dict[str, dict[int, Any]], dict[str, list[float]]]:
    """The bag through the node graph: (outputs plus the bag's truth topics, lost samples per output)."""
    from .bags import INPUT_TOPICS, bag_topics, decode_bag
    from .orchestrator import EXIT_INTERRUPTED, NodeFailed, install_stop_signals
    from .recording import index_by_stamp
    available = bag_topics(a.bag)
    inv = {v: k for k, v in tmap.items()}
    wanted = list(INPUT_TOPICS) + [t for t, _, _ in graph_links(params) if t not in INPUT_TOPICS
                                   and t.lstrip("/") not in ESTIMATOR_OUTPUTS]
    play = [inv.get(t, t) for t in wanted if inv.get(t, t) in available]
    links = graph_links(params, {tmap.get(t, t) for t in play}, a.fdi_process)
    try:
        window = lockstep_window(params, a.lockstep_window)
    except ValueError as exc:
        log.error("%s", exc)
        raise _ExitCode(2) from None
    log.info("lockstep window: %d sample%s in flight", window, "" if window == 1 else "s")
    params_file, player_file = _write_run_files(a, params, tmap, play, window)
    lock_stamps = _lock_stamps(a.bag, inv.get("/imu", "/imu"))
    n_expected = len(lock_stamps)
    install_stop_signals()     # Ctrl-C / SIGTERM: GraphReplay.run's finally stops the nodes, exit 130
    try:
        msgs = GraphReplay(a, params_file, player_file, links).run(n_expected)
    except (NodeFailed, TimeoutError) as exc:
        log.error("%s", exc)
        raise _ExitCode(2 if isinstance(exc, NodeFailed) and exc.child.poll() == 2 else 1) from None
    except KeyboardInterrupt:
        log.warning("interrupted; the nodes are stopped")
        raise _ExitCode(EXIT_INTERRUPTED) from None
    finally:
        shutil.rmtree(params_file.parent, ignore_errors=True)     # the run's two params files
    lost = _report_lost(msgs, lock_stamps)
    truth = [t for t in available if t.startswith("/truth/") or t == "/attitude_setpoint"]
    for t, lst in decode_bag(a.bag, truth).items():
        msgs[t[1:]] = index_by_stamp(t, lst)
    return msgs, lost


def _write_run_files(a, params, tmap, play, window: int = 1) -> tuple[Path, Path]:
    """(estimators' params file, bag player's params file), in a new temporary directory."""
    tmp = Path(tempfile.mkdtemp(prefix="pifdi-replay-"))
    pf = write_params_file(tmp / "params.yaml", params)
    import yaml
    (tmp / "player.yaml").write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "bag": str(Path(a.bag).resolve()), "topics": play,
        "topic_map": [f"{k}:={v}" for k, v in tmap.items()] or [""], "qos": a.player_qos,
        "lockstep_window": int(window), "start_settle_s": 0.0}}}))   # _wait_connected checks every link first
    return pf, tmp / "player.yaml"


def _write_results(a, m: dict, text: str, mode: str, wall: float, lost) -> None:
    """Print the table (or summary) and the timing line; write the JSON with ``--json``."""
    from ..experiments.case1_metrics import write_json
    m.update(mode=mode, wall_time_s=wall, bag=str(a.bag))
    if not a.in_process:
        m.update(lost=lost)
    print(text)
    print(f"\n{mode}: {m.get('samples')} fault_status samples in {wall:.1f} s wall")
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        write_json(a.json, m)


def _lock_stamps(bag, topic) -> list[int]:
    """Header stamps [ns] of the bag's lockstep topic (the samples the graph must answer),
    read from the CDR bytes (bags.cdr_stamp_ns: the header's stamp comes first)."""
    from .bags import cdr_stamp_ns, read_bag
    return [cdr_stamp_ns(data) for _, _, _, data in read_bag(bag, [topic])]


def _report_lost(msgs, stamps) -> dict[str, list[float]]:
    """{topic: sample times [s] of the bag with no message on that output}; logged as warnings."""
    lost = {}
    for t, d in msgs.items():
        gone = [k * 1e-9 for k in stamps if k not in d]
        if gone:
            lost[t] = gone
            shown = ", ".join(f"{x:.4f}" for x in gone[:5]) + (" ..." if len(gone) > 5 else "")
            log.warning("%s: no message for %d of %d samples (t = %s s)", t, len(gone), len(stamps), shown)
    return lost


def cli() -> None:
    """The ``pifdi-replay`` entry point: :func:`main`, then exit at once (recording.exit_now)."""
    code = main()
    from .recording import exit_now
    exit_now(code)


if __name__ == "__main__":
    cli()
