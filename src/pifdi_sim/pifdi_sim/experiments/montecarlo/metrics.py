"""Metrics of a Monte Carlo run, for PI-FDI and the standard-DOB baseline side by side:
detection (by severity and wind band), false alarms, isolation, latency and severity
error; and, with the loop closed on PI-FDI's reports, the reconfiguration."""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from pifdi_estimators.fault_kind import FaultKind

from ...plant.faults import MODES as FAULT_MODES
from .draw import McScenario

METHODS = (("pifdi", ""), ("standard_dob", "base_"))


def _band_labels(edges, fmt):
    return [fmt(a, b) for a, b in zip(edges[:-1], edges[1:])]


def _stats(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"n": 0, "median": None, "p95": None, "max": None}
    return {"n": int(x.size), "median": float(np.median(x)), "p95": float(np.percentile(x, 95)),
            "max": float(x.max())}


class _Truth:
    """The faulty trials' truth and their severity / wind bands, shared by both methods."""

    def __init__(self, faulty: Mapping[str, np.ndarray], sc: McScenario):
        """Read the truth of ``faulty`` and band it by ``sc``'s severity and wind bands."""
        sev_edges, wind_edges = sc.severity_bands, sc.wind_bands_m_s
        speed, self.fault_t = faulty["mean_speed_m_s"], faulty["fault_t"]
        self.size = faulty.get("fault_size_frac", faulty["fault_fraction"])      # > 0 loss, < 0 gain
        self.frac = frac = np.abs(self.size)
        self.bias = faulty.get("fault_mode", np.zeros_like(frac)) == FAULT_MODES["thrust_bias"]
        self.hover = faulty.get("hover_thrust_n", np.ones_like(frac))
        self.true_motor = faulty["fault_motor"].astype(int)
        self.sev_bin = np.clip(np.digitize(frac, sev_edges[1:-1]), 0, len(sev_edges) - 2)
        self.wind_bin = np.clip(np.digitize(speed, wind_edges[1:-1]), 0, len(wind_edges) - 2)
        self.sev_labels = _band_labels(sev_edges, lambda a, b: f"{100 * a:.0f}-{100 * b:.0f} %")
        self.wind_labels = _band_labels(wind_edges, lambda a, b: f"{a:.0f}-{b:.0f} m/s")


def _confusion(true_motor, motor, detected, n_motors: int) -> list:
    """Confusion matrix true motor x reported motor, the last column for not detected."""
    conf = np.zeros((n_motors, n_motors + 1), dtype=int)      # last column: not detected
    for tm, dm, d in zip(true_motor, motor, detected):
        conf[tm - 1, (dm - 1) if d and dm > 0 else n_motors] += 1
    return conf.tolist()


def _severity_error(faulty, pre: str, correct, tr: _Truth) -> dict[str, Any] | None:
    """Severity error [pp of the hover thrust] over the correctly isolated trials, or None."""
    sev_n_key = "sev_n" if pre == "" else "base_sev_n"
    est = np.where(tr.bias, faulty.get(sev_n_key, np.full_like(tr.frac, np.nan)) / tr.hover, faulty[pre + "sev_frac"])
    err = np.where(correct, 100.0 * (est - tr.size), np.nan)
    e = err[np.isfinite(err)]
    return ({"mean_abs": float(np.mean(np.abs(e))), "p95_abs": float(np.percentile(np.abs(e), 95)),
             "mean_signed": float(np.mean(e)), "n": int(e.size)} if e.size else None)


def _method_metrics(faulty, free, pre: str, n_motors: int, tr: _Truth) -> dict[str, Any]:
    """The metrics of one method, its summary columns prefixed ``pre``."""
    det_t = faulty[pre + "det_t"]
    motor = faulty[pre + "det_motor"].astype(int)
    pre_alarm = np.isfinite(det_t) & (det_t < tr.fault_t)
    detected = np.isfinite(det_t) & (det_t >= tr.fault_t)
    m: dict[str, Any] = {}
    correct = detected & (motor == tr.true_motor)
    if tr.bias.any():
        if pre == "":      # the sign reported: gain (FaultKind.GAIN) for a positive bias, else a loss
            kind = faulty["det_kind"].astype(int)
            correct &= ~tr.bias | ((kind == FaultKind.GAIN) == (tr.size < 0))
        m["n_thrust_bias"] = int(tr.bias.sum())
    sev_bin, wind_bin = tr.sev_bin, tr.wind_bin
    m["detection_rate"] = float(detected.mean())
    m["detection_rate_by_severity"] = [float(detected[sev_bin == b].mean()) if (sev_bin == b).any() else None
                                       for b in range(len(tr.sev_labels))]
    m["detection_rate_by_wind"] = [float(detected[wind_bin == b].mean()) if (wind_bin == b).any() else None
                                   for b in range(len(tr.wind_labels))]
    m["false_alarms_fault_free"] = int(np.isfinite(free[pre + "det_t"]).sum())
    m["false_alarms_prefault"] = int(pre_alarm.sum())
    m["isolation_accuracy_detected"] = float(correct.sum() / detected.sum()) if detected.any() else None
    m["isolation_accuracy_overall"] = float(correct.mean())
    m["confusion"] = _confusion(tr.true_motor, motor, detected, n_motors)
    lat = np.where(detected, det_t - tr.fault_t, np.nan)
    m["latency_s"] = _stats(lat)
    m["latency_s_by_severity"] = [_stats(lat[sev_bin == b]) for b in range(len(tr.sev_labels))]
    near20 = (tr.frac >= 0.15) & (tr.frac < 0.25)
    m["latency_s_20pct"] = _stats(lat[near20])
    m["severity_error_pp"] = _severity_error(faulty, pre, correct, tr)
    key = "max_prefault_res" if pre == "" else "base_max_prefault_res"
    m["max_residual_fault_free_n_m"] = float(np.nanmax(free[key])) if free[key].size else None
    return m


def mc_metrics(faulty: Mapping[str, np.ndarray], free: Mapping[str, np.ndarray], sc: McScenario,
               n_motors: int, threshold_n_m: float) -> dict[str, Any]:
    """Detection, false alarms, isolation, latency and severity, for PI-FDI and the baseline.

    Thrust-bias trials are banded by the bias's size as a fraction of the hover thrust; a
    PI-FDI isolation is correct only with the right motor *and* sign (gain reported for a
    positive bias, loss for a negative one), and the severity error is that of the signed
    size in newtons, in percentage points of the hover thrust. The standard DOB is
    loss-only (eq. 6): a gain reads as the mirror motor's loss, and counts as wrong."""
    tr = _Truth(faulty, sc)
    res: dict[str, Any] = {"threshold_n_m": float(threshold_n_m), "n_faulty": int(tr.frac.size),
                           "n_fault_free": int(free["det_t"].size), "severity_bands": tr.sev_labels,
                           "wind_bands": tr.wind_labels}
    for name, pre in METHODS:
        res[name] = _method_metrics(faulty, free, pre, n_motors, tr)
    return res


def closed_loop_metrics(faulty: Mapping[str, np.ndarray], tolerance_m: float = 1.0) -> dict[str, Any] | None:
    """Closing the loop (``controller.reconfigure_on_failure``): complete failures declared
    (FaultKind.COMPLETE) on the right motor, the trials whose allocation dropped a motor, when, and how
    far the altitude strayed from its reference after the fault; None when no trial was
    reconfigured."""
    rc_t = np.asarray(faulty.get("reconfigured_t", []), dtype=float)
    if rc_t.size == 0 or not np.isfinite(rc_t).any():
        return None
    dev = np.asarray(faulty["max_alt_dev_after_fault_m"], dtype=float)
    det = np.isfinite(faulty["det_t"]) & (faulty["det_t"] >= faulty["fault_t"])
    ok = det & (faulty["det_motor"] == faulty["fault_motor"]) & (faulty["det_kind"] == FaultKind.COMPLETE)
    return {"n": int(dev.size), "detected": int(det.sum()), "isolated_as_complete": int(ok.sum()),
            "reconfigured": int(np.isfinite(rc_t).sum()),
            "reconfiguration_latency_s": _stats(rc_t - faulty["fault_t"]),
            "tolerance_m": float(tolerance_m), "held_within_tolerance": int((dev <= tolerance_m).sum()),
            "altitude_dev_median_m": float(np.median(dev)), "altitude_dev_max_m": float(dev.max())}
