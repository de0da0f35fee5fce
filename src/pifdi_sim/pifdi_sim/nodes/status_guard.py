"""Which ``fault_status`` messages the simulator may act on (no rclpy here; the node gives it
the stamps and the topic's publisher endpoints).

The reconfiguration path drops a motor from the allocation, so a status is taken only

* when its stamp lies in ``[latest - window, latest]``, ``latest`` being the newest stamp the
  simulator itself published [ns]: a status from the future (it would release lockstep for
  every sample up to it) or a stale one is dropped, for lockstep too;
* and, to reconfigure, when every publisher on the topic is the expected isolator node:
  rclpy 7.1.6 (Jazzy) gives no publisher GID per message (its message info holds only
  ``source_timestamp``, ``received_timestamp`` and the sequence numbers), so a status cannot
  be traced to its writer; a topic with any other writer, or more matched writers than the
  isolator's endpoints, refuses every reconfiguration until that writer is gone.
"""
from __future__ import annotations

from dataclasses import dataclass, field

#: rmw's node name of an endpoint whose node is not (yet) known from ros_discovery_info
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


def qualified(namespace: str, name: str) -> str:
    """'/ns/name' of a node (namespace '/' or '/ns')."""
    return (namespace.rstrip("/") or "") + "/" + name


def resolve_node_name(name: str, own_namespace: str) -> str:
    """A node name as given (absolute '/ns/node' or relative 'node') made absolute in ``own_namespace``."""
    return name if name.startswith("/") else qualified(own_namespace, name)


@dataclass
class StatusGuard:
    """Counts and verdicts of the simulator's ``fault_status`` gate.

    ``expected_node``: absolute name of the isolator; ``window_ns``: the oldest stamp taken,
    before the newest the simulator published [ns]."""

    expected_node: str
    window_ns: int
    counts: dict[str, int] = field(default_factory=lambda: dict(
        accepted=0, future_stamp=0, stale_stamp=0, refused_reconfiguration=0))

    def check_stamp(self, stamp_ns: int, latest_ns: int) -> str | None:
        """None when a status stamped ``stamp_ns`` is in the window of ``latest_ns``, else why not."""
        if stamp_ns > latest_ns:
            self.counts["future_stamp"] += 1
            return (f"stamped {(stamp_ns - latest_ns) * 1e-9:.3f} s after the newest sample published "
                    f"({latest_ns * 1e-9:.3f} s)")
        if stamp_ns < latest_ns - self.window_ns:
            self.counts["stale_stamp"] += 1
            return (f"stamped {(latest_ns - stamp_ns) * 1e-9:.3f} s before the newest sample published "
                    f"({latest_ns * 1e-9:.3f} s), more than status_window_s")
        self.counts["accepted"] += 1
        return None

    def foreign(self, endpoints: list[tuple[str, str]], matched: int) -> list[str]:
        """The writers on the topic other than the expected isolator: ``endpoints`` are
        (node's absolute name, GID hex) from the graph, ``matched`` the writers the
        subscription has matched (more than the graph shows = writers of unknown nodes); an
        unnamed copy of a named endpoint is not a writer (:func:`without_unnamed_copies`)."""
        endpoints = without_unnamed_copies(endpoints)
        out = [f"{n} (gid {g})" for n, g in endpoints if n != self.expected_node]
        own = sum(1 for n, _ in endpoints if n == self.expected_node)
        if matched > len(endpoints):
            out.append(f"{matched - len(endpoints)} writer(s) of unknown nodes")
        if own == 0:
            out.append(f"no writer of {self.expected_node} at all")
        return out

    def check_publishers(self, endpoints: list[tuple[str, str]], matched: int) -> str | None:
        """None when only the expected isolator writes the topic, else why a reconfiguration is refused."""
        bad = self.foreign(endpoints, matched)
        if not bad:
            return None
        self.counts["refused_reconfiguration"] += 1
        return (f"fault_status has writers other than {self.expected_node}: {', '.join(bad)}; rclpy gives no "
                "publisher per message, so no status on it can be trusted")


#: how long an endpoint may stay under rmw's unknown node name before it counts as a writer [s]
UNNAMED_GRACE_S = 2.0


def _unnamed(name: str) -> bool:
    return UNKNOWN_NODE in name


def without_unnamed_copies(endpoints: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """``endpoints`` (node's absolute name, GID hex) without the entries listed under rmw's
    unknown node name whose GID the graph also lists by name (a transient second copy)."""
    named = {g for n, g in endpoints if not _unnamed(n)}
    return [(n, g) for n, g in endpoints if not (_unnamed(n) and g in named)]


class ForeignWriterWatch:
    """The writers on a topic other than ``expected`` (absolute node name) seen over a run.

    The ROS graph can list an endpoint under rmw's unknown node name
    (``_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_``): its node not yet known from
    ros_discovery_info, or for a moment a second copy of an endpoint it also lists by name
    (seen while another participant joined the domain). Such an endpoint counts only when its
    GID is not that of a named endpoint and it stays unnamed for ``grace_s``."""

    def __init__(self, expected: str, grace_s: float = UNNAMED_GRACE_S):
        self.expected, self.grace_s = expected, float(grace_s)
        self.foreign: list[str] = []
        self._named: dict[str, str] = {}           # GID hex -> node name, once seen named
        self._unnamed_since: dict[str, float] = {}  # GID hex -> first time seen unnamed [s]

    def update(self, endpoints: list[tuple[str, str]], now_s: float) -> list[tuple[str, str]]:
        """``endpoints``: (node's absolute name, GID hex) the graph lists now; returns the
        (name, GID) counted as foreign for the first time."""
        self._named.update({g: n for n, g in endpoints if not _unnamed(n)})
        new = []
        for name, gid in endpoints:
            if _unnamed(name):
                if gid in self._named:
                    continue                          # a copy of a named endpoint
                if now_s - self._unnamed_since.setdefault(gid, now_s) < self.grace_s:
                    continue
            if name != self.expected and name not in self.foreign:
                self.foreign.append(name)
                new.append((name, gid))
        return new

