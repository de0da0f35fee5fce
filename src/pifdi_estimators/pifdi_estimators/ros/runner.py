"""Running a pifdi node: the estimator nodes' common parts (:class:`Estimator`, the node's
logic without rclpy's Node, and :class:`EstimatorNodeBase`, its rclpy side), the executor,
and :func:`run_node`: init, construct, spin, clean shutdown, exit code (a
:class:`ParameterError` while building the node is logged FATAL and gives exit code 2),
``--help`` with the parameters the node declares.
"""
from __future__ import annotations

import sys
from typing import Any, Callable, Mapping, Sequence

from .conversions import header, stamp_from_ns, vec_to_msg, wrench_stamped
from .diagnostics import (OnMatch, ThrottledLog, diagnostic_status, outputs_message, outputs_status,
                          publishers_status)
from .live import LiveParameters
from .parameters import start_recording_declarations, stop_recording_declarations
from .qos import WRITER_DEPTH, data_qos, input_qos, qos_param
from .sync import InputFrontEnd

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_PARAMETER = 2


def _ros_type(param) -> str:
    """The schema type name of an rclpy Parameter's type (``double``, ``int``, ...)."""
    name = param.type_.name.lower()
    return {"integer": "int"}.get(name, name)


class EstimatorNodeBase:
    """Mixin for the three estimator nodes (listed before ``Node``): declares the edge
    parameters, subscribes every input of ``self.est`` (an estimator object with
    ``inputs``, ``outputs``, ``front`` and ``timer_messages``) with its QoS, publishes its
    outputs and /diagnostics (with the input publishers and the live parameters), and
    sets the live parameters through the core (:mod:`.live`; everything else refused with
    the reason)."""

    live: LiveParameters | None = None

    def setup_edge(self, est, opts) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType
        self.est = est
        self.DiagnosticArray = DiagnosticArray
        # a writer's match is reported at once (not at the next diagnostics period): a harness
        # waiting for the graph's writers to match starts sooner
        events = OnMatch(self, self._until_shutdown(self._publish_outputs)).events
        self.pubs = {name: self.create_publisher(typ, topic, data_qos(WRITER_DEPTH), event_callbacks=events)
                     for name, (topic, typ) in est.outputs.items()}
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10, event_callbacks=events)
        est.emit = lambda name, msg: self.pubs[name].publish(msg)
        from . import cdr
        pubs = self.pubs
        est.emit_wrench = lambda name, ns, frame, torque, force=(0.0, 0.0, 0.0): pubs[name].publish(
            cdr.wrench_stamped_bytes(ns, frame, force, torque))
        est.emit_vector3 = lambda name, ns, frame, v: pubs[name].publish(cdr.vector3_stamped_bytes(ns, frame, v))
        self.input_topics: list[str] = []
        for key, (topic, typ) in est.input_types.items():
            qos = input_qos(opts[qos_param(topic)])
            if cdr.reader_for(typ) is not None:     # read from the CDR bytes (see cdr: rclpy's conversion costs more)
                cb = cdr.raw_callback(typ, est.handler(key))
                sub = self.create_subscription(typ, topic, self._until_shutdown(cb), qos, raw=True)
            else:
                sub = self.create_subscription(typ, topic, self._until_shutdown(est.handler(key)), qos)
            est.front.set_topic(key, sub.topic_name)
            self.input_topics.append(sub.topic_name)
        self._extra_publishers: dict[str, int] = {}
        self.live = LiveParameters(self.get_name(), est.live_parameters,
                                   {n: self.get_parameter(n).value for n in est.live_parameters},
                                   est.tune, self.get_logger())
        self.create_timer(float(opts["diagnostic_period_s"]), self._until_shutdown(self._publish_diagnostics),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _until_shutdown(self, callback: Callable) -> Callable:
        """``callback`` that, once the context is shut down (a SIGTERM or Ctrl-C arriving
        while it runs: "publisher's context is invalid"), returns quietly instead of
        raising into the executor (which logged it FATAL with a traceback, exit code 1)."""
        context = self.context

        def guarded(*args):
            try:
                return callback(*args)
            except Exception:
                if context.ok():
                    raise
        return guarded

    def _publish_outputs(self) -> None:
        """A writer (an output or /diagnostics) matched or lost a reader: the outputs status alone."""
        self.pub_diag.publish(outputs_message(self, self.pubs.values(), self.est.hardware_id, self.DiagnosticArray))

    def publish_diagnostics(self) -> None:
        self._until_shutdown(self._publish_diagnostics)()

    def _publish_diagnostics(self) -> None:
        import time
        now = time.monotonic()
        for name, msg in self.est.timer_messages(now):
            self.pubs[name].publish(msg)
        hw = self.est.hardware_id
        arr = self.DiagnosticArray(status=self.est.diagnostics(now)
                                   + [outputs_status(self.get_name(), self.pubs.values(), hw),
                                      self.input_publishers_status(), self.live.status(hw)])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)

    def input_publishers_status(self):
        """"<node>: input publishers" (:func:`publishers_status`): the publisher count of
        every input topic, WARN naming a topic with more than one and its publishers'
        nodes (a second publisher is logged once, when its count changes)."""
        counts = {t: self.count_publishers(t) for t in self.input_topics}
        names = {}
        for t, n in counts.items():
            if n > 1:
                names[t] = [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                            for i in self.get_publishers_info_by_topic(t)]
                if self._extra_publishers.get(t) != n:
                    self.get_logger().warning(f"{t} has {n} publishers, expected 1: {', '.join(names[t])}")
        self._extra_publishers = {t: n for t, n in counts.items() if n > 1}
        return publishers_status(self.get_name(), counts, names, self.est.hardware_id)

    # ------------------------------------------------------------------ ros2 param set
    def set_parameters_atomically(self, parameter_list):
        """rclpy's, after the schema and the core: a live parameter is checked (type,
        range), set through the core (``est.tune``) and then stored; anything else is
        refused with the reason (:class:`.live.LiveParameters`)."""
        from rcl_interfaces.msg import SetParametersResult
        live = self.live
        if live is None:              # still declaring
            return super().set_parameters_atomically(parameter_list)
        why = next((r for p in parameter_list if (r := live.refusal(p.name, p.value, _ros_type(p)))), None)
        changes = {p.name: p.value for p in parameter_list if p.name in live.names}
        old = {n: live.values[n] for n in changes}
        if why is None and changes:
            why = live.apply(changes)
        if why is not None:
            self.get_logger().warning(f"parameter change refused: {why}")
            return SetParametersResult(successful=False, reason=why)
        result = super().set_parameters_atomically(parameter_list)
        if not result.successful and changes:
            live.apply(old)           # rclpy refused after the core took it: back to the old values
        return result

    def set_parameters(self, parameter_list):
        """One :meth:`set_parameters_atomically` per parameter (rclpy's order)."""
        return [self.set_parameters_atomically([p]) for p in parameter_list]


class Estimator:
    """An estimator node's logic without rclpy's Node: the edge (:class:`InputFrontEnd`),
    one core stage and its output messages. The node wraps it (:class:`EstimatorNodeBase`);
    the in-process bag analysis (pifdi_sim.graph.replay) chains the three directly.

    Subclasses set ``input_types`` {key: (topic, msg type)}, ``outputs`` {name: (topic,
    type)}, ``extractors`` {key: msg -> arrays}, optionally ``side_inputs`` {key: input}
    (inputs held, not paired), ``quantities`` {key: the quantity of each extracted array, for
    its ``input_limits.*``} and ``frames`` {key: ``body`` | ``world`` | (header, child)} (see
    :class:`InputFrontEnd`), and implement ``step(ns, values)``."""

    node_name = "estimator"

    def __init__(self, opts: Mapping[str, Any], log, rate_hz: float, node_name: str | None = None):
        self.node_name = node_name or self.node_name
        self.opts = dict(opts)
        self.log = log if isinstance(log, ThrottledLog) else ThrottledLog(log)
        self.hardware_id = str(self.opts.get("hardware_id", "pifdi_multirotor"))
        self.emit: Callable[[str, Any], None] = lambda name, msg: None
        self.front = InputFrontEnd({k: (t, self.extractors[k]) for k, (t, _) in self.input_types.items()},
                                   self._on_set, self.reset, self.opts, rate_hz, self.log,
                                   side=getattr(self, "side_inputs", None),
                                   quantities=getattr(self, "quantities", None), frames=getattr(self, "frames", None))

    def handler(self, key: str):
        push = self.front.push
        return lambda msg: push(key, msg)

    def emit_wrench(self, name: str, ns: int, frame_id: str, torque, force=(0.0, 0.0, 0.0)) -> None:
        """Emit a WrenchStamped output (the node publishes it as packed CDR, see cdr)."""
        self.emit(name, wrench_stamped(header(stamp_from_ns(ns), frame_id), torque, force))

    def emit_vector3(self, name: str, ns: int, frame_id: str, v) -> None:
        """Emit a Vector3Stamped output (the node publishes it as packed CDR, see cdr)."""
        from geometry_msgs.msg import Vector3Stamped
        m = Vector3Stamped(header=header(stamp_from_ns(ns), frame_id))
        vec_to_msg(v, m.vector)
        self.emit(name, m)

    def _on_set(self, ns: int, values: dict) -> None:
        from pifdi_estimators._checks import InputError
        try:
            self.step(ns, values)
        except InputError as exc:
            self.log.warn("core", f"input rejected by the core at t={ns * 1e-9:.4f} s: {exc}")

    #: the live parameters (``live`` in the schema) this node's core takes while it runs
    live_parameters: tuple[str, ...] = ("stale_timeout_s",)

    def tune(self, changes: Mapping[str, Any]) -> None:
        """Set live parameters ``changes`` {name: value} (checked against the schema), in
        force from the next sample; a bad value raises ValueError and changes nothing."""
        if "stale_timeout_s" in changes:
            self.front.set_stale_timeout(changes["stale_timeout_s"])

    def reset(self) -> None:
        raise NotImplementedError

    def step(self, ns: int, values: dict) -> None:
        raise NotImplementedError

    def timer_messages(self, now: float) -> list:
        return []

    def diagnostics(self, now: float) -> list:
        return [diagnostic_status(level, f"{self.node_name}: input {topic}", msg, kv, self.hardware_id)
                for level, topic, msg, kv in self.front.input_levels(now)]


def make_executor():
    """The executor of every pifdi node: rclpy's C++ EventsExecutor (several times less
    overhead per message than the Python SingleThreadedExecutor, which matters at 500 Hz),
    or the SingleThreadedExecutor with ``PIFDI_EXECUTOR=single``."""
    import os
    if os.environ.get("PIFDI_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:   # older rclpy
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def _user_args(args: Sequence[str]) -> list[str]:
    """The command-line arguments before ``--ros-args`` (program name excluded)."""
    user = list(args[1:])
    return user[:user.index("--ros-args")] if "--ros-args" in user else user


def _ros_args(args: Sequence[str]) -> list[str]:
    return list(args[:1]) + (list(args[list(args).index("--ros-args"):]) if "--ros-args" in args else [])


def _fmt_value(v: Any) -> str:
    if isinstance(v, str):
        return repr(v)
    if hasattr(v, "tolist"):
        v = v.tolist()
    return str(list(v)) if isinstance(v, (list, tuple)) else str(v)


def print_node_help(node_name: str, factory: Callable[[], Any], args: Sequence[str], out=None) -> int:
    """``--help`` of a node command: its module docstring, then every parameter it declares
    (name, the value this command line gives it, description with unit) and its topics.

    The list is the node's own: the node is built (with discovery off, so it never appears
    on anyone's graph) and its declarations are recorded; nothing is spun. A node that
    refuses its parameters (the bag player without ``bag``) still lists those it declared."""
    import os
    import rclpy
    from rclpy.logging import LoggingSeverity, set_logger_level
    out = sys.stdout if out is None else out
    prog = os.path.basename(args[0]) if args else node_name
    module = sys.modules.get(getattr(factory, "__module__", ""))
    doc = (module.__doc__ or "").strip() if module is not None else ""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
    declared = start_recording_declarations()
    node, refused = None, None
    try:
        rclpy.init(args=_ros_args(args))
        set_logger_level(node_name, LoggingSeverity.ERROR)
        try:
            node = factory()
        except Exception as exc:      # the parameters given (or their absence) were refused
            refused = str(exc)
        record = list(declared)
        topics = []
        if node is not None:
            for kind, ents in (("subscribes", node.subscriptions), ("publishes", node.publishers)):
                for e in ents:
                    if e.topic_name in ("/parameter_events", "/rosout"):
                        continue          # every node's
                    t = e.msg_type
                    topics.append((kind, e.topic_name, f"{t.__module__.split('.')[0]}/{t.__name__}"))
            for srv in node.services:
                if "parameter" not in srv.srv_name and "type_description" not in srv.srv_name:
                    t = srv.srv_type
                    topics.append(("service", srv.srv_name, f"{t.__module__.split('.')[0]}/{t.__name__}"))
    finally:
        stop_recording_declarations()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    w = out.write
    w(f"usage: {prog} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r FROM:=TO ...]]\n\n")
    if doc:
        w(doc + "\n\n")
    w("parameters (set with --ros-args -p NAME:=VALUE or --params-file FILE; the value shown is what this "
      "command line gives):\n")
    for name, value, desc in record:
        w(f"  {name} = {_fmt_value(value)}\n")
        if desc:
            w(f"      {desc}\n")
    if refused:
        w(f"\n(with these parameters the node does not start: {refused})\n")
    if topics:
        w("\ntopics and services:\n")
        for kind, name, typ in topics:
            w(f"  {kind:10s} {name}  [{typ}]\n")
    return EXIT_OK


def _spin_until_shutdown(node, executor) -> None:
    """spin_once in a loop (EventsExecutor.spin() of rclpy 7.1 does not dispatch here) until
    the context is shut down; an exception of a callback that the shutdown (SIGTERM, Ctrl-C)
    caused while it ran ends it cleanly, any other is raised."""
    import rclpy
    while rclpy.ok(context=node.context):
        try:
            executor.spin_once(timeout_sec=0.5)
        except Exception:
            if rclpy.ok(context=node.context):
                raise


def run_node(node_name: str, factory: Callable[[], Any], args=None,
             spin: Callable[[Any], int | None] | None = None) -> int:
    """rclpy.init, build the node, spin until shutdown, clean up; returns the exit code.

    ``factory()`` builds the node; a ParameterError (or InputError/ValueError while
    building) is logged FATAL as "parameter 'x': reason" and gives exit code 2.
    ``spin(node, executor)`` replaces ``executor.spin()`` and may return an exit code. A node
    may also set ``node.exit_code`` and call ``rclpy.shutdown()`` (or raise SystemExit).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.logging import get_logger

    from pifdi_estimators.params import ParameterError

    log = get_logger(node_name)
    args = sys.argv if args is None else args
    if any(a in ("-h", "--help") for a in _user_args(args)):
        return print_node_help(node_name, factory, args)
    try:
        rclpy.init(args=args)
    except Exception as exc:   # e.g. an unreadable --params-file
        log.fatal(f"cannot start: {exc}")
        return EXIT_PARAMETER
    node = None
    code = EXIT_OK
    try:
        try:
            node = factory()
        except ParameterError as exc:
            log.fatal(str(exc))
            return EXIT_PARAMETER
        except (ValueError, FileNotFoundError, TypeError) as exc:
            log.fatal(f"invalid configuration: {exc}")
            return EXIT_PARAMETER
        executor = make_executor()
        executor.add_node(node)
        if spin is not None:
            r = spin(node, executor)
            code = r if r is not None else getattr(node, "exit_code", EXIT_OK)
        else:
            _spin_until_shutdown(node, executor)
            code = getattr(node, "exit_code", EXIT_OK)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = getattr(node, "exit_code", EXIT_OK) if node is not None else EXIT_OK
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else EXIT_ERROR
    finally:
        if node is not None:
            try:
                node.destroy_node()
            except Exception:
                pass
        rclpy.try_shutdown()
    return int(code or 0)
