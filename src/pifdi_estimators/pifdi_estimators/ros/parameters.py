"""ROS 2 parameters of the nodes, declared from the parameter schema (:mod:`pifdi_estimators.schema`).

Each parameter is declared (read-only unless the schema marks it ``live``: see
:mod:`.live`) with its type, its description (unit, range,
choices) and, for numbers, a ``FloatingPointRange`` / ``IntegerRange``, so
``ros2 param describe`` shows what ``docs/parameters.md`` lists. A parameter given to a
node that its schema does not know is refused by name, with the closest known name
(:func:`refuse_unknown_parameters`). The declarations are recorded for ``--help``.
"""
from __future__ import annotations

import sys
from typing import Any, Callable, Mapping, Sequence

from ..config import SECTIONS as CONFIG_SECTIONS
from ..params import ParameterError
from ..schema import ESTIMATOR_SCHEMA, Param, Schema
from .qos import qos_param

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


# ------------------------------------------------------------------ parameters from the schema
#: parameters every rclpy node may be given besides its own
ROS_BUILTIN = ("use_sim_time", "start_type_description_service")

_FLOAT_MAX = sys.float_info.max
_INT_MAX = 2 ** 63 - 1


def descriptor_for(p: Param):
    """The ROS 2 descriptor of a schema parameter: its type, its description with unit and
    range, the range as ``FloatingPointRange`` / ``IntegerRange``, the choices as
    ``additional_constraints``; read-only unless the schema marks it ``live``."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
    types = {"double": ParameterType.PARAMETER_DOUBLE, "int": ParameterType.PARAMETER_INTEGER,
             "bool": ParameterType.PARAMETER_BOOL, "string": ParameterType.PARAMETER_STRING,
             "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
             "string_array": ParameterType.PARAMETER_STRING_ARRAY}
    unit = f" [{p.unit}]" if p.unit not in ("", "-") else ""
    extra = (" (experimental)" if p.experimental else "") + (" (live: ros2 param set)" if p.live else "")
    d = ParameterDescriptor(name=p.name, type=types[p.type], description=f"{p.description}{unit}{extra}",
                            read_only=not p.live, additional_constraints=p.range_text())
    if p.type == "double" and (p.min is not None or p.max is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=-_FLOAT_MAX if p.min is None else float(p.min),
            to_value=_FLOAT_MAX if p.max is None else float(p.max), step=0.0)]
    elif p.type == "int" and (p.min is not None or p.max is not None):
        d.integer_range = [IntegerRange(from_value=-_INT_MAX if p.min is None else int(p.min),
                                        to_value=_INT_MAX if p.max is None else int(p.max), step=1)]
    return d


def declare_param(node, p: Param) -> Any:
    """Declare one schema parameter on ``node``; returns its value, checked against the schema.
    A value of the wrong type or out of range raises ParameterError naming it."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    default = list(p.default) if isinstance(p.default, tuple) else p.default
    d = descriptor_for(p)
    try:
        value = node.declare_parameter(p.name, default, d).value
    except InvalidParameterTypeException:
        given = _given(node, p.name)
        if p.type == "double" and isinstance(given, int) and not isinstance(given, bool):
            p.check(float(given))     # out of range: say so first
            raise ParameterError(p.name, f"expected a double, got the integer {given} (write {given}.0)") from None
        raise ParameterError(p.name, f"expected type {p.type}, got {given!r}") from None
    except InvalidParameterValueException:
        p.check(_given(node, p.name))     # raises the schema's message ("must be > 0, got -1.0")
        raise ParameterError(p.name, f"must be in {p.range_text()}") from None
    if hasattr(value, "tolist"):
        value = value.tolist()
    elif isinstance(value, tuple):
        value = list(value)
    p.check(value)
    _record_declaration(p.name, value, d.description + (f" {p.range_text()}" if p.range_text() else ""))
    return value


def _given(node, name: str) -> Any:
    """The value given to the node for ``name`` (-p, --params-file), None if none."""
    given = getattr(node, "_parameter_overrides", {}).get(name)    # rclpy: no public accessor
    return None if given is None else given.value


def declare_schema_parameters(node, schema: Schema, sections: Sequence[str] = (), names: Sequence[str] = ()):
    """Declare every parameter of ``schema`` in ``sections`` (first name component) and the
    ``names`` given; returns ``{name: value}``."""
    out = {}
    for p in schema:
        if p.section in sections or p.name in names:
            out[p.name] = declare_param(node, p)
    return out


def refuse_unknown_parameters(node, schema: Schema) -> None:
    """Raise ParameterError for a parameter given to the node (``-p``, ``--params-file``)
    that ``schema`` does not know (foreign sections and ROS's own names excepted), naming
    the closest known name."""
    given = getattr(node, "_parameter_overrides", {})   # rclpy keeps them there; no public accessor
    for name in given:
        if name in ROS_BUILTIN or name.startswith("qos_overrides."):
            continue
        if name not in schema and not schema.is_foreign(name):
            raise schema.unknown_error(name, f"the parameters of node '{node.get_name()}'")


# The sections every estimator node declares: all of FdiConfig's and the airframe. Each node
# builds the whole FdiConfig, whose checks span sections (dob.tau_s and the wind EKF's
# bandwidths against fdi.rate_hz) and whose stages read across them (the isolator's lead
# test reads dob.tau_s), so each gets every value, as the in-process run does; a section
# left out would silently stay at its schema default in that node.
MODEL_SECTIONS = ("airframe",) + CONFIG_SECTIONS


def declare_model_parameters(node, prefixes: Sequence[str], schema: Schema = ESTIMATOR_SCHEMA,
                             known: Schema | None = None) -> dict[str, Any]:
    """Refuse the unknown parameters given to ``node`` (against ``known``, default
    ``schema``), then declare every ``schema`` parameter whose section is in ``prefixes``;
    returns ``{name: value}``."""
    refuse_unknown_parameters(node, schema if known is None else known)
    return declare_schema_parameters(node, schema, sections=prefixes)


def node_options(node, names: Sequence[str], topics_for: Callable[[Mapping[str, Any]], Sequence[str]]) -> dict:
    """Declare the edge parameters ``names``, then ``input_qos.<topic>`` for the topics the
    options select; a bad value raises ParameterError naming it."""
    opts = declare_schema_parameters(node, ESTIMATOR_SCHEMA, names=names)
    opts.update(declare_schema_parameters(node, ESTIMATOR_SCHEMA, names=[qos_param(t) for t in topics_for(opts)]))
    return opts


#: the sections of the estimator nodes' edge options ("": the flat names, e.g. stale_timeout_s)
EDGE_SECTIONS = ("", "thrust_curve", "input_limits")


def edge_defaults(input_topics: Sequence[str] = ()) -> dict[str, Any]:
    """The estimator nodes' edge options at their defaults (in-process replay)."""
    qos = {qos_param(t) for t in input_topics}
    return {p.name: p.default for p in ESTIMATOR_SCHEMA
            if p.section in EDGE_SECTIONS or p.name in qos}


def check_edge_options(opts: Mapping[str, Any]) -> None:
    """Refuse an unknown or invalid edge option (ParameterError naming it)."""
    ESTIMATOR_SCHEMA.validate(opts, where="the edge options")
