"""Shared plumbing of the pifdi nodes (estimators and simulator).

* Parameters: every node declares the parameters it uses, with a ParameterDescriptor
  whose description is the comment of that parameter in config/*.yaml and whose default
  is the value there. The values actually used come from ``--ros-args --params-file``
  (rclpy flattens the nested dicts to dotted names). The declared values are collected
  into a flat dict and handed to the core (FdiConfig.from_params, build_airframe, ...),
  which validates them; a :class:`ParameterError` makes :func:`run_node` log FATAL and
  exit with code 2.
* :class:`StampSync` pairs messages of several topics by exact header stamp.
* Conversions between messages and the core's arrays (scalar-first quaternions, FRD/NED).
* :func:`run_node`: init, construct, spin, clean shutdown, exit code.
"""
from __future__ import annotations

import re
import sys
from collections import OrderedDict
from functools import lru_cache
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

FRAME_BODY = "base_link_frd"      # body frame, forward-right-down
FRAME_WORLD = "map_ned"           # world frame, north-east-down

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_PARAMETER = 2


# ------------------------------------------------------------------ QoS
def data_qos(depth: int = 100):
    """QoS of every pifdi data topic: reliable, volatile, keep-last ``depth``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


# ------------------------------------------------------------------ time stamps
def to_stamp(t_s: float):
    """Simulation time [s] -> builtin_interfaces/Time (rounded to the nanosecond)."""
    from builtin_interfaces.msg import Time
    ns = int(round(float(t_s) * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_s(stamp) -> float:
    """builtin_interfaces/Time -> seconds (the core takes dt from successive stamps)."""
    return stamp_ns(stamp) * 1e-9


# ------------------------------------------------------------------ conversions
def quat_from_msg(q) -> np.ndarray:
    """geometry_msgs/Quaternion (x, y, z, w) -> scalar-first (1, 4) [w, x, y, z]."""
    return np.array([[q.w, q.x, q.y, q.z]], dtype=float)


def quat_to_msg(q_wxyz, msg=None):
    from geometry_msgs.msg import Quaternion
    q = np.asarray(q_wxyz, dtype=float).reshape(4)
    msg = msg if msg is not None else Quaternion()
    msg.w, msg.x, msg.y, msg.z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return msg


def vec_from_msg(v) -> np.ndarray:
    """geometry_msgs/Vector3 (or Point) -> (1, 3)."""
    return np.array([[v.x, v.y, v.z]], dtype=float)


def vec_to_msg(v, msg=None):
    from geometry_msgs.msg import Vector3
    a = np.asarray(v, dtype=float).reshape(3)
    msg = msg if msg is not None else Vector3()
    msg.x, msg.y, msg.z = float(a[0]), float(a[1]), float(a[2])
    return msg


def wrench_cmd_from_msg(w) -> np.ndarray:
    """cmd_wrench (force = [0, 0, -T] FRD, torque = tau) -> core wrench (1, 4) [T, tau]."""
    return np.array([[-w.force.z, w.torque.x, w.torque.y, w.torque.z]], dtype=float)


def wrench_stamped(header, torque, force=(0.0, 0.0, 0.0)):
    from geometry_msgs.msg import WrenchStamped
    m = WrenchStamped()
    m.header = header
    vec_to_msg(force, m.wrench.force)
    vec_to_msg(torque, m.wrench.torque)
    return m


def header(t_s_or_stamp, frame_id: str):
    from std_msgs.msg import Header
    stamp = t_s_or_stamp if hasattr(t_s_or_stamp, "nanosec") else to_stamp(t_s_or_stamp)
    return Header(stamp=stamp, frame_id=frame_id)


# ------------------------------------------------------------------ parameters
_KEY = re.compile(r"^(\s*)([A-Za-z_][\w]*|/\*\*)\s*:(.*)$")


def _parse_comments(text: str) -> dict[str, str]:
    """Dotted parameter name -> trailing comment, for a ROS 2 params file's text."""
    out: dict[str, str] = {}
    stack: list[tuple[int, str]] = []
    for line in text.splitlines():
        m = _KEY.match(line)
        if not m or line.lstrip().startswith("#"):
            continue
        indent, key, rest = len(m.group(1)), m.group(2), m.group(3)
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, key))
        names = [k for _, k in stack if k not in ("/**", "ros__parameters")]
        comment = rest.split("#", 1)[1].strip() if "#" in rest else ""
        if names and comment:
            out[".".join(names)] = comment
    return out


@lru_cache(maxsize=1)
def parameter_schema() -> dict[str, tuple[Any, str, str]]:
    """Every parameter of config/{airframe,sim,fdi}.yaml: name -> (default, description, file)."""
    from pifdi_estimators.params import default_param_files, read_params_file
    schema: dict[str, tuple[Any, str, str]] = {}
    for path in default_param_files():
        comments = _parse_comments(path.read_text())
        for section, flat in read_params_file(path).items():
            for name, value in flat.items():
                schema[name] = (value, comments.get(name, ""), path.name)
    return schema


def declare_model_parameters(node, prefixes: Sequence[str]) -> dict[str, Any]:
    """Declare every schema parameter whose first component is in ``prefixes``; return the
    values (from the params files given to the node, else the config/ defaults) as a flat dict."""
    from rcl_interfaces.msg import ParameterDescriptor
    out: dict[str, Any] = {}
    for name, (default, desc, fname) in parameter_schema().items():
        if name.split(".", 1)[0] not in prefixes:
            continue
        d = ParameterDescriptor(description=f"{desc} (default: config/{fname})".strip(),
                                dynamic_typing=True, read_only=True)
        p = node.declare_parameter(name, default, d)
        if p.value is not None:
            out[name] = list(p.value) if isinstance(p.value, (list, tuple)) or hasattr(p.value, "tolist") else p.value
    return out


def declare(node, name: str, default: Any, description: str, read_only: bool = True) -> Any:
    """Declare one node-specific parameter with a description; return its value."""
    from rcl_interfaces.msg import ParameterDescriptor
    return node.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                     read_only=read_only)).value


# ------------------------------------------------------------------ stamp pairing
class StampSync:
    """Pair messages of several inputs by exact header stamp (an exact-time synchronizer).

    ``add(key, msg)`` stores the message under its stamp; once every key has a message
    with that stamp, ``callback(stamp, {key: msg})`` runs, and every older incomplete set
    is discarded (counted in ``dropped``). At most ``max_pending`` stamps are buffered.
    Messages with a stamp older than the last completed one are discarded too.
    """

    def __init__(self, keys: Iterable[str], callback: Callable[[Any, dict], None], max_pending: int = 50):
        self.keys = tuple(keys)
        self.callback = callback
        self.max_pending = int(max_pending)
        self.pending: "OrderedDict[int, dict]" = OrderedDict()
        self.last_ns: int | None = None
        self.dropped = 0
        self.completed = 0

    def add(self, key: str, msg) -> None:
        ns = stamp_ns(msg.header.stamp)
        if self.last_ns is not None and ns <= self.last_ns:
            self.dropped += 1
            return
        slot = self.pending.get(ns)
        if slot is None:
            slot = self.pending[ns] = {}
            if len(self.pending) > 1 and ns < next(reversed(self.pending)):
                self.pending = OrderedDict(sorted(self.pending.items()))
            while len(self.pending) > self.max_pending:
                self.pending.popitem(last=False)
                self.dropped += 1
        slot[key] = msg
        if len(slot) == len(self.keys):
            while self.pending:
                k, s = self.pending.popitem(last=False)
                if k == ns:
                    break
                self.dropped += 1
            self.last_ns = ns
            self.completed += 1
            self.callback(msg.header.stamp, slot)


# ------------------------------------------------------------------ main()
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
            # spin_once in a loop: EventsExecutor.spin() of rclpy 7.1 does not dispatch here
            while rclpy.ok(context=node.context):
                executor.spin_once(timeout_sec=0.5)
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
