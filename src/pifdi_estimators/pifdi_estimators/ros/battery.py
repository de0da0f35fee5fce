"""The ``battery`` input of the nodes that turn normalised motor commands into thrust.

With ``thrust_curve.reference_voltage_v`` > 0 and normalised motor commands
(``motor_command_units: normalized``; for the wind EKF and the DOB also ``command_source:
motors``) the node subscribes ``battery`` (sensor_msgs/BatteryState) and its thrust curve
becomes f = f_max s(V) (a u + (1 - a) u^2), s(V) of the latest valid ``voltage``
(:mod:`pifdi_estimators.thrust_curve`). The voltage is held, not paired: each motor command
is converted with the scale of the last voltage received before it, however old.

Silent battery: until the first valid voltage s = 1 (f_max as given: the thrust at the
reference voltage); the detector runs on. The input's /diagnostics status says so (STALE
"no message yet ... thrust scale 1"), and, once voltages came, the scale and voltage in use
(STALE when silent for ``stale_timeout_s``: the scale is held). A NaN / infinite voltage is
rejected at the edge (counted); a voltage <= 0 (not measured) keeps the last scale, counted
as ``invalid_voltages`` (WARN). Off (0, the default): no subscription, the plain curve.
"""
from __future__ import annotations

from typing import Any, Mapping

from ..thrust_curve import BatteryScale, BatteryThrustCurve, ThrustCurve
from .diagnostics import OK, STALE, WARN, ThrottledLog

KEY = "battery"


def battery_voltage_from_msg(m) -> float:
    """sensor_msgs/BatteryState -> its ``voltage`` [V]."""
    return float(m.voltage)


def reference_voltage_v(opts: Mapping[str, Any]) -> float:
    return float(opts.get("thrust_curve.reference_voltage_v", 0.0))


def converts_normalized(opts: Mapping[str, Any], command_source: bool) -> bool:
    """The node turns ``motor_commands.normalized`` into thrust (``command_source`` : the node
    also takes the command wrench instead, with ``command_source: wrench``)."""
    motors = not command_source or opts.get("command_source", "wrench") == "motors"
    return motors and opts.get("motor_command_units", "newton") == "normalized"


def uses_battery(opts: Mapping[str, Any], command_source: bool) -> bool:
    """The node subscribes ``battery``: a reference voltage and normalised motor commands."""
    return reference_voltage_v(opts) > 0.0 and converts_normalized(opts, command_source)


class BatteryInput:
    """The held voltage of the ``battery`` input, as an :class:`InputFrontEnd` side input."""

    def __init__(self, opts: Mapping[str, Any]):
        self.scale = BatteryScale(reference_voltage_v(opts), float(opts.get("thrust_curve.linear_fraction", 1.0)))

    def curve(self, curve: ThrustCurve) -> BatteryThrustCurve:
        """``curve`` with f_max scaled by the held s(V)."""
        return BatteryThrustCurve(curve, self.scale)

    def register(self, est) -> None:
        """Add the input to an estimator's ``input_types``, ``extractors`` and ``side_inputs``
        (before :class:`Estimator`'s ``__init__`` builds the front end)."""
        from sensor_msgs.msg import BatteryState
        est.input_types[KEY] = (KEY, BatteryState)
        est.extractors[KEY] = battery_voltage_from_msg
        est.side_inputs = {**getattr(est, "side_inputs", {}), KEY: self}

    def update(self, ns: int, voltage_v: float) -> None:
        self.scale.update(voltage_v)

    def reset(self) -> None:
        self.scale.reset()

    def annotate(self, level: int, msg: str, kv: list) -> tuple[int, str, list]:
        """The input's status with the thrust scale in use."""
        b = self.scale
        if not b.valid:
            msg = f"{msg}; no valid voltage yet: thrust scale 1 (f_max as given)"
        else:
            held = " held" if level == STALE else ""
            msg = f"{msg}; thrust scale{held} {b.scale:.4f} at {b.voltage_v:.3f} V"
        if b.invalid:
            level = WARN if level == OK else level
            msg = f"{msg}; {b.invalid} voltages <= 0 ignored (scale held)"
        kv = kv + [("voltage_v", f"{b.voltage_v:.4f}" if b.valid else "none"),
                   ("reference_voltage_v", f"{b.reference_voltage_v:.4f}"), ("thrust_scale", f"{b.scale:.6f}"),
                   ("invalid_voltages", str(b.invalid))]
        return level, msg, kv


def scaled_curve(battery: BatteryInput | None, curve: ThrustCurve):
    """``curve``, scaled by the battery's s(V) when there is a battery input."""
    return curve if battery is None else battery.curve(curve)


def battery_input(opts: Mapping[str, Any], command_source: bool, log) -> BatteryInput | None:
    """The node's ``battery`` input when :func:`uses_battery`, else None (absent). A reference
    voltage that cannot apply (commands in newtons, or a command wrench) is said once and
    ignored. ``command_source``: the node takes ``command_source`` (wind EKF, DOB)."""
    if uses_battery(opts, command_source):
        return BatteryInput(opts)
    if reference_voltage_v(opts) > 0.0:
        logger = log.logger if isinstance(log, ThrottledLog) else log
        logger.warning(f"thrust_curve.reference_voltage_v {reference_voltage_v(opts):g} V ignored: no normalised "
                       "motor commands to scale (motor_command_units newton or command_source wrench)")
    return None
