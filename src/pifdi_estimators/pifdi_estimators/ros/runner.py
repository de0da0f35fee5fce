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

import math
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
        _record_declaration(name, p.value, d.description)
        if p.value is not None:
            out[name] = list(p.value) if isinstance(p.value, (list, tuple)) or hasattr(p.value, "tolist") else p.value
    return out


def declare(node, name: str, default: Any, description: str, read_only: bool = True) -> Any:
    """Declare one node-specific parameter with a description; return its value."""
    from rcl_interfaces.msg import ParameterDescriptor
    value = node.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                      read_only=read_only)).value
    _record_declaration(name, value, description)
    return value


_help_record: list[tuple[str, Any, str]] | None = None   # set by --help: every declaration, in order


def _record_declaration(name: str, value: Any, description: str) -> None:
    if _help_record is not None:
        _help_record.append((name, value, description))


# ------------------------------------------------------------------ stamp pairing
class StampSync:
    """Pair the inputs of several topics by header stamp.

    ``mode="exact"`` (an exact-time synchronizer, for the pifdi graph and its bags):
    ``add(key, ns, value)`` stores ``value`` (the arrays extracted from a message) under
    stamp ``ns``; once every key has a value with that stamp, ``callback(ns, {key: value})``
    runs, and every older incomplete set is discarded (counted in ``dropped``). At most
    ``max_pending`` stamps are buffered. Values older than the last completed set are
    discarded too.

    ``mode="latest"`` (for autopilot topics, which carry their own stamps): the keys in
    ``held`` (odometry, commands) are kept as their latest value; the other keys are paired
    exactly as above, and a completed set takes the held values if they are at most
    ``max_age_ns`` away from its stamp (else the set is dropped and counted). The outputs
    carry the stamp of the exactly paired inputs (the IMU's).
    """

    HELD_KEYS = ("odom", "cmd", "motors")

    def __init__(self, keys: Iterable[str], callback: Callable[[int, dict], None], max_pending: int = 50,
                 mode: str = "exact", max_age_ns: int = 50_000_000):
        self.all_keys = tuple(keys)
        self.mode = mode
        self.held = tuple(k for k in self.all_keys if mode == "latest" and k in self.HELD_KEYS)
        self.keys = tuple(k for k in self.all_keys if k not in self.held)
        self.user_callback = callback
        self.callback = self._with_held if self.held else callback
        self.max_age_ns = int(max_age_ns)
        self.max_pending = int(max_pending)
        self.latest: dict[str, tuple[int, Any]] = {}
        self.reset()
        self.dropped = 0
        self.completed = 0

    def _with_held(self, ns: int, slot: dict) -> None:
        for k in self.held:
            got = self.latest.get(k)
            if got is None or abs(ns - got[0]) > self.max_age_ns:
                self.dropped += 1
                return
            slot[k] = got[1]
        self.user_callback(ns, slot)

    def reset(self) -> None:
        self.pending: "OrderedDict[int, dict]" = OrderedDict()
        self.last_ns: int | None = None

    def add(self, key: str, ns: int, value) -> None:
        if key in self.held:
            self.latest[key] = (ns, value)
            return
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
        slot[key] = value
        if len(slot) == len(self.keys):
            while self.pending:
                k, s = self.pending.popitem(last=False)
                if k == ns:
                    break
                self.dropped += 1
            self.last_ns = ns
            self.completed += 1
            self.callback(ns, slot)


# ------------------------------------------------------------------ autopilot inputs at the edge
FRAMES = ("frd_ned", "flu_enu")
QOS_KINDS = ("reliable", "best_effort")
COMMAND_SOURCES = ("wrench", "motors")
MOTOR_UNITS = ("newton", "normalized")
OK, WARN, ERROR, STALE = 0, 1, 2, 3      # diagnostic_msgs/DiagnosticStatus levels
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


def input_qos(kind: str, depth: int = 100):
    """QoS of one input subscription: ``reliable`` (the pifdi graph's data QoS) or
    ``best_effort`` (sensor-data QoS as PX4's uXRCE-DDS bridge and MAVROS publish; it
    also matches reliable publishers). Keep-last ``depth``, volatile."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    if kind == "reliable":
        return data_qos(depth)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def imu_from_msg(m, frame: str = "frd_ned"):
    """sensor_msgs/Imu -> (gyro (1,3) FRD [rad/s], specific force (1,3) FRD [m/s^2],
    attitude (1,4) body FRD -> NED). ``frame='flu_enu'``: the message is REP-103."""
    from pifdi_estimators.frames import flu_enu_to_frd_ned_quat, flu_to_frd
    w, f, q = vec_from_msg(m.angular_velocity), vec_from_msg(m.linear_acceleration), quat_from_msg(m.orientation)
    if frame == "flu_enu":
        w, f, q = flu_to_frd(w), flu_to_frd(f), flu_enu_to_frd_ned_quat(q)
    return w, f, q


def velocity_ned_from_odom(m, frame: str = "frd_ned"):
    """nav_msgs/Odometry (twist in the child = body frame) -> velocity (1,3) NED [m/s],
    rotated with the odometry's own orientation."""
    from pifdi_estimators.frames import flu_enu_to_frd_ned_quat, flu_to_frd, quat_to_rotmat
    q = quat_from_msg(m.pose.pose.orientation)
    v_b = vec_from_msg(m.twist.twist.linear)
    if frame == "flu_enu":
        q, v_b = flu_enu_to_frd_ned_quat(q), flu_to_frd(v_b)
    return (quat_to_rotmat(q)[0] @ v_b[0])[None]


def wrench_cmd_from_msg_frame(w, frame: str = "frd_ned") -> np.ndarray:
    """Command wrench (geometry_msgs/Wrench, body frame) -> core wrench (1,4) [T N, tau FRD N m].
    FRD: force = [0, 0, -T]; FLU: force = [0, 0, +T], torque FLU."""
    if frame == "flu_enu":
        return np.array([[w.force.z, w.torque.x, -w.torque.y, -w.torque.z]], dtype=float)
    return wrench_cmd_from_msg(w)


class ThrustCurve:
    """Normalised motor output u in [0, 1] -> thrust f = f_max (a u + (1 - a) u^2) [N]
    (a = ``thrust_curve.linear_fraction``; PX4: a = 1 - THR_MDL_FAC)."""

    def __init__(self, f_max_n: float, linear_fraction: float):
        self.f_max_n, self.a = float(f_max_n), float(linear_fraction)

    def __call__(self, u):
        u = np.asarray(u, dtype=float)
        return self.f_max_n * (self.a * u + (1.0 - self.a) * u * u)


def motor_thrusts_from_msg(m, units: str, curve: ThrustCurve, n_motors: int) -> np.ndarray:
    """pifdi_msgs/MotorCommands -> per-motor thrust (1,N) [N] from ``thrust_n`` (units
    ``newton``) or from ``normalized`` through the thrust curve (units ``normalized``)."""
    raw = np.asarray(m.thrust_n if units == "newton" else m.normalized, dtype=float)
    if raw.size != n_motors:
        raise ValueError(f"{raw.size} motor values, the airframe has {n_motors} motors")
    return (raw if units == "newton" else curve(raw))[None]


# node-specific parameters of the estimator nodes: name -> (default, description)
EDGE_PARAMS: dict[str, tuple[Any, str]] = {
    "sync_queue_size": (50, "stamps buffered while pairing the inputs by exact stamp [-]"),
    "sync_mode": ("exact", "input pairing: exact (every input with the same stamp: the pifdi graph, its bags) or "
                           "latest (autopilot topics with their own stamps: odom and commands are taken as their "
                           "latest value within sync_max_age_s of each IMU / disturbance sample)"),
    "sync_max_age_s": (0.05, "latest pairing: the largest stamp difference accepted between an IMU (or "
                             "disturbance) sample and the held odometry/command values [s]"),
    "input_frame": ("frd_ned", "frame of the incoming imu/odom/cmd_wrench: frd_ned (body FRD, world NED: paper, "
                               "PX4) or flu_enu (REP-103 body FLU, world ENU: MAVROS); converted at the edge, "
                               "outputs stay FRD/NED"),
    "command_source": ("wrench", "where the command comes from: wrench (cmd_wrench, WrenchStamped) or motors "
                                 "(motor_commands through the allocation matrix)"),
    "motor_command_units": ("newton", "motor_commands field used: newton (thrust_n [N]) or normalized "
                                      "(normalized [0..1] through the thrust curve)"),
    "thrust_curve.max_thrust_n": (0.0, "thrust curve: per-motor thrust at u = 1 [N]; <= 0 = the airframe's "
                                       "(thrust_to_weight * m g / N)"),
    "thrust_curve.linear_fraction": (1.0, "thrust curve f = f_max (a u + (1 - a) u^2): a in [0, 1] [-] "
                                          "(PX4: 1 - THR_MDL_FAC)"),
    "stamp_reset_jump_s": (1.0, "a stamp jumping back by more than this resets the estimators (bag loop, sim "
                                "restart); smaller steps back are dropped as out of order [s]"),
    "stale_timeout_s": (2.0, "an input without messages for this long is STALE in /diagnostics, wall time [s]"),
    "diagnostic_period_s": (1.0, "period of /diagnostics publication, wall time [s]"),
    "rate_tolerance": (0.25, "an input whose stamp rate differs from fdi.rate_hz by more than this fraction is "
                             "WARN in /diagnostics [-]"),
    "hardware_id": ("pifdi_multirotor", "hardware_id of the diagnostic statuses (the vehicle)"),
}


def qos_param(key: str) -> str:
    return f"input_qos.{key}"


def declare_edge_parameters(node, names: Sequence[str], input_topics: Sequence[str]) -> dict[str, Any]:
    """Declare the node-specific parameters ``names`` (from EDGE_PARAMS) and
    ``input_qos.<topic>`` for each input; return them as a flat dict."""
    out = {}
    for n in names:
        default, desc = EDGE_PARAMS[n]
        out[n] = declare(node, n, default, desc)
    for t in input_topics:
        out[qos_param(t)] = declare(node, qos_param(t), "reliable",
                                    f"QoS of the '{t}' subscription: reliable, or best_effort (sensor-data QoS, "
                                    f"as PX4's uXRCE-DDS bridge and MAVROS publish)")
    return out


def edge_defaults(input_topics: Sequence[str] = ()) -> dict[str, Any]:
    d = {n: v for n, (v, _) in EDGE_PARAMS.items()}
    d.update({qos_param(t): "reliable" for t in input_topics})
    return d


def check_edge_options(opts: Mapping[str, Any]) -> None:
    """Refuse invalid node-specific values with the parameter's name (ParameterError)."""
    from pifdi_estimators.params import ParameterError

    def choice(name, allowed):
        if name in opts and opts[name] not in allowed:
            raise ParameterError(name, f"must be one of {', '.join(allowed)}, got {opts[name]!r}")

    choice("sync_mode", ("exact", "latest"))
    if "sync_max_age_s" in opts and not (isinstance(opts["sync_max_age_s"], (int, float))
                                          and 0 < float(opts["sync_max_age_s"]) < 10):
        raise ParameterError("sync_max_age_s", f"must be a number in (0, 10) s, got {opts['sync_max_age_s']!r}")

    def number(name, lo, lo_ok=False, hi=None):
        if name not in opts:
            return
        v = opts[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(name, f"must be a finite number, got {v!r}")
        if (v < lo) if lo_ok else (v <= lo):
            raise ParameterError(name, f"must be {'>=' if lo_ok else '>'} {lo}, got {v!r}")
        if hi is not None and v > hi:
            raise ParameterError(name, f"must be <= {hi}, got {v!r}")

    choice("input_frame", FRAMES)
    choice("command_source", COMMAND_SOURCES)
    choice("motor_command_units", MOTOR_UNITS)
    for k in opts:
        if k.startswith("input_qos."):
            choice(k, QOS_KINDS)
    number("sync_queue_size", 1, lo_ok=True)
    number("stamp_reset_jump_s", 0.0)
    number("stale_timeout_s", 0.0)
    number("diagnostic_period_s", 0.0)
    number("rate_tolerance", 0.0)
    number("thrust_curve.linear_fraction", 0.0, lo_ok=True, hi=1.0)
    if "thrust_curve.max_thrust_n" in opts:
        number("thrust_curve.max_thrust_n", -math.inf)


def thrust_curve_from(opts: Mapping[str, Any], airframe) -> ThrustCurve:
    f_max = float(opts.get("thrust_curve.max_thrust_n", 0.0))
    return ThrustCurve(f_max if f_max > 0 else airframe.f_max_n, float(opts.get("thrust_curve.linear_fraction", 1.0)))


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


class _InputStats:
    def __init__(self, topic: str):
        self.topic = topic
        self.received = 0
        self.accepted = 0
        self.rejected_nonfinite = 0
        self.dropped_order = 0
        self.last_ns: int | None = None
        self.last_wall: float | None = None
        self.win_n = 0                      # accepted in the current diagnostic window
        self.win_first_ns: int | None = None
        self.win_last_ns: int | None = None
        self.win_problems = 0               # rejected / dropped in the window
        self.rate_hz: float | None = None


class InputFrontEnd:
    """Every input of one estimator node, at the edge, before the core:

    * stamps: a duplicate or out-of-order stamp (per input) is dropped and counted; a jump
      back by more than ``stamp_reset_jump_s`` calls ``on_reset`` (the node resets its
      stages) and starts afresh;
    * values: ``extract(msg)`` turns a message into arrays (frame conversion included); a
      sample with a NaN / infinite value (or a malformed message) is rejected and counted,
      with a throttled warning; it never reaches the core;
    * pairing by exact stamp (:class:`StampSync`), then ``on_set(ns, {key: arrays})``;
    * health per input for /diagnostics: STALE after ``stale_timeout_s`` without a message
      (wall time), WARN when the stamp rate is off ``rate_hz`` by more than
      ``rate_tolerance`` or samples were rejected / dropped in the last period.
    """

    def __init__(self, inputs: Mapping[str, tuple[str, Callable]], on_set: Callable[[int, dict], None],
                 on_reset: Callable[[], None], opts: Mapping[str, Any], rate_hz: float, log: ThrottledLog):
        self.inputs = dict(inputs)             # key -> (topic, extract)
        self.stats = {k: _InputStats(t) for k, (t, _) in self.inputs.items()}
        self.sync = StampSync(self.inputs, on_set, int(opts.get("sync_queue_size", 50)),
                              mode=str(opts.get("sync_mode", "exact")),
                              max_age_ns=int(float(opts.get("sync_max_age_s", 0.05)) * 1e9))
        self.on_reset = on_reset
        self.jump_ns = int(float(opts.get("stamp_reset_jump_s", 1.0)) * 1e9)
        self.stale_s = float(opts.get("stale_timeout_s", 2.0))
        self.rate_hz = float(rate_hz)
        self.rate_tol = float(opts.get("rate_tolerance", 0.25))
        self.resets = 0
        self.log = log

    def set_topic(self, key: str, topic: str) -> None:
        self.stats[key].topic = topic

    def push(self, key: str, msg, now: float | None = None) -> None:
        import time
        st = self.stats[key]
        st.received += 1
        st.last_wall = time.monotonic() if now is None else now
        try:
            ns = stamp_ns(msg.header.stamp)
        except AttributeError:
            ns = None
        if ns is not None and st.last_ns is not None and ns <= st.last_ns:
            back = st.last_ns - ns
            if back > self.jump_ns:
                self.reset(f"stamp of '{st.topic}' jumped back by {back * 1e-9:.3f} s "
                           f"({st.last_ns * 1e-9:.3f} -> {ns * 1e-9:.3f} s)")
            else:
                st.dropped_order += 1
                st.win_problems += 1
                what = "duplicate" if back == 0 else "out-of-order"
                self.log.warn(f"order-{key}", f"'{st.topic}': {what} stamp {ns * 1e-9:.4f} s dropped "
                                              f"(last {st.last_ns * 1e-9:.4f} s; {st.dropped_order} so far)")
                return
        try:
            value = self.inputs[key][1](msg)
            arrays = value if isinstance(value, tuple) else (value,)
            finite = all(np.all(np.isfinite(a)) for a in arrays)
            reason = "NaN or infinite value"
        except (ValueError, TypeError, AttributeError, IndexError) as exc:
            finite, reason = False, str(exc)
        if ns is None or not finite:
            st.rejected_nonfinite += 1
            st.win_problems += 1
            self.log.warn(f"bad-{key}", f"'{st.topic}': sample rejected ({reason if ns is not None else 'no stamp'})"
                                        f"{f' at {ns * 1e-9:.4f} s' if ns is not None else ''}; "
                                        f"{st.rejected_nonfinite} rejected so far")
            if ns is not None:
                st.last_ns = ns
            return
        st.last_ns = ns
        st.accepted += 1
        st.win_n += 1
        if st.win_first_ns is None:
            st.win_first_ns = ns
        st.win_last_ns = ns
        self.sync.add(key, ns, value)

    def reset(self, why: str) -> None:
        self.resets += 1
        self.log.warn("reset", f"{why}: estimators reset (reset {self.resets})")
        for st in self.stats.values():
            st.last_ns = None
            st.win_n, st.win_first_ns, st.win_last_ns = 0, None, None
        self.sync.reset()
        self.on_reset()

    def is_stale(self, key: str, now: float) -> bool:
        st = self.stats[key]
        return st.last_wall is None or now - st.last_wall > self.stale_s

    def stale_inputs(self, now: float) -> list[str]:
        return [st.topic for k, st in self.stats.items() if self.is_stale(k, now)]

    def ever_received(self) -> bool:
        return any(st.received for st in self.stats.values())

    def input_levels(self, now: float, roll_window: bool = True) -> list[tuple[int, str, str, list]]:
        """One (level, topic, message, [(key, value)]) per input; closes the rate window."""
        out = []
        for k, st in self.stats.items():
            if st.win_n >= 2 and st.win_last_ns > st.win_first_ns:
                st.rate_hz = (st.win_n - 1) / ((st.win_last_ns - st.win_first_ns) * 1e-9)
            problems = []
            if st.last_wall is None:
                level, problems = STALE, ["no message yet"]
            elif now - st.last_wall > self.stale_s:
                level, problems = STALE, [f"no message for {now - st.last_wall:.1f} s"]
            else:
                level = OK
                if st.rate_hz is not None and abs(st.rate_hz / self.rate_hz - 1.0) > self.rate_tol:
                    level = WARN
                    problems.append(f"rate {st.rate_hz:.1f} Hz, expected {self.rate_hz:.1f} Hz")
                if st.win_problems:
                    level = WARN
                    problems.append(f"{st.win_problems} samples rejected or dropped")
            msg = "; ".join(problems) if problems else "ok"
            kv = [("topic", st.topic), ("rate_hz", f"{st.rate_hz:.2f}" if st.rate_hz is not None else "none"),
                  ("expected_rate_hz", f"{self.rate_hz:.2f}"), ("received", str(st.received)),
                  ("rejected_nonfinite", str(st.rejected_nonfinite)), ("dropped_out_of_order", str(st.dropped_order)),
                  ("resets", str(self.resets)),
                  ("last_stamp", f"{st.last_ns * 1e-9:.4f}" if st.last_ns is not None else "none")]
            out.append((level, st.topic, msg, kv))
            if roll_window:
                st.win_problems = 0
                if st.win_last_ns is not None:
                    st.win_n, st.win_first_ns = 1, st.win_last_ns
        return out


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


class OutputsReporter:
    """For a node that is not an estimator (the simulator, the bag player): publishes its
    :func:`outputs_status` on /diagnostics every ``period_s`` [s, wall] while it waits
    for its start, so a harness can see its writers match; :meth:`stop` at the start."""

    def __init__(self, node, pubs, hardware_id: str = "pifdi_multirotor", period_s: float = 0.25):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType
        self.node, self.pubs, self.hardware_id, self.Array = node, list(pubs), hardware_id, DiagnosticArray
        self.pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.timer = node.create_timer(period_s, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self) -> None:
        arr = self.Array(status=[outputs_status(self.node.get_name(), self.pubs, self.hardware_id)])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(arr)

    def stop(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
            self.node.destroy_timer(self.timer)
            self.timer = None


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


class EstimatorNodeBase:
    """Mixin for the three estimator nodes: declares the edge parameters, subscribes every
    input of ``self.est`` (an estimator object with ``inputs``, ``outputs``, ``front`` and
    ``timer_messages``) with its QoS, publishes its outputs and /diagnostics."""

    def setup_edge(self, est, opts) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType
        self.est = est
        self.DiagnosticArray = DiagnosticArray
        self.pubs = {name: self.create_publisher(typ, topic, data_qos()) for name, (topic, typ) in est.outputs.items()}
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        est.emit = lambda name, msg: self.pubs[name].publish(msg)
        from . import cdr
        pubs = self.pubs
        est.emit_wrench = lambda name, ns, frame, torque, force=(0.0, 0.0, 0.0): pubs[name].publish(
            cdr.wrench_stamped_bytes(ns, frame, force, torque))
        est.emit_vector3 = lambda name, ns, frame, v: pubs[name].publish(cdr.vector3_stamped_bytes(ns, frame, v))
        for key, (topic, typ) in est.input_types.items():
            qos = input_qos(opts[qos_param(topic)])
            if cdr.reader_for(typ) is not None:     # read from the CDR bytes (see cdr: rclpy's conversion costs more)
                sub = self.create_subscription(typ, topic, cdr.raw_callback(typ, est.handler(key)), qos, raw=True)
            else:
                sub = self.create_subscription(typ, topic, est.handler(key), qos)
            est.front.set_topic(key, sub.topic_name)
        self.create_timer(float(opts["diagnostic_period_s"]), self.publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish_diagnostics(self) -> None:
        import time
        now = time.monotonic()
        for name, msg in self.est.timer_messages(now):
            self.pubs[name].publish(msg)
        arr = self.DiagnosticArray(status=self.est.diagnostics(now)
                                   + [outputs_status(self.get_name(), self.pubs.values(), self.est.hardware_id)])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)


class Estimator:
    """An estimator node's logic without rclpy's Node: the edge (:class:`InputFrontEnd`),
    one core stage and its output messages. The node wraps it (:class:`EstimatorNodeBase`);
    the in-process bag analysis (pifdi_sim.graph.replay) chains the three directly.

    Subclasses set ``input_types`` {key: (topic, msg type)}, ``outputs`` {name: (topic,
    type)}, ``extractors`` {key: msg -> arrays} and implement ``step(ns, values)``."""

    node_name = "estimator"

    def __init__(self, opts: Mapping[str, Any], log, rate_hz: float, node_name: str | None = None):
        self.node_name = node_name or self.node_name
        self.opts = dict(opts)
        self.log = log if isinstance(log, ThrottledLog) else ThrottledLog(log)
        self.hardware_id = str(self.opts.get("hardware_id", "pifdi_multirotor"))
        self.emit: Callable[[str, Any], None] = lambda name, msg: None
        self.front = InputFrontEnd({k: (t, self.extractors[k]) for k, (t, _) in self.input_types.items()},
                                   self._on_set, self.reset, self.opts, rate_hz, self.log)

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

    def reset(self) -> None:
        raise NotImplementedError

    def step(self, ns: int, values: dict) -> None:
        raise NotImplementedError

    def timer_messages(self, now: float) -> list:
        return []

    def diagnostics(self, now: float) -> list:
        return [diagnostic_status(level, f"{self.node_name}: input {topic}", msg, kv, self.hardware_id)
                for level, topic, msg, kv in self.front.input_levels(now)]


def stamp_from_ns(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=int(ns) // 1_000_000_000, nanosec=int(ns) % 1_000_000_000)


def node_options(node, names: Sequence[str], topics_for: Callable[[Mapping[str, Any]], Sequence[str]]) -> dict:
    """Declare the edge parameters (then ``input_qos.<topic>`` for the topics the options
    select) and validate them; a bad value raises ParameterError naming it."""
    opts = declare_edge_parameters(node, names, ())
    check_edge_options(opts)
    opts.update(declare_edge_parameters(node, (), topics_for(opts)))
    check_edge_options(opts)
    return opts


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
    global _help_record
    out = sys.stdout if out is None else out
    prog = os.path.basename(args[0]) if args else node_name
    module = sys.modules.get(getattr(factory, "__module__", ""))
    doc = (module.__doc__ or "").strip() if module is not None else ""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
    _help_record = []
    node, refused = None, None
    try:
        rclpy.init(args=_ros_args(args))
        set_logger_level(node_name, LoggingSeverity.ERROR)
        try:
            node = factory()
        except Exception as exc:      # the parameters given (or their absence) were refused
            refused = str(exc)
        record = list(_help_record)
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
        _help_record = None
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
