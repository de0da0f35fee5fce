"""``pifdi-bag-player``: publish a bag's input topics, with ``/clock``, into the estimator
nodes, without the simulator.

Reads the rosbag2 bag ``bag`` (MCAP or sqlite3, with rosbags), selects ``topics`` (bag
names; default the estimators' inputs /imu /odom /cmd_wrench /motor_commands), renames
them with ``topic_map`` (``["/px4/imu:=/imu", ...]``) and publishes the stored CDR bytes
as they are (no re-serialization) under its namespace (``-r __ns:=/pifdi``: the bag's ``/imu``
on ``/pifdi/imu``; ``/clock`` stays global), in bag order, with the QoS ``qos`` (reliable, or
best_effort as PX4 / MAVROS publish). Before the first message of every new bag time it
publishes ``/clock`` = that time (the bag's own /clock is not replayed).

Pacing: ``lockstep`` (default) publishes the next ``lockstep_topic`` message only after the
isolator's ``fault_status`` with the stamp of the previous one came back (nothing is
dropped, as fast as the chain goes; after ``lockstep_timeout_s`` it moves on with a
warning); with ``lockstep_window`` N, of the one N back (N samples in flight: faster, the
same messages in the same order, for a graph with no fault_status feedback); ``realtime``
follows the bag times scaled by ``rate``. Starts on its ``~/start`` service
(std_srvs/Trigger) or at once with ``autostart``; exits 0 at the end of the bag.
Before it plays, it waits until each of its writers has matched a subscriber (then up to
2 s more for all the subscribers it sees) and reports its writers' matched counts on /diagnostics
("bag_player: outputs"), which pifdi-replay waits on before it calls ~/start.
"""
from __future__ import annotations

import sys
import time
from collections import deque

from rclpy.node import Node

from pifdi_estimators.params import ParameterError
from pifdi_estimators.ros.conversions import stamp_from_ns, stamp_ns
from pifdi_estimators.ros.diagnostics import OutputsReporter, wait_for_writers
from pifdi_estimators.ros.parameters import declare_schema_parameters, refuse_unknown_parameters
from pifdi_estimators.ros.qos import data_qos, input_qos
from pifdi_estimators.ros.runner import EXIT_OK, run_node

from ..schema import NODE_SCHEMAS, PROJECT_SCHEMA

NODE_NAME = "bag_player"


def _in_namespace(name: str) -> str:
    """A bag topic name ('/imu') as the name the player publishes: relative ('imu', so under the
    node's namespace), except the names every namespace shares (/clock, /diagnostics)."""
    from ..graph.namespace import GLOBAL_TOPICS
    return name if name in GLOBAL_TOPICS else name.lstrip("/")


class BagPlayerNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        from rosgraph_msgs.msg import Clock
        from rclpy.serialization import deserialize_message
        from pifdi_msgs.msg import FaultStatus
        from std_srvs.srv import Trigger
        from ..graph.bags import bag_topics, parse_topic_map, read_bag, ros_class
        own = NODE_SCHEMAS[NODE_NAME]
        refuse_unknown_parameters(self, PROJECT_SCHEMA + own)
        v = declare_schema_parameters(self, own, names=list(own.params))
        self.bag, topics, tmap = v["bag"], list(v["topics"]), list(v["topic_map"])
        self.qos_kind, self.pacing, self.rate = v["qos"], v["pacing"], v["rate"]
        self.lock_topic, self.timeout_s, self.autostart = v["lockstep_topic"], v["lockstep_timeout_s"], v["autostart"]
        self.window = int(v["lockstep_window"])
        self.start_settle_s = float(v["start_settle_s"])
        if not self.bag:
            raise ParameterError("bag", "a bag path is required")
        try:
            mapping = parse_topic_map([t for t in tmap if t])
            available = bag_topics(self.bag)
        except (ValueError, FileNotFoundError) as exc:
            raise ParameterError("topic_map" if isinstance(exc, ValueError) else "bag", str(exc))
        missing = [t for t in topics if t not in available]
        if missing:
            raise ParameterError("topics", f"not in the bag: {', '.join(missing)} "
                                           f"(it has {', '.join(sorted(available))})")
        qos = input_qos(self.qos_kind, 100)
        self.pubs = {}
        events = OutputsReporter.on_match_events(self)
        for t in topics:          # bag names are the graph's names relative to its namespace
            self.pubs[t] = self.create_publisher(ros_class(available[t]), _in_namespace(mapping.get(t, t)), qos,
                                                 event_callbacks=events)
        self.out_name = {t: mapping.get(t, t) for t in topics}
        self.pub_clock = self.create_publisher(Clock, "/clock", 10, event_callbacks=events)
        self.Clock = Clock
        # the whole selection in memory (bag order); stamps of the lockstep topic
        self.items = []
        lock_cls = None
        for topic, msgtype, t_ns, data in read_bag(self.bag, topics):
            stamp = None
            if self.out_name[topic] == self.lock_topic:
                lock_cls = lock_cls or ros_class(msgtype)
                stamp = stamp_ns(deserialize_message(data, lock_cls).header.stamp)
            self.items.append((topic, t_ns, data, stamp))
        self.status_ns = -1
        self.n_status = 0
        self.create_subscription(FaultStatus, "fault_status", self._on_status, data_qos())
        self.started = bool(self.autostart)
        self.create_service(Trigger, "~/start", self._on_start)
        self.outputs_report = OutputsReporter(self, self.pubs.values())
        self.get_logger().info(f"bag {self.bag}: {len(self.items)} messages on {', '.join(self.out_name.values())}; "
                               f"pacing {self.pacing}"
                               + (f" (window {self.window})" if self.pacing == "lockstep" else "")
                               + f", QoS {self.qos_kind}")

    def _on_status(self, msg) -> None:
        if not msg.message.startswith("no data"):
            self.n_status += 1
            self.status_ns = max(self.status_ns, stamp_ns(msg.header.stamp))

    def _on_start(self, request, response):
        if self.started:
            response.success, response.message = False, "already started"
        else:
            self.started = True
            response.success, response.message = True, f"started: {len(self.items)} messages, pacing {self.pacing}"
        return response

    def run(self, executor) -> int:
        log = self.get_logger()
        while not self.started:
            executor.spin_once(timeout_sec=0.1)
        if not wait_for_writers(self, executor, list(self.pubs.values()), timeout_s=30.0):
            log.warn("some of the bag's topics have no subscriber after 30 s; playing anyway")
        t_settle = time.monotonic() + self.start_settle_s     # (pifdi-replay checks every link first: 0)
        while time.monotonic() < t_settle:
            executor.spin_once(timeout_sec=0.05)
        self.outputs_report.stop()
        log.info("playing")
        lockstep = self.pacing == "lockstep"
        wall0, t0 = time.monotonic(), (self.items[0][1] if self.items else 0)
        last_clock, prev_lock, timeouts = None, None, 0
        in_flight: deque[int] = deque(maxlen=self.window)   # stamps of the last lockstep_window lock messages
        clk = self.Clock()
        for topic, t_ns, data, stamp in self.items:
            if stamp is not None and lockstep and len(in_flight) == self.window:
                deadline = time.monotonic() + self.timeout_s
                oldest = in_flight[0]
                while self.status_ns < oldest:
                    if time.monotonic() > deadline:
                        timeouts += 1
                        log.warn(f"lockstep: no fault_status for t={oldest * 1e-9:.4f} s within "
                                 f"{self.timeout_s:g} s; moving on ({timeouts} so far)", throttle_duration_sec=2.0)
                        break
                    executor.spin_once(timeout_sec=0.01)
            if not lockstep:
                target = wall0 + (t_ns - t0) * 1e-9 / self.rate
                while (now := time.monotonic()) < target:
                    executor.spin_once(timeout_sec=target - now)
            if last_clock is None or t_ns > last_clock:
                clk.clock = stamp_from_ns(t_ns)
                self.pub_clock.publish(clk)
                last_clock = t_ns
            self.pubs[topic].publish(data)
            if stamp is not None:
                prev_lock = stamp
                in_flight.append(stamp)
            executor.spin_once(timeout_sec=0)
        deadline = time.monotonic() + 2.0
        while prev_lock is not None and self.status_ns < prev_lock and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - wall0
        log.info(f"bag finished: {len(self.items)} messages in {wall:.2f} s wall, fault_status received "
                 f"{self.n_status}" + (f", lockstep timeouts {timeouts}" if timeouts else ""))
        return EXIT_OK


def main(args=None) -> int:
    return run_node(NODE_NAME, BagPlayerNode, args, spin=lambda node, ex: node.run(ex))


if __name__ == "__main__":
    sys.exit(main())
