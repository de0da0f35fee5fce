"""The replay's output for flight logs (pifdi_sim.graph.log_report and pifdi-replay's log
options) on real rosidl FaultStatus / DiagnosticArray messages built here; no DDS."""
from __future__ import annotations

import math

import pytest


def _status(t_s, detected=False, motor=0, kind=0, frac=0.0, sev_n=0.0, resid=0.1, thr=0.3, t_det=None,
            message=""):
    from pifdi_msgs.msg import FaultStatus
    from pifdi_estimators.ros.conversions import to_stamp
    s = FaultStatus()
    s.header.stamp = to_stamp(t_s)
    s.state = FaultStatus.STATE_FAULT if detected else FaultStatus.STATE_OK
    s.detected, s.faulty_motor, s.fault_kind = bool(detected), int(motor), int(kind)
    s.severity_fraction, s.severity_n = float(frac), float(sev_n)
    s.residual_norm_n_m, s.threshold_n_m = float(resid), float(thr)
    s.isolation_scores = [0.0] * 6
    if t_det is not None:
        s.detection_time = to_stamp(t_det)
    s.message = message
    return s


def test_the_isolator_line_says_n_a_not_nan_for_a_severity_that_is_not_finite():
    """The faulty motor commanded about 0 N gives eq. 7's fraction 0/0: the isolator's log line
    and FaultStatus.message read "n/a" (it printed "nan % (nan N) lost")."""
    from pifdi_estimators.nodes.fault_isolator_node import fault_message
    s = _status(84.48, True, 1, 1, float("nan"), float("nan"), t_det=84.48)
    text = fault_message(s, 84.48)
    assert "nan" not in text.lower()
    assert text == "thrust fault on motor 1: n/a (n/a) lost, declared at 84.480 s"
    s = _status(80.04, True, 1, 3, 1.0, 4.73, t_det=80.04)
    assert fault_message(s, 80.04) == "complete failure on motor 1: 100.0 % (4.73 N) lost, declared at 80.040 s"
