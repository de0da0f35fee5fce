"""The battery voltage of an imported log: the reference voltage of the params file and the
thrust scale s(V) at the command stamps (pifdi_estimators.thrust_curve).

``thrust_curve.reference_voltage_v`` (the voltage at which f_max holds):

* ArduPilot with ``MOT_BAT_VOLT_MAX`` > 0: that voltage. ArduPilot then divides its outputs
  by its own lift_max = s(V) against it, so f_max s(V) c(u) is the thrust it asked for;
* else (ArduPilot without compensation, PX4): the median voltage of the first 5 s of
  flight (from the first command with every motor above 5 %), rounded to 0.01 V; the
  median of the whole log when no voltage falls in that window;
* no valid voltage in the log (no BAT / battery_status, or only <= 0): 0, no battery input.

s at a command's stamp is that of the latest valid voltage at or before it, 1 before the
first: what the estimator nodes compute when the bag is replayed (its /battery is written
before the commands at an equal stamp).
"""
from __future__ import annotations

import numpy as np

from pifdi_estimators.thrust_curve import battery_thrust_scale

from .common import FlightLog

IN_FLIGHT_FRACTION = 0.05       # every motor above this command: in flight (as thrust_to_weight)
FIRST_FLIGHT_S = 5.0            # the reference voltage's window from the start of flight [s]


def valid_voltages(log: FlightLog) -> np.ndarray:
    v = np.asarray(log.bat_voltage_v, dtype=float)
    return np.isfinite(v) & (v > 0.0)


def reference_voltage(log: FlightLog, u: np.ndarray) -> tuple[float, str]:
    """(thrust_curve.reference_voltage_v [V], where it comes from) for the log and its
    normalised commands ``u`` (n_out, N): the rules of the module docstring."""
    good = valid_voltages(log)
    if not good.any():
        return 0.0, "no battery voltage in the log: 0, f_max does not follow the voltage"
    v_max = float(log.params.get("MOT_BAT_VOLT_MAX", 0.0)) if log.autopilot == "ardupilot" else 0.0
    if v_max > 0.0:
        return round(v_max, 2), f"MOT_BAT_VOLT_MAX {v_max:g} V (ArduPilot compensates its outputs against it)"
    t, v = log.bat_t_us, log.bat_voltage_v
    flying = np.all(u > IN_FLIGHT_FRACTION, axis=1)
    if flying.any():
        t0 = int(log.out_t_us[np.argmax(flying)])
        sel = good & (t >= t0) & (t <= t0 + FIRST_FLIGHT_S * 1e6)
        if sel.any():
            return (round(float(np.median(v[sel])), 2),
                    f"median of the first {FIRST_FLIGHT_S:g} s of flight (from {t0 * 1e-6:.3f} s, {int(sel.sum())} "
                    "samples)")
    return round(float(np.median(v[good])), 2), "median of the whole log (no voltage in the first 5 s of flight)"


def scale_at(log: FlightLog, reference_voltage_v: float, linear_fraction: float, t_us: np.ndarray) -> np.ndarray:
    """s(V) at the stamps ``t_us`` [us]: of the latest valid voltage at or before each (1 before
    the first, and everywhere without a reference voltage or a voltage)."""
    t_us = np.asarray(t_us)
    if reference_voltage_v <= 0.0 or not valid_voltages(log).any():
        return np.ones(t_us.shape)
    s_b = battery_thrust_scale(log.bat_voltage_v, reference_voltage_v, linear_fraction)
    i = np.searchsorted(log.bat_t_us, t_us, side="right") - 1
    return np.where(i >= 0, s_b[np.maximum(i, 0)], 1.0)


def summary_line(log: FlightLog, reference_voltage_v: float, how: str, scale: np.ndarray) -> str:
    """The import summary's line on the reference voltage and the voltage's range."""
    good = valid_voltages(log)
    if not good.any():
        return f"thrust_curve.reference_voltage_v 0: {how}"
    v = log.bat_voltage_v[good]
    return (f"thrust_curve.reference_voltage_v {reference_voltage_v:g} V: {how}; voltage {v.max():.2f} to "
            f"{v.min():.2f} V, thrust scale s(V) {scale.max():.3f} to {scale.min():.3f} at the commands")
