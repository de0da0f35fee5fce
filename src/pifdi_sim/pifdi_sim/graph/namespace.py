"""The ROS namespace a pifdi graph runs in (no rclpy here).

``pifdi-orchestrator`` and the graph mode of ``pifdi-replay`` start every node with
``-r __ns:=NS`` (default :data:`DEFAULT_NAMESPACE`), so the graph's relative topic and
service names land under it (``/pifdi/imu``, ``/pifdi/fault_status``,
``/pifdi/simulator/start``, ``/pifdi/fault_isolator/reset``) and cannot collide with an
autopilot's ``/imu``; :data:`GLOBAL_TOPICS` stay where they are. Bags keep the names
without the namespace (``/imu``, ``/fault_status``: :func:`bag_topic`), and a replay maps
them into its own (:func:`graph_topic`), so a bag replays unchanged in any namespace.
"""
from __future__ import annotations

import argparse
import re

DEFAULT_NAMESPACE = "/pifdi"

#: names that are the same for every node of the domain, whatever its namespace
GLOBAL_TOPICS = ("/clock", "/diagnostics", "/rosout", "/parameter_events")

_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
MAX_NAMESPACE_LENGTH = 200     # rmw's limit is 255 for the fully qualified names under it


def check_namespace(ns: str) -> str:
    """``ns`` as an absolute ROS namespace ('/' or '/a/b', without a trailing '/'); a missing
    leading '/' is added. ValueError naming the rule for anything ROS 2 would refuse."""
    if not isinstance(ns, str) or not ns.strip():
        raise ValueError("invalid namespace '': give '/' for the global names or e.g. /pifdi")
    full = "/" + ns.strip().strip("/")
    if full == "/":
        return full
    if len(full) > MAX_NAMESPACE_LENGTH:
        raise ValueError(f"invalid namespace '{ns}': longer than {MAX_NAMESPACE_LENGTH} characters")
    for tok in full[1:].split("/"):
        if not tok:
            raise ValueError(f"invalid namespace '{ns}': empty part ('//')")
        if not _TOKEN.match(tok):
            raise ValueError(f"invalid namespace '{ns}': part '{tok}' must be letters, digits and '_', "
                             "not starting with a digit")
    return full


def namespace_arg(ns: str) -> str:
    """argparse ``type=`` for ``--namespace``: :func:`check_namespace`, as a usage error."""
    try:
        return check_namespace(ns)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_namespace_argument(ap: argparse.ArgumentParser, what: str = "the graph's nodes") -> None:
    ap.add_argument("--namespace", type=namespace_arg, default=DEFAULT_NAMESPACE, metavar="NS",
                    help=f"ROS namespace of {what}: their topics and services are NS/imu, NS/fault_status, ... "
                         f"(/clock and /diagnostics stay global; default {DEFAULT_NAMESPACE}; '/' for the "
                         "global names /imu, /fault_status)")


def graph_topic(name: str, ns: str) -> str:
    """A bag topic name ('/imu', 'truth/wind') as the graph in ``ns`` names it ('/pifdi/imu');
    :data:`GLOBAL_TOPICS` unchanged."""
    name = "/" + name.lstrip("/")
    if name in GLOBAL_TOPICS or ns == "/":
        return name
    return ns + name


def bag_topic(name: str, ns: str) -> str:
    """The inverse of :func:`graph_topic`: '/pifdi/imu' -> '/imu' (a name outside ``ns`` unchanged)."""
    name = "/" + name.lstrip("/")
    if ns != "/" and name.startswith(ns + "/"):
        return name[len(ns):]
    return name



def namespaces_overlap(a: str, b: str) -> bool:
    """Whether graphs in namespaces ``a`` and ``b`` share names: the same, or one inside the
    other ('/' holds every namespace; /v1 holds /v1/x). Two graphs whose namespaces do not
    overlap share only :data:`GLOBAL_TOPICS` and may run on one domain."""
    a, b = a.rstrip("/") + "/", b.rstrip("/") + "/"
    return a.startswith(b) or b.startswith(a)


def in_namespace(topic: str, ns: str) -> bool:
    """Whether ``topic`` (absolute) is one of the graph's in ``ns`` or a global one."""
    return topic in GLOBAL_TOPICS or ns == "/" or topic.startswith(ns + "/")
