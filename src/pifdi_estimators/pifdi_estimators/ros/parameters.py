"""ROS parameters of the nodes: the model parameters declared from config/*.yaml (with
their comments as descriptions), the node-specific (edge) parameters, their defaults and
checks, and the declarations recorded for ``--help``."""
from __future__ import annotations

import math
import re
from functools import lru_cache
from typing import Any, Callable, Mapping, Sequence

from .qos import QOS_KINDS, qos_param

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


def start_recording_declarations() -> list[tuple[str, Any, str]]:
    """From now on every declaration is recorded (for ``--help``); returns the list."""
    global _help_record
    _help_record = []
    return _help_record


def stop_recording_declarations() -> None:
    global _help_record
    _help_record = None


FRAMES = ("frd_ned", "flu_enu")
COMMAND_SOURCES = ("wrench", "motors")
MOTOR_UNITS = ("newton", "normalized")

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


def node_options(node, names: Sequence[str], topics_for: Callable[[Mapping[str, Any]], Sequence[str]]) -> dict:
    """Declare the edge parameters (then ``input_qos.<topic>`` for the topics the options
    select) and validate them; a bad value raises ParameterError naming it."""
    opts = declare_edge_parameters(node, names, ())
    check_edge_options(opts)
    opts.update(declare_edge_parameters(node, (), topics_for(opts)))
    check_edge_options(opts)
    return opts
