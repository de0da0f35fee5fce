"""Live tuning: ``ros2 param set`` on a running estimator node, checked against the schema.

The schema marks the parameters settable on a running node (``live``,
:data:`pifdi_estimators.schema.LIVE_PARAMETERS`: the detector's threshold, debounce and axis
weights, the stale timeout). A node declares those it uses writable; each change goes
through its core (:meth:`Estimator.tune <pifdi_estimators.ros.runner.Estimator.tune>`: the
isolator stage's :meth:`~pifdi_estimators.isolator.stage.IsolatorStage.tune`, the front
end's stale timeout), in force from the next sample, logged and shown on /diagnostics
("<node>: live parameters"). Everything else is refused with the reason:

* a read-only parameter: ``"airframe.mass_kg is read-only: the mixer and the airframe model
  are built at start-up; live-settable: ..."`` (:func:`~pifdi_estimators.schema.read_only_reason`);
* a live parameter this node does not use (``detector.*`` on the DOB);
* a value of the wrong type or out of the schema's range, with the schema's message;
* a value the core refuses (all axis weights 0, a threshold with the airspeed schedule on).

This module holds no rclpy: the node (:class:`~.runner.EstimatorNodeBase`) calls
:meth:`LiveParameters.refusal` and :meth:`LiveParameters.apply` from its
``set_parameters_atomically``.
"""
from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

from ..params import ParameterError
from ..schema import ESTIMATOR_SCHEMA, Schema, read_only_reason
from .diagnostics import OK, diagnostic_status


def _plain(value: Any) -> Any:
    """A parameter value as a plain Python value (rclpy gives arrays as array.array)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    return list(value) if isinstance(value, tuple) else value


class LiveParameters:
    """The live parameters of one node: ``names`` (those it uses), their current
    ``values``, ``tune(changes)`` the core setter (raises ValueError naming a bad value,
    changing nothing), ``log`` a logger (``info``)."""

    def __init__(self, node_name: str, names: Sequence[str], values: Mapping[str, Any],
                 tune: Callable[[dict], None], log, schema: Schema = ESTIMATOR_SCHEMA):
        self.node_name, self.names, self.schema, self.tune, self.log = node_name, tuple(names), schema, tune, log
        self.values = {n: _plain(values[n]) for n in self.names}
        self.changes = 0
        self.last_change = "none"

    def refusal(self, name: str, value: Any, ros_type: str | None = None) -> str | None:
        """Why setting ``name`` to ``value`` (of ROS type ``ros_type``: a schema type name,
        None: not checked) is refused; None: accepted by the schema (the core may still
        refuse it in :meth:`apply`). A name the schema does not know is left to rclpy."""
        if name not in self.schema:
            return None
        p = self.schema[name]
        if not p.live:
            return read_only_reason(name)
        if name not in self.names:
            return f"{name} has no effect in node '{self.node_name}': it is another node's (the fault isolator's)"
        value = _plain(value)
        if ros_type is not None and ros_type != p.type:
            hint = f" (write {value}.0)" if p.type == "double" and ros_type == "int" else ""
            return f"parameter '{name}': expected type {p.type}, got {ros_type} {value!r}{hint}"
        try:
            p.check(value)
        except ParameterError as exc:
            return str(exc)
        return None

    def apply(self, changes: Mapping[str, Any]) -> str | None:
        """Set ``changes`` {name: value} (each passed :meth:`refusal`) through the core, all
        or none; returns the core's refusal, None when set (logged)."""
        new = {n: _plain(v) for n, v in changes.items()}
        try:
            self.tune(new)
        except ValueError as exc:       # ParameterError included
            return str(exc)
        text = ", ".join(f"{n} {self.values[n]} -> {v}" for n, v in new.items())
        self.values.update(new)
        self.changes += 1
        self.last_change = text
        self.log.info(f"live parameter set: {text} (in force from the next sample)")
        return None

    def status(self, hardware_id: str):
        """DiagnosticStatus "<node>: live parameters": each live parameter's value in force,
        the number of accepted changes and the last one."""
        kv = [(n, self.values[n]) for n in self.names] + [("changes", self.changes),
                                                          ("last_change", self.last_change)]
        msg = (f"{self.changes} live change(s); last: {self.last_change}" if self.changes
               else "at start-up values")
        return diagnostic_status(OK, f"{self.node_name}: live parameters", msg, kv, hardware_id)
