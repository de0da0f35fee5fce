"""The motors' thrust curve: normalised output u in [0, 1] -> thrust [N], and its battery-voltage scale.

Per motor (ArduPilot's model, AP_MotorsMulticopter: ``thrust_curve_and_volt_scaling`` and
``update_lift_max_from_batt_voltage``)::

    f = f_max s(V) (a u + (1 - a) u^2)          [N]
    s(V) = a v + (1 - a) v^2,  v = V / V_ref    [-]

with f_max the motor's maximum thrust at the reference voltage V_ref
(``thrust_curve.max_thrust_n``, ``thrust_curve.reference_voltage_v``) and a
``thrust_curve.linear_fraction`` (ArduPilot: 1 - MOT_THST_EXPO; PX4: 1 - THR_MDL_FAC). s is
the same for every motor (one battery). Physically the thrust follows the voltage whether or
not the autopilot compensates for it: compensation (ArduPilot's MOT_BAT_VOLT_MAX > 0) only
changes the outputs it logs.
"""
from __future__ import annotations

import math

import numpy as np


def battery_thrust_scale(voltage_v, reference_voltage_v: float, linear_fraction: float, last_scale: float = 1.0):
    """Thrust scale s(V) = a v + (1 - a) v^2, v = V / V_ref [-], of battery voltage(s) ``voltage_v`` [V].

    ``voltage_v`` a scalar or a 1-D time series (in time order). An invalid voltage (NaN,
    infinite, or <= 0: an unmeasured or disconnected battery) keeps the last valid scale: in
    a series the scale is carried forward from the previous valid sample, and ``last_scale``
    (default 1: f_max as given) stands before the first one (a scalar: returned as is).
    ``reference_voltage_v`` 0 means no battery input: s = 1 everywhere.

    Returns a float for a scalar, else an array of ``voltage_v``'s shape. ValueError for a
    negative or non-finite reference or a linear fraction outside [0, 1]."""
    ref, a = float(reference_voltage_v), float(linear_fraction)
    if not math.isfinite(ref) or ref < 0.0:
        raise ValueError(f"reference voltage must be >= 0 V (0: no battery input), got {reference_voltage_v}")
    if not 0.0 <= a <= 1.0:
        raise ValueError(f"linear fraction must be in [0, 1], got {linear_fraction}")
    scalar = np.ndim(voltage_v) == 0
    v = np.atleast_1d(np.asarray(voltage_v, dtype=float))
    if v.ndim != 1:
        raise ValueError(f"voltage must be a scalar or a 1-D series, got shape {v.shape}")
    if ref == 0.0:
        s = np.ones_like(v)
    else:
        good = np.isfinite(v) & (v > 0.0)
        x = np.where(good, v, ref) / ref
        s_good = a * x + (1.0 - a) * x * x
        idx = np.where(good, np.arange(v.size), -1)
        np.maximum.accumulate(idx, out=idx)                 # index of the last valid sample so far
        s = np.where(idx >= 0, s_good[np.maximum(idx, 0)], float(last_scale))
    return float(s[0]) if scalar else s


class ThrustCurve:
    """Normalised motor output u in [0, 1] -> thrust f = f_max (a u + (1 - a) u^2) [N]
    (a = ``thrust_curve.linear_fraction``; PX4: a = 1 - THR_MDL_FAC), at the reference voltage."""

    def __init__(self, f_max_n: float, linear_fraction: float):
        self.f_max_n, self.a = float(f_max_n), float(linear_fraction)

    def __call__(self, u):
        u = np.asarray(u, dtype=float)
        return self.f_max_n * (self.a * u + (1.0 - self.a) * u * u)


class BatteryScale:
    """The held battery thrust scale s(V) of the latest valid voltage (one vehicle).

    ``update(voltage_v)`` takes a new voltage [V]; an invalid one (NaN, <= 0) keeps the last
    valid scale and is counted. Before the first valid voltage s = 1 (f_max as given, the
    thrust at the reference voltage) and ``valid`` is False."""

    def __init__(self, reference_voltage_v: float, linear_fraction: float):
        if not float(reference_voltage_v) > 0.0:
            raise ValueError(f"reference voltage must be > 0 V for a battery input, got {reference_voltage_v}")
        battery_thrust_scale(reference_voltage_v, reference_voltage_v, linear_fraction)    # checks the arguments
        self.reference_voltage_v, self.a = float(reference_voltage_v), float(linear_fraction)
        self.reset()

    def reset(self) -> None:
        self.scale = 1.0                    # s [-]
        self.voltage_v = float("nan")       # the last valid voltage [V]
        self.valid = False                  # a valid voltage has been received
        self.invalid = 0                    # invalid voltages received (kept the last scale)

    def update(self, voltage_v: float) -> float:
        v = float(voltage_v)
        if math.isfinite(v) and v > 0.0:
            self.scale = battery_thrust_scale(v, self.reference_voltage_v, self.a)
            self.voltage_v, self.valid = v, True
        else:
            self.invalid += 1
        return self.scale


class BatteryThrustCurve:
    """``ThrustCurve`` with f_max scaled by the held battery scale: f = f_max s(V) (a u + (1 - a) u^2) [N]."""

    def __init__(self, curve: ThrustCurve, battery: BatteryScale):
        self.curve, self.battery = curve, battery

    @property
    def f_max_n(self) -> float:
        return self.curve.f_max_n * self.battery.scale

    def __call__(self, u):
        return self.battery.scale * self.curve(u)
