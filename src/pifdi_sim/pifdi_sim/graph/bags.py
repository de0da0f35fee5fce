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
import logging
import struct
import time
from dataclasses import dataclass, field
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
# the ROS type each input of the estimator nodes is subscribed with
INPUT_TYPES = {**{t: GRAPH_TOPICS[t] for t in INPUT_TOPICS}, "/battery": "sensor_msgs/msg/BatteryState"}
STORAGES = ("mcap", "sqlite3")
RUN_INFO_KEY = "pifdi.run"       # custom data (metadata.yaml) and MCAP metadata record of the run info
MCAP_MAGIC = b"\x89MCAP0\r\n"
CHUNK_S = 1.0                    # BagStream: a chunk holds at most this much simulated time, and wall time [s]

log = logging.getLogger("pifdi.bags")


class BagError(ValueError):
    """A path that is not a readable bag, or a bag that cannot be written: a one-line reason."""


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
              run_info: Mapping[str, Any] | None = None, qos: Mapping[str, str] | None = None,
              chunk_s: float = float("inf")) -> int:
    """Write ``(topic, msgtype, t_ns, cdr_bytes)`` records (any order; sorted by time here)
    into a new rosbag2 bag directory ``path``. ``qos``: topic -> reliable|best_effort
    (offered QoS stored with the connection; default reliable); ``chunk_s``: MCAP chunks of at
    most that much time (default: 1 MiB ones). Returns the message count."""
    bag = BagStream(path, storage=storage, run_info=run_info, qos=qos, chunk_s=chunk_s)
    for rec in sorted(records, key=lambda r: r[2]):
        bag.write(*rec)
    return bag.close()


def check_new_bag_path(path: Path) -> None:
    """:class:`BagError` unless ``path`` can become a new bag directory: it must not exist
    and its nearest existing ancestor must be a writable directory."""
    import os
    if path.exists() or path.is_symlink():
        raise BagError(f"{path}: exists already (a bag is written into a new directory)")
    parent = path.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise BagError(f"{path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BagError(f"{path}: directory {parent} is not writable")


def cdr_stamp_ns(data) -> int:
    """The time a graph message is stored under (:func:`message_time_ns`), read from its CDR
    bytes without deserializing: every type of GRAPH_TOPICS starts with a
    builtin_interfaces/Time (std_msgs/Header's stamp, rosgraph_msgs/Clock's clock) right
    after the 4-byte encapsulation header (0x0001: little-endian CDR, 0x0000: big-endian)."""
    sec, nsec = struct.unpack_from("<iI" if data[1] & 1 else ">iI", data, 4)
    return sec * 1_000_000_000 + nsec


class BagStream:
    """A rosbag2 bag written while the messages come (MCAP, or sqlite3).

    Opened at once, so a path that cannot be written fails (:class:`BagError`) before
    anything runs. :meth:`write` adds a message; the current MCAP chunk is closed and the
    file flushed (sqlite3: committed) once the chunk holds ``chunk_s`` of ``pace_topic``'s
    time (its stamps: the simulated time; other topics may carry other clocks, /diagnostics
    the wall clock; None: of every message's, for messages written in time order), or when
    :meth:`tick` finds its first message ``chunk_s`` of wall time old. A process killed with
    SIGKILL therefore loses the open chunk at most, and :func:`read_bag` reads the rest
    (up to the last complete chunk). With MCAP the run info is written first, as a metadata
    record ``pifdi.run``, so that a killed recording keeps it. :meth:`close` writes the
    summary and metadata.yaml (custom data ``pifdi.run`` too) and returns the message count.
    The chunk and flush calls reach into rosbags' storage writers (rosbags 0.11: MCAP
    ``close_chunk``/``bio``, sqlite3 ``conn``); rosbags itself closes a chunk at 1 MiB only."""

    def __init__(self, path, *, storage: str = "mcap", run_info: Mapping[str, Any] | None = None,
                 qos: Mapping[str, str] | None = None, chunk_s: float = CHUNK_S, pace_topic: str | None = None):
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
        if storage not in STORAGES:
            raise ValueError(f"storage must be one of {STORAGES}, got {storage!r}")
        self.path, self.storage, self.qos = Path(path), storage, dict(qos or {})
        check_new_bag_path(self.path)
        self.run_info = None if run_info is None else json.dumps(run_info, default=_json_default)
        self.chunk_ns, self.chunk_wall_s, self.pace_topic = chunk_s * 1e9, chunk_s, pace_topic
        self.conns: dict[str, Any] = {}
        self.count, self._chunk_wall0, self._open, self._pace_t0 = 0, 0.0, False, None
        self._w = Writer(self.path, version=9,
                         storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3)
        try:
            self._w.open()
            if storage == "mcap" and self.run_info is not None:
                self._mcap_metadata(RUN_INFO_KEY, {RUN_INFO_KEY: self.run_info})
        except (OSError, WriterError) as exc:
            raise BagError(f"cannot write the bag {self.path}: {one_line(exc)}") from None

    def _mcap_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """An MCAP Metadata record (op 0x0C) in the data section, flushed."""
        def s(x: str) -> bytes:
            b = x.encode()
            return struct.pack("<I", len(b)) + b
        kv = b"".join(s(k) + s(v) for k, v in values.items())
        body = s(name) + struct.pack("<I", len(kv)) + kv
        bio = self._w.storage.bio
        bio.write(b"\x0c" + struct.pack("<Q", len(body)) + body)
        bio.flush()

    def _connection(self, topic: str, msgtype: str):
        con = self.conns[topic] = self._w.add_connection(
            topic, msgtype, typestore=typestore(),
            offered_qos_profiles=[bag_qos(self.qos.get(topic, "reliable"), 10 if topic == "/diagnostics" else 100)])
        return con

    def write(self, topic: str, msgtype: str, t_ns: int, data) -> None:
        con = self.conns.get(topic) or self._connection(topic, msgtype)
        if self.pace_topic is None or topic == self.pace_topic:
            if self._pace_t0 is not None and t_ns - self._pace_t0 >= self.chunk_ns:
                self.flush()
            if self._pace_t0 is None:
                self._pace_t0 = int(t_ns)
        if not self._open:
            self._open, self._chunk_wall0 = True, time.monotonic()
        self._w.write(con, int(t_ns), bytes(data))
        self.count += 1

    def tick(self) -> None:
        """Flush when the open chunk's first message is ``chunk_s`` of wall time old."""
        if self._open and time.monotonic() - self._chunk_wall0 >= self.chunk_wall_s:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and flush it to the file (sqlite3: commit)."""
        st = self._w.storage
        if self.storage == "mcap":
            if st.chunk.bio.tell():
                st.close_chunk()
            st.bio.flush()
        else:
            st.conn.commit()
        self._open, self._pace_t0 = False, None

    def close(self) -> int:
        """The summary, metadata.yaml (with the run info); the message count."""
        if self.run_info is not None:
            self._w.set_custom_data(RUN_INFO_KEY, self.run_info)
        self._w.close()
        return self.count


def one_line(exc: BaseException) -> str:
    """An exception as one line (its strerror and file name for an OSError)."""
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror + (f": {exc.filename}" if exc.filename else "")
    return " ".join(str(exc).split()) or type(exc).__name__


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
    """``(topic, msgtype, t_ns, cdr_bytes)`` in bag order (optionally only ``topics``).

    ``path``: a rosbag2 directory, a directory holding one .mcap and no metadata.yaml (a
    recording that was killed), or a single .mcap file; a truncated MCAP is read up to its
    last complete chunk (:func:`scan_mcap`). :class:`BagError` when it is not a bag."""
    kind, p = bag_source(path)
    want = None if topics is None else set(topics)
    if kind == "mcap":
        scan = scan_mcap(p)
        for cid, t_ns, data in scan.messages:
            topic, msgtype = scan.channels[cid]
            if want is None or topic in want:
                yield topic, msgtype, t_ns, data
        return
    from rosbags.rosbag2 import Reader, ReaderError
    try:
        with Reader(p) as r:
            cons = [c for c in r.connections if want is None or c.topic in want]
            for con, t_ns, data in r.messages(connections=cons):
                yield con.topic, con.msgtype, t_ns, bytes(data)
    except (ReaderError, OSError, KeyError, ValueError) as exc:
        raise BagError(f"{p}: unreadable bag ({one_line(exc)})") from None


def bag_topics(path) -> dict[str, str]:
    """{topic: msgtype} of the bag (:func:`read_bag`'s paths); :class:`BagError` when it is not one."""
    kind, p = bag_source(path)
    if kind == "mcap":
        return dict(scan_mcap(p).channels.values())
    from rosbags.rosbag2 import Reader, ReaderError
    try:
        with Reader(p) as r:
            return {c.topic: c.msgtype for c in r.connections}
    except (ReaderError, OSError, KeyError, ValueError) as exc:
        raise BagError(f"{p}: unreadable bag ({one_line(exc)})") from None


def bag_run_info(path) -> dict[str, Any]:
    """The ``pifdi.run`` custom data of a bag written by pifdi ({} when absent): from
    metadata.yaml, else (a bare or killed MCAP) from the file's own metadata records."""
    import yaml
    kind, p = bag_source(path)
    if kind == "mcap":
        meta = scan_mcap(p).metadata
        raw = (meta.get(RUN_INFO_KEY) or {}).get(RUN_INFO_KEY)
        if raw is None and "rosbag2" in meta:
            info = yaml.safe_load(meta["rosbag2"].get("serialized_metadata") or "") or {}
            raw = (info.get("custom_data") or {}).get(RUN_INFO_KEY)
        return json.loads(raw) if raw else {}
    if p.is_file():                    # a single .db3
        return {}
    try:
        meta = yaml.safe_load((p / "metadata.yaml").read_text())
        custom = (meta.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
        raw = custom.get(RUN_INFO_KEY)
        return json.loads(raw) if raw else {}
    except (yaml.YAMLError, AttributeError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BagError(f"{p / 'metadata.yaml'}: unreadable ({one_line(exc)})") from None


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


# ------------------------------------------------------------------ reading any bag, even a killed one
def bag_source(path) -> tuple[str, Path]:
    """How to read ``path``: ``("rosbag2", path)`` for rosbags' Reader (a complete rosbag2
    directory, a .db3 file) or ``("mcap", file)`` for :func:`scan_mcap` (a single .mcap file; a
    directory without metadata.yaml holding one .mcap: a recording that was killed; a
    directory whose one .mcap has no footer). :class:`BagError` when it cannot be a bag."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"bag not found: {p}")
    if p.is_dir():
        mcaps = sorted(p.glob("*.mcap"))
        if (p / "metadata.yaml").is_file():
            if len(mcaps) == 1 and not _has_mcap_footer(mcaps[0]):
                return "mcap", mcaps[0]
            return "rosbag2", p
        if len(mcaps) == 1:
            return "mcap", mcaps[0]
        raise BagError(f"{p}: not a bag: no metadata.yaml and "
                       + ("no .mcap file" if not mcaps else f"{len(mcaps)} .mcap files"))
    if p.suffix == ".db3":
        return "rosbag2", p
    return "mcap", p


def _has_mcap_footer(f: Path) -> bool:
    with open(f, "rb") as fh:
        size = fh.seek(0, 2)
        if size < 2 * len(MCAP_MAGIC) + 37:
            return False
        fh.seek(-len(MCAP_MAGIC), 2)
        return fh.read() == MCAP_MAGIC


@dataclass
class McapScan:
    """What :func:`scan_mcap` read from an MCAP file."""
    channels: dict[int, tuple[str, str]] = field(default_factory=dict)   # channel id -> (topic, msgtype)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)  # (channel id, log time [ns], CDR)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)     # metadata record name -> map
    schemas: dict[int, str] = field(default_factory=dict)                 # schema id -> msgtype
    chunks: int = 0              # complete chunks read
    complete: bool = False       # the data section ended (DataEnd record): nothing lost
    lost_bytes: int = 0          # bytes after the last complete record or chunk


def scan_mcap(path) -> McapScan:
    """Read an MCAP file record by record, without its summary: the messages of every
    complete chunk (and of unchunked message records), in time order (stable: file order on
    equal times, as rosbags' indexed reader gives them). A file cut short (a recording
    killed) is read up to its last complete chunk, with a warning naming how many messages
    were recovered. :class:`BagError`: empty, not an MCAP, or not one complete chunk.
    Cached per file (path, size, mtime)."""
    p = Path(path)
    st = p.stat()
    return _scan_cached(str(p.resolve()), st.st_size, st.st_mtime_ns)


@lru_cache(maxsize=2)
def _scan_cached(path: str, size: int, mtime_ns: int) -> McapScan:
    with open(path, "rb") as fh:
        buf = memoryview(fh.read())
    if not len(buf):
        raise BagError(f"{path}: empty file (0 bytes), not a bag")
    if bytes(buf[:len(MCAP_MAGIC)]) != MCAP_MAGIC:
        raise BagError(f"{path}: not an MCAP file (no MCAP magic); a bag is a rosbag2 directory or an .mcap file")
    scan = McapScan()
    end = _scan_records(buf, scan)
    scan.messages = [m for m in scan.messages if m[0] in scan.channels]
    scan.messages.sort(key=lambda m: m[1])
    if not scan.complete:
        scan.lost_bytes = len(buf) - end
        if not scan.messages:
            raise BagError(f"{path}: truncated MCAP without one complete chunk ({len(buf)} bytes): "
                           "nothing to recover")
        log.warning("%s: truncated MCAP (a recording that was killed?): recovered %d messages from %d complete "
                    "chunks (%s)%s", path, len(scan.messages), scan.chunks, _last_stamp(scan),
                    f"; the {scan.lost_bytes} bytes after them are lost" if scan.lost_bytes else "")
    return scan


def _last_stamp(scan: McapScan) -> str:
    """'the last /imu at t = 1.234 s' (/imu, else the topic with the most messages)."""
    import collections
    n = collections.Counter(cid for cid, _, _ in scan.messages)
    by_topic = {scan.channels[c][0]: c for c in n}
    cid = by_topic.get("/imu", n.most_common(1)[0][0])
    t = max(t for c, t, _ in scan.messages if c == cid)
    return f"the last {scan.channels[cid][0]} at t = {t * 1e-9:.3f} s"


def _records(buf, pos: int, end: int) -> tuple[list[tuple[int, memoryview]], int]:
    """The complete MCAP records ``(opcode, body)`` of ``buf[pos:end]`` and where they end."""
    out = []
    while pos + 9 <= end:
        op, n = buf[pos], struct.unpack_from("<Q", buf, pos + 1)[0]
        if n > end - pos - 9:
            break
        out.append((op, buf[pos + 9:pos + 9 + n]))
        pos += 9 + n
    return out, pos


def _scan_records(buf, scan: McapScan) -> int:
    """The data section's records into ``scan``; the end of what was read (a damaged or
    incomplete chunk stops it)."""
    pos = len(MCAP_MAGIC)
    recs, _ = _records(buf, pos, len(buf))
    for op, body in recs:
        if op == 0x0F:                   # DataEnd: the summary follows
            scan.complete = True
            return len(buf)
        if op == 0x06:
            inner = _chunk_records(body)
            if inner is None:
                break
            for iop, ibody in inner:
                _record(scan, iop, ibody)
            scan.chunks += 1
        else:
            _record(scan, op, body)
        pos += 9 + len(body)
    return pos


def _mstr(b, pos: int) -> tuple[str, int]:
    n = struct.unpack_from("<I", b, pos)[0]
    return bytes(b[pos + 4:pos + 4 + n]).decode("utf-8", "replace"), pos + 4 + n


def _chunk_records(body):
    """The records of one Chunk record's body (decompressed, CRC checked); None if damaged."""
    import zlib
    try:
        usize, crc = struct.unpack_from("<QI", body, 16)
        comp, p = _mstr(body, 28)
        csize = struct.unpack_from("<Q", body, p)[0]
        data = body[p + 8:p + 8 + csize]
        if len(data) != csize:
            return None
        if comp:
            from rosbags.rosbag2.storage_mcap import DECOMPRESSORS
            data = memoryview(DECOMPRESSORS[comp](bytes(data), usize))
        if len(data) != usize or (crc and zlib.crc32(data) != crc):
            return None
    except (struct.error, KeyError, ValueError, RuntimeError):
        return None
    recs, end = _records(data, 0, len(data))
    return recs if end == len(data) else None


def _record(scan: McapScan, op: int, body) -> None:
    """One Schema, Channel, Message or Metadata record into ``scan`` (others are skipped)."""
    try:
        if op == 0x05:
            cid, _seq, t_ns = struct.unpack_from("<HIQ", body, 0)
            scan.messages.append((cid, t_ns, bytes(body[22:])))
        elif op == 0x03:
            scan.schemas[struct.unpack_from("<H", body, 0)[0]] = _mstr(body, 2)[0]
        elif op == 0x04:
            cid, sid = struct.unpack_from("<HH", body, 0)
            scan.channels[cid] = (_mstr(body, 4)[0], scan.schemas.get(sid, ""))
        elif op == 0x0C:
            name, p = _mstr(body, 0)
            n = struct.unpack_from("<I", body, p)[0]
            p, end, kv = p + 4, p + 4 + n, {}
            while p < end:
                k, p = _mstr(body, p)
                kv[k], p = _mstr(body, p)
            scan.metadata[name] = kv
    except struct.error:
        pass
