"""``pifdi-fdi``: the wind EKF, the DOB and the fault isolator in one process, one node
on one executor; offered beside the three separate nodes (pifdi-wind-ekf, pifdi-dob,
pifdi-fault-isolator), which stay the default.

Subscribes the graph's raw inputs as the three nodes do (``imu``, ``odom``,
``cmd_wrench`` or, with ``command_source: motors``, ``motor_commands``; ``motor_commands``
for the isolator; ``battery`` with ``thrust_curve.reference_voltage_v``) and publishes
the same topics and messages they publish: ``wind_velocity``, ``wind_moment``
(``air_data`` with ``wind_ekf.publish_air_data``), ``disturbance``, ``fault_residual``,
``fault_status`` and ``/diagnostics``. Inside, the very estimators the three nodes wrap
(:class:`WindEstimator`, :class:`DobEstimator`, :class:`IsolatorEstimator`) are chained as
in the graph, without DDS: the wind EKF's and the DOB's outputs go, in the same callback,
into the isolator's front end (the same pairing, plausibility checks, gaps, NO_DATA and
latched fault), and with ``wind_ekf.measurement: body_3d`` every ``fault_status`` goes
back to the wind EKF (the graph's feedback edge).

The statuses on /diagnostics keep the separate nodes' names ("wind_ekf: input /imu",
"dob: ...", "fault_isolator: fault isolation", ...); "<node>: outputs", "<node>: input
publishers" and "<node>: live parameters" carry this node's name. ``~/reset`` clears the
latched fault (as the isolator's); live tuning (``ros2 param set /fdi ...``):
``detector.threshold_n_m``, ``detector.debounce_samples``, ``detector.axis_weights``,
``stale_timeout_s`` (every stage's). The node name is ``fdi``: a simulator started by hand
needs ``status_publisher:=fdi`` to act on its statuses (pifdi-orchestrator ``--fdi-process
single`` sets it). See docs/ros_graph.md.
"""
from __future__ import annotations

import sys
from typing import Any, Callable

from rclpy.node import Node

from ..ros import cdr
from ..ros.parameters import MODEL_SECTIONS, declare_model_parameters, node_options
from ..ros.runner import Estimator, EstimatorNodeBase, run_node
from . import dob_node, fault_isolator_node, wind_ekf_node
from .dob_node import DobEstimator
from .fault_isolator_node import FaultIsolatorNode, IsolatorEstimator
from .wind_ekf_node import WindEstimator

NODE_NAME = "fdi"
EDGE = tuple(dict.fromkeys(wind_ekf_node.EDGE + fault_isolator_node.EDGE))
#: the topics the stages pass to each other (in this process: not subscribed)
INTERNAL = ("disturbance", "wind_moment", "air_data")


def input_topics(opts) -> tuple[str, ...]:
    """The raw input topics: those of the three nodes without the ones they make themselves."""
    topics = [t for mod in (wind_ekf_node, dob_node, fault_isolator_node) for t in mod.input_topics(opts)]
    return tuple(t for t in dict.fromkeys(topics) if t not in INTERNAL)


class _Fronts:
    """``front.set_topic`` of :class:`EstimatorNodeBase.setup_edge` for the chain: the
    subscription's name goes to every stage's front end that reads the topic."""

    def __init__(self, routes: dict[str, list[tuple[Estimator, str]]]):
        self.routes = routes

    def set_topic(self, topic: str, name: str) -> None:
        for est, key in self.routes[topic]:
            est.front.set_topic(key, name)


class FdiChain:
    """The three estimators wired as in the graph, in one process: the estimator object
    :class:`EstimatorNodeBase` wraps (``input_types`` keyed by topic, ``outputs``,
    ``front``, ``handler``, ``diagnostics``, ``timer_messages``, ``tune``). The node sets
    ``emit`` / ``emit_wrench`` / ``emit_vector3`` (publish); without a node they do nothing
    (``emit``) or build messages, as :class:`Estimator`'s."""

    emit_wrench = Estimator.emit_wrench
    emit_vector3 = Estimator.emit_vector3

    def __init__(self, params, opts, log):
        self.wind, self.dob, self.iso = (WindEstimator(params, opts, log), DobEstimator(params, opts, log),
                                         IsolatorEstimator(params, opts, log))
        self.stages = (self.wind, self.dob, self.iso)
        self.emit: Callable[[str, Any], None] = lambda name, msg: None
        self.routes: dict[str, list[tuple[Estimator, str]]] = {}
        self.input_types: dict[str, tuple[str, Any]] = {}
        for est in self.stages:
            for key, (topic, typ) in est.input_types.items():
                if topic not in INTERNAL:
                    self.routes.setdefault(topic, []).append((est, key))
                    self.input_types[topic] = (topic, typ)
        self.outputs = {**self.wind.outputs, **self.dob.outputs, **self.iso.outputs}
        self.front = _Fronts(self.routes)
        self.hardware_id = self.iso.hardware_id
        self.live_parameters = self.iso.live_parameters
        self._wire()

    def _wire(self) -> None:
        """Each stage's outputs: published through the chain's ``emit*``, and the wind
        moment, the disturbance and air_data into the isolator's front end as the message
        the node publishes reads back (cdr's light objects); fault_status back to the wind
        EKF when it takes it (``body_3d``)."""
        wind, dob, iso = self.stages
        to_iso = {"wind_moment": iso.handler("wind"), "disturbance": iso.handler("dist")}
        air = iso.handler("air") if "air" in iso.input_types else None

        def wrench(name, ns, frame, torque, force=(0.0, 0.0, 0.0)):
            self.emit_wrench(name, ns, frame, torque, force)
            h = to_iso.get(name)
            if h is not None:
                h(cdr.light_wrench_stamped(ns, frame, force, torque))

        def wind_emit(name, msg):
            self.emit(name, msg)
            if name == "air_data" and air is not None:
                air(msg)

        def iso_emit(name, msg):
            self.emit(name, msg)
            if name == "fault_status" and wind.needs_fault_status:
                wind.on_fault_status(msg)

        wind.emit_wrench = dob.emit_wrench = iso.emit_wrench = wrench
        wind.emit_vector3 = lambda name, ns, frame, v: self.emit_vector3(name, ns, frame, v)
        wind.emit, dob.emit, iso.emit = wind_emit, (lambda name, msg: self.emit(name, msg)), iso_emit

    def name_internal_topics(self, resolve: Callable[[str], str]) -> None:
        """The isolator's inputs from the other stages named as in the graph (``resolve``:
        the node's topic name resolution), for its input statuses and logs."""
        for key, (topic, _) in self.iso.input_types.items():
            if topic in INTERNAL:
                self.iso.front.set_topic(key, resolve(topic))

    def handler(self, topic: str) -> Callable[[Any], None]:
        """One message of ``topic`` to every stage that reads it (in the order wind, DOB, isolator)."""
        pushes = [(est.front.push, key) for est, key in self.routes[topic]]

        def push_all(msg):
            for push, key in pushes:
                push(key, msg)
        return push_all

    def tune(self, changes) -> None:
        """The live parameters: the detector's in the isolator (checked first: a bad value
        changes nothing), ``stale_timeout_s`` in every stage."""
        self.iso.tune(changes)
        stale = {k: v for k, v in changes.items() if k == "stale_timeout_s"}
        if stale:
            self.wind.tune(stale)
            self.dob.tune(stale)

    def clear_fault(self) -> str:
        return self.iso.clear_fault()

    def timer_messages(self, now: float) -> list:
        """The isolator's "no data" statuses (and the other stages' timed messages); those go
        back to the wind EKF too, as the graph's fault_status does."""
        out = [m for est in self.stages for m in est.timer_messages(now)]
        if self.wind.needs_fault_status:
            for name, msg in out:
                if name == "fault_status":
                    self.wind.on_fault_status(msg)
        return out

    def diagnostics(self, now: float) -> list:
        return self.iso.diagnostics(now) + self.wind.diagnostics(now) + self.dob.diagnostics(now)


class FdiNode(EstimatorNodeBase, Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        params = declare_model_parameters(self, MODEL_SECTIONS)
        opts = node_options(self, EDGE, input_topics)
        chain = FdiChain(params, opts, self.get_logger())
        self.setup_edge(chain, opts)
        chain.name_internal_topics(self.resolve_topic_name)
        chain.iso.on_level_change = self.publish_diagnostics
        from std_srvs.srv import Trigger
        self.create_service(Trigger, "~/reset", self._on_reset)
        cfg = chain.iso.cfg
        self.get_logger().info(f"FDI chain ready in one process (wind EKF {cfg.wind_ekf.backend}, "
                               f"{cfg.wind_ekf.measurement}; DOB tau {cfg.dob.tau_s} s; {chain.iso.af.n_motors} "
                               f"motors, threshold {chain.iso.stage.threshold_n_m:.3f} N m; inputs "
                               f"{opts['input_frame']}, command from {opts['command_source']})")

    _on_reset = FaultIsolatorNode._on_reset


def main(args=None) -> int:
    return run_node(NODE_NAME, FdiNode, args)


if __name__ == "__main__":
    sys.exit(main())
