"""rosbag2 bags of the pifdi graph: write (MCAP by default, or sqlite3) and read.

Bags are written with the pure-Python ``rosbags`` library (rosbag2 format version 9),
from CDR bytes serialized by rclpy; the message definitions (standard types from the
ROS2_JAZZY typestore, ``pifdi_msgs`` registered from their .msg text) are stored with
every connection, so ``ros2 bag``, Foxglove and PlotJuggler open them. Message time
stamps in the bag are the messages' header stamps (simulation time: what
``ros2 bag record --use-sim-time`` stores); ``/clock`` is stamped with its own value.

Run metadata (scenario, phases, seed, duration, the parameters) is stored as the bag's
custom data (``metadata.yaml`` ``custom_data``: ``pifdi.run`` as JSON) so that
``pifdi-replay`` can build the same results table.
"""
from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

# every topic the graph publishes -> ROS type
GRAPH_TOPICS: dict[str, str] = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/imu": "sensor_msgs/msg/Imu",
    "/odom": "nav_msgs/msg/Odometry",
    "/cmd_wrench": "geometry_msgs/msg/WrenchStamped",
    "/motor_commands": "pifdi_msgs/msg/MotorCommands",
    "/truth/wind": "geometry_msgs/msg/Vector3Stamped",
    "/truth/wind_moment": "geometry_msgs/msg/WrenchStamped",
    "/truth/fault_moment": "geometry_msgs/msg/WrenchStamped",
    "/truth/fault": "pifdi_msgs/msg/FaultTruth",
    "/truth/odometry": "nav_msgs/msg/Odometry",
    "/attitude_setpoint": "geometry_msgs/msg/QuaternionStamped",
    "/wind_velocity": "geometry_msgs/msg/Vector3Stamped",
    "/wind_moment": "geometry_msgs/msg/WrenchStamped",
    "/disturbance": "geometry_msgs/msg/WrenchStamped",
    "/fault_residual": "geometry_msgs/msg/WrenchStamped",
    "/fault_status": "pifdi_msgs/msg/FaultStatus",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
# what the estimator nodes consume (what a bag player feeds them)
INPUT_TOPICS = ("/imu", "/odom", "/cmd_wrench", "/motor_commands")
STORAGES = ("mcap", "sqlite3")


def msg_dir() -> Path:
    """Directory of the pifdi_msgs .msg files (installed share/, else the source tree)."""
    import sys
    for d in (Path(sys.prefix) / "share" / "pifdi_msgs" / "msg",
              Path(__file__).resolve().parents[2] / "pifdi_msgs" / "msg"):
        if (d / "FaultStatus.msg").is_file():
            return d
    raise FileNotFoundError("pifdi_msgs .msg files not found")


@lru_cache(maxsize=1)
def typestore():
    """rosbags' Jazzy typestore with the pifdi_msgs types registered from their .msg text."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for f in sorted(msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"pifdi_msgs/msg/{f.stem}"))
    ts.register(types)
    return ts


def ros_class(msgtype: str):
    """'pkg/msg/Type' -> the rclpy message class."""
    import importlib
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def bag_qos(reliability: str = "reliable", depth: int = 100):
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
    zero = QosTime(sec=0, nsec=0)
    rel = QosReliability.RELIABLE if reliability == "reliable" else QosReliability.BEST_EFFORT
    return Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=rel, durability=QosDurability.VOLATILE,
               deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
               avoid_ros_namespace_conventions=False)


def write_bag(path, records: Iterable[tuple[str, str, int, bytes]], *, storage: str = "mcap",
              run_info: Mapping[str, Any] | None = None, qos: Mapping[str, str] | None = None) -> int:
    """Write ``(topic, msgtype, t_ns, cdr_bytes)`` records (any order; sorted by time here)
    into a new rosbag2 bag directory ``path``. ``qos``: topic -> reliable|best_effort
    (offered QoS stored with the connection; default reliable). Returns the message count."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    if storage not in STORAGES:
        raise ValueError(f"storage must be one of {STORAGES}, got {storage!r}")
    ts = typestore()
    recs = sorted(records, key=lambda r: r[2])
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    qos = qos or {}
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, msgtype, t_ns, data in recs:
            con = conns.get(topic)
            if con is None:
                con = conns[topic] = w.add_connection(
                    topic, msgtype, typestore=ts,
                    offered_qos_profiles=[bag_qos(qos.get(topic, "reliable"), 10 if topic == "/diagnostics" else 100)])
            w.write(con, int(t_ns), bytes(data))
        if run_info is not None:
            w.set_custom_data("pifdi.run", json.dumps(run_info, default=_json_default))
    return len(recs)


def _json_default(o):
    import numpy as np
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return str(o)


def read_bag(path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, msgtype, t_ns, cdr_bytes)`` in bag order (optionally only ``topics``)."""
    from rosbags.rosbag2 import Reader
    with Reader(Path(path)) as r:
        want = None if topics is None else set(topics)
        cons = [c for c in r.connections if want is None or c.topic in want]
        for con, t_ns, data in r.messages(connections=cons):
            yield con.topic, con.msgtype, t_ns, bytes(data)


def bag_topics(path) -> dict[str, str]:
    from rosbags.rosbag2 import Reader
    with Reader(Path(path)) as r:
        return {c.topic: c.msgtype for c in r.connections}


def bag_run_info(path) -> dict[str, Any]:
    """The ``pifdi.run`` custom data of a bag written by pifdi ({} when absent)."""
    import yaml
    meta = yaml.safe_load((Path(path) / "metadata.yaml").read_text())
    custom = (meta.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
    raw = custom.get("pifdi.run")
    return json.loads(raw) if raw else {}


def decode_bag(path, topics: Iterable[str] | None = None) -> dict[str, list]:
    """{topic: [rclpy message, ...]} in bag order (rclpy deserialization)."""
    from rclpy.serialization import deserialize_message
    out: dict[str, list] = {}
    classes: dict[str, Any] = {}
    for topic, msgtype, _, data in read_bag(path, topics):
        cls = classes.get(msgtype) or classes.setdefault(msgtype, ros_class(msgtype))
        out.setdefault(topic, []).append(deserialize_message(data, cls))
    return out


def message_time_ns(topic: str, msg) -> int | None:
    """The time a message is stored under: its header stamp (``/clock``: its clock)."""
    from pifdi_estimators.ros.conversions import stamp_ns
    if hasattr(msg, "header"):
        return stamp_ns(msg.header.stamp)
    if hasattr(msg, "clock"):
        return stamp_ns(msg.clock)
    return None


def parse_topic_map(items: Iterable[str]) -> dict[str, str]:
    """['from:=to', ...] -> {'/from': '/to'} (names made absolute)."""
    out = {}
    for it in items:
        if ":=" not in it:
            raise ValueError(f"topic mapping must be FROM:=TO, got {it!r}")
        a, b = (x.strip() for x in it.split(":=", 1))
        out[a if a.startswith("/") else "/" + a] = b if b.startswith("/") else "/" + b
    return out
