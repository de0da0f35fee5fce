"""Estimator settings that follow a log's IMU rate.

The defaults are the paper's, for a 500 Hz IMU (dob.tau_s 0.02 s = 10 samples, a
5-sample debounce = 10 ms). Autopilot logs carry 25-250 Hz; at 25 Hz a 20 ms observer is
shorter than one sample (FdiConfig refuses it) and 5 samples are 0.2 s. So, for an IMU
interval dt = 1 / rate_hz::

    dob.tau_s                   = max(0.02, 2 dt)         the observer spans at least two samples
    wind_ekf.bandwidth_rad_s    = 1 / dob.tau_s           matched to the DOB (the default's rule)
    isolation.severity_delay_s  = max(0.06, 3 dob.tau_s)  the DOB has settled
    detector.debounce_samples   = clip(round(0.1 s / dt), 2, 5)   at most 0.1 s, at least 2 samples
                                  or, for an observer longer than 0.1 s, ceil(tau_s / dt)
    airborne.min_thrust_fraction = 0.6                    no detection on the ground ...
    airborne.settle_s           = max(2 s, 3 dob.tau_s)   ... nor before the observer has forgotten it

An observer longer than 0.1 s is one pifdi-identify chose because the vehicle's residual
was too noisy with the short one (:data:`pifdi_sim.logs.identify.OBSERVER_LADDER_S`). Its
output is a running mean over about tau_s, so consecutive samples within tau_s are one piece
of evidence, not several, and an excursion of the vehicle's own (a take-off transient, a
trim that wanders) lasts about tau_s too: the debounce then spans one time constant, not
0.1 s. Alone that would cost a large fault latency: it crosses the threshold early in the
observer's rise (about 0.1 tau_s for ten times the threshold) and would wait tau_s more. So
such an observer also gets the CUSUM of :mod:`pifdi_estimators.detection` on the excess over
the threshold (drift 1), with the limit half a time constant::

    detector.sequential = cusum, cusum_drift = 1.0, cusum_limit_s = 0.5 tau_s
    g = sum max(0, stat / thr - 1) dt > 0.5 tau_s       declares

A residual held at k times the threshold is declared 0.5 tau_s / (k - 1) after it crosses
(0.11 s at ten times, for tau_s 2 s); one just over the threshold by the debounce, tau_s
after. On the real quad's good flights (observers 2 and 4 s), the largest g of one flight
with the other's params was 0.52 s, against the 1 s limit of straight_good_1's file; on the
cut flights g reached 3.0-82 s. Both limits were chosen on these flights.

At 500 Hz this gives the defaults back (except the airborne gate, which a log needs: it
holds take-off, landing and ground contact).

Besides the rate, a log gets the loss-or-gain sign test (``isolation.sign_test``, with the
wind EKF's air data it reads): an autopilot's motor can also over-produce (ArduPilot SITL's
passthrough first drives the motor *up*), and the paper's loss-only eq. 6 then names the
motor mirrored to it (:data:`LOG_FEATURES`).
"""
from __future__ import annotations

import math
from typing import Any

AIRBORNE_FRACTION = 0.6
AIRBORNE_SETTLE_S = 2.0
DEBOUNCE_MAX_S = 0.1        # the rate rule's debounce at most [s]; a longer observer's debounce spans it
LONG_OBSERVER_CUSUM_LIMIT = 0.5   # ... and its CUSUM on the excess over the threshold declares at this x tau_s


def debounce_samples(rate_hz: float, tau_s: float) -> int:
    """detector.debounce_samples for an IMU at ``rate_hz`` and the observer ``tau_s`` (module docstring)."""
    dt = 1.0 / float(rate_hz)
    if tau_s > DEBOUNCE_MAX_S:
        return int(max(2, math.ceil(tau_s / dt - 1e-3)))      # (tau_s is rounded to 0.1 ms)
    return int(min(5, max(2, round(DEBOUNCE_MAX_S / dt))))


def observer_settings(tau_s: float, rate_hz: float | None = None) -> dict[str, Any]:
    """dob.tau_s and what follows it (module docstring): the wind EKF's bandwidth, the
    severity delay, the airborne settling time and, with ``rate_hz``, the debounce."""
    tau = round(float(tau_s), 4)
    out = {"dob.tau_s": tau, "wind_ekf.bandwidth_rad_s": round(1.0 / tau, 3),
           "isolation.severity_delay_s": round(max(0.06, 3.0 * tau), 4),
           "airborne.settle_s": round(max(AIRBORNE_SETTLE_S, 3.0 * tau), 4)}
    if rate_hz is not None:
        out["detector.debounce_samples"] = debounce_samples(rate_hz, tau)
        if tau > DEBOUNCE_MAX_S:
            out.update({"detector.sequential": "cusum", "detector.cusum_drift": 1.0,
                        "detector.cusum_limit_s": round(LONG_OBSERVER_CUSUM_LIMIT * tau, 4)})
    return out


LOG_FEATURES = {"isolation.sign_test": True, "wind_ekf.publish_air_data": True}


def log_settings(rate_hz: float) -> dict[str, Any]:
    """What pifdi-import writes for a log: :func:`rate_matched` and :data:`LOG_FEATURES`."""
    return {**rate_matched(rate_hz), **LOG_FEATURES}


def rate_matched(rate_hz: float) -> dict[str, Any]:
    """The settings of the module docstring for an IMU at ``rate_hz``."""
    dt = 1.0 / float(rate_hz)
    return {**observer_settings(max(0.02, 2.0 * dt), rate_hz), "airborne.min_thrust_fraction": AIRBORNE_FRACTION}
