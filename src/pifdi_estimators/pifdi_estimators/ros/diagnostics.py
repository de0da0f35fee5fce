"""/diagnostics of the nodes: statuses, the outputs' matched subscriptions (and waiting
for them), the inputs' publisher counts, throttled logging."""
from __future__ import annotations

import math

OK, WARN, ERROR, STALE = 0, 1, 2, 3      # diagnostic_msgs/DiagnosticStatus levels
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


def diagnostic_status(level: int, name: str, message: str, kv, hardware_id: str):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    st = DiagnosticStatus(level=bytes([level]), name=name, message=message, hardware_id=str(hardware_id))
    st.values = [KeyValue(key=k, value=str(v)) for k, v in kv]
    return st


OUTPUTS_SUFFIX = ": outputs"


def outputs_status(node_name: str, pubs, hardware_id: str):
    """DiagnosticStatus ``"<node>: outputs"``: for every data publisher, the number of
    subscriptions its DDS writer has matched (key = topic, value = count).

    This is the writer's own view (``Publisher.get_subscription_count``), which can lag
    the graph a subscriber sees: a reliable, volatile writer drops what it publishes
    before it has matched a reader. The orchestrator and pifdi-replay start the data only
    when every writer has matched every reader they see (:class:`pifdi_sim.graph.recording.
    WriterMatchWatch`); a user can read it to see who listens to what."""
    counts = [(p.topic_name, p.get_subscription_count()) for p in pubs]
    idle = [t for t, n in counts if n == 0]
    msg = (f"{len(counts) - len(idle)} of {len(counts)} outputs have subscribers"
           + (f" (none on {', '.join(idle)})" if idle else ""))
    return diagnostic_status(OK, f"{node_name}{OUTPUTS_SUFFIX}", msg, counts, hardware_id)


PUBLISHERS_SUFFIX = ": input publishers"


def publishers_status(node_name: str, counts, names, hardware_id: str, expected: int = 1):
    """DiagnosticStatus ``"<node>: input publishers"``: the publisher count of each input
    topic (``counts`` {topic: n}); WARN when a topic has more than ``expected``, naming it,
    its count and its publishers' nodes (``names`` {topic: [node, ...]}): a second node
    on an input (an intruder, a leftover bag player, an autopilot's own topic) mixes its
    messages with the real ones."""
    extra = [t for t, n in counts.items() if n > expected]
    if extra:
        level = WARN
        msg = "; ".join(f"{t} has {counts[t]} publishers (expected {expected}): {', '.join(names.get(t, ()))}"
                        for t in extra)
    else:
        level, msg = OK, f"no input has more than {expected} publisher"
    kv = list(counts.items()) + [(f"{t} publishers", ", ".join(names.get(t, ()))) for t in extra]
    return diagnostic_status(level, f"{node_name}{PUBLISHERS_SUFFIX}", msg, kv, hardware_id)


class OutputsReporter:
    """For a node that is not an estimator (the simulator, the bag player): publishes its
    :func:`outputs_status` on /diagnostics every ``period_s`` [s, wall] while it waits
    for its start, so a harness can see its writers match; :meth:`stop` at the start."""

    def __init__(self, node, pubs, hardware_id: str = "pifdi_multirotor", period_s: float = 0.25):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType
        self.node, self.pubs, self.hardware_id, self.Array = node, list(pubs), hardware_id, DiagnosticArray
        self.pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10,
                                         event_callbacks=self.on_match_events(node))
        self.timer = node.create_timer(period_s, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    @staticmethod
    def on_match_events(node):
        """``event_callbacks`` for a writer of ``node``: when it matches (or loses) a reader, the
        node's ``outputs_report`` (once it exists) publishes (:class:`OnMatch`) while it still
        waits for its start."""
        def publish():
            rep = getattr(node, "outputs_report", None)
            if rep is not None and rep.timer is not None:
                rep.publish()
        return OnMatch(node, publish).events

    def publish(self) -> None:
        self.pub.publish(outputs_message(self.node, self.pubs, self.hardware_id, self.Array))

    def stop(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
            self.node.destroy_timer(self.timer)
            self.timer = None


def outputs_message(node, pubs, hardware_id: str, array_type):
    """A stamped DiagnosticArray (``array_type``) holding ``node``'s :func:`outputs_status` alone."""
    arr = array_type(status=[outputs_status(node.get_name(), pubs, hardware_id)])
    arr.header.stamp = node.get_clock().now().to_msg()
    return arr


class OnMatch:
    """``events``: ``event_callbacks`` for writers; when one of them matches or loses a reader,
    ``publish()`` is called once, ``delay_s`` later, so a harness waiting for the writers to
    match (:class:`pifdi_sim.graph.recording.WriterMatchWatch`) sees it without waiting for a
    diagnostics period, and the burst of matches at start-up is one message, not one each."""

    def __init__(self, node, publish, delay_s: float = 0.02):
        from rclpy.event_handler import PublisherEventCallbacks
        self.node, self.publish, self.delay_s, self.timer = node, publish, delay_s, None
        self.events = PublisherEventCallbacks(matched=self._matched)

    def _matched(self, _info) -> None:
        from rclpy.clock import Clock, ClockType
        if self.timer is None and self.node.context.ok():
            self.timer = self.node.create_timer(self.delay_s, self._fire, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _fire(self) -> None:
        self.node.destroy_timer(self.timer)
        self.timer = None
        if self.node.context.ok():
            self.publish()


def writers_matched(node, pubs, every_seen: bool = True) -> bool:
    """Every publisher has matched at least one subscription and, with ``every_seen``, at
    least as many as the node's graph shows on its topic (the writer's view can lag the
    graph's; a reader with an incompatible QoS is seen but never matched)."""
    return all(p.get_subscription_count() >= (max(1, node.count_subscribers(p.topic_name)) if every_seen else 1)
               for p in pubs)


def wait_for_writers(node, executor, pubs, timeout_s: float = 30.0, soft_s: float = 2.0) -> bool:
    """Spin until every publisher matched a subscriber (up to ``timeout_s``), then until it
    matched every subscriber the node sees (up to ``soft_s`` more). False: some publisher
    had no subscriber at all after ``timeout_s``."""
    import time
    t_end = time.monotonic() + timeout_s
    while not writers_matched(node, pubs, every_seen=False):
        if time.monotonic() > t_end:
            return False
        executor.spin_once(timeout_sec=0.05)
    t_soft = time.monotonic() + soft_s
    while not writers_matched(node, pubs) and time.monotonic() < t_soft:
        executor.spin_once(timeout_sec=0.05)
    return True


def parse_outputs_status(status) -> tuple[str, dict[str, int]] | None:
    """(node name, {topic: matched subscriptions}) of an :func:`outputs_status`, else None."""
    if not status.name.endswith(OUTPUTS_SUFFIX):
        return None
    try:
        return status.name[: -len(OUTPUTS_SUFFIX)], {kv.key: int(kv.value) for kv in status.values}
    except ValueError:
        return None


class ThrottledLog:
    """Warnings at most once per ``period_s`` per key (rclpy or logging logger)."""

    def __init__(self, logger, period_s: float = 1.0):
        self.logger, self.period_s, self._last = logger, period_s, {}

    def warn(self, key: str, text: str) -> None:
        import time
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) >= self.period_s:
            self._last[key] = now
            self.logger.warning(text)

    def info(self, text: str) -> None:
        self.logger.info(text)

    def error(self, text: str) -> None:
        self.logger.error(text)
