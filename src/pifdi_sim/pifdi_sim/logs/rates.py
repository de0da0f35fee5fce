"""Estimator settings that follow a log's IMU rate.

The defaults are the paper's, for a 500 Hz IMU (dob.tau_s 0.02 s = 10 samples, a
5-sample debounce = 10 ms). Autopilot logs carry 25-250 Hz; at 25 Hz a 20 ms observer is
shorter than one sample (FdiConfig refuses it) and 5 samples are 0.2 s. So, for an IMU
interval dt = 1 / rate_hz::

    dob.tau_s                   = max(0.02, 2 dt)         the observer spans at least two samples
    wind_ekf.bandwidth_rad_s    = 1 / dob.tau_s           matched to the DOB (the default's rule)
    isolation.severity_delay_s  = max(0.06, 3 dob.tau_s)  the DOB has settled
    detector.debounce_samples   = clip(round(0.1 s / dt), 2, 5)   at most 0.1 s, at least 2 samples
    airborne.min_thrust_fraction = 0.6                    no detection on the ground ...
    airborne.settle_s           = max(2 s, 3 dob.tau_s)   ... nor before the observer has forgotten it

At 500 Hz this gives the defaults back (except the airborne gate, which a log needs: it
holds take-off, landing and ground contact).

Besides the rate, a log gets the loss-or-gain sign test (``isolation.sign_test``, with the
wind EKF's air data it reads): an autopilot's motor can also over-produce (ArduPilot SITL's
passthrough first drives the motor *up*), and the paper's loss-only eq. 6 then names the
motor mirrored to it (:data:`LOG_FEATURES`).
"""
from __future__ import annotations

from typing import Any

AIRBORNE_FRACTION = 0.6
AIRBORNE_SETTLE_S = 2.0


def observer_settings(tau_s: float) -> dict[str, Any]:
    """dob.tau_s and what follows it (module docstring): the wind EKF's bandwidth, the
    severity delay, the airborne settling time."""
    tau = round(float(tau_s), 4)
    return {"dob.tau_s": tau, "wind_ekf.bandwidth_rad_s": round(1.0 / tau, 3),
            "isolation.severity_delay_s": round(max(0.06, 3.0 * tau), 4),
            "airborne.settle_s": round(max(AIRBORNE_SETTLE_S, 3.0 * tau), 4)}


LOG_FEATURES = {"isolation.sign_test": True, "wind_ekf.publish_air_data": True}


def log_settings(rate_hz: float) -> dict[str, Any]:
    """What pifdi-import writes for a log: :func:`rate_matched` and :data:`LOG_FEATURES`."""
    return {**rate_matched(rate_hz), **LOG_FEATURES}


def rate_matched(rate_hz: float) -> dict[str, Any]:
    """The settings of the module docstring for an IMU at ``rate_hz``."""
    dt = 1.0 / float(rate_hz)
    return {**observer_settings(max(0.02, 2.0 * dt)),
            "detector.debounce_samples": int(min(5, max(2, round(0.1 / dt)))),
            "airborne.min_thrust_fraction": AIRBORNE_FRACTION}
