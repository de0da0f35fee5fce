"""Case 1 metrics and the results table, computed from recorded time series.

The same functions serve the in-process run (records of :func:`run_in_process`) and the
node graph (what the orchestrator recorded from the isolator's and DOB's topics), so the
two tables are built identically. Inputs are plain arrays, one trial:

    t_s (K,), residual_norm_n_m (K,), d_fault_n_m (K,3), scores (K,N),
    baseline_residual_n_m (K,3), d_total_n_m (K,3), severity_fraction (K,),
    severity_n (K,), detection_time_s, detected_motor (1-based, 0 none),
    baseline_detection_time_s, and optionally the truth: euler_rad (K,3),
    euler_des_rad (K,3), omega_b_rad_s (K,3), p_n_m (K,3).
"""
from __future__ import annotations

import json
import math
from typing import Any, Mapping

import numpy as np

# The paper's figures for Case 1 (Sec. 4.1-4.2, Table 2), for the side-by-side table.
PAPER_CASE1 = {
    "p1_max_residual_n_m": "near zero",
    "p2_max_residual_n_m": "< 0.2",
    "p2_raw_dob_max_n_m": "~0.8 (gust increment)",
    "detection_time_s": "10.18",
    "latency_s": "0.18",
    "isolated_motor": "1",
    "severity_fraction": "0.20 (injected)",
    "attitude_error_max_deg": "+-0.6",
    "rate_spike_deg_s": "~7.5 (roll rate p)",
    "recovery_s": "< 0.5",
    "baseline": "false alarm in P2",
}

# default read-out time after the detection = isolation.severity_delay_s + severity_window_s (0.06 + 1.0 s)
SETTLE_S = 1.06


def _phase_mask(t, a, b):
    return (t >= a) & (t < b)


def _debounced_any(mask: np.ndarray, n: int) -> bool:
    """True when ``mask`` holds for ``n`` consecutive samples somewhere."""
    run = 0
    for v in mask:
        run = run + 1 if v else 0
        if run >= n:
            return True
    return False


def _fmt(v, nd=3):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def _add_detection(out: dict, rec, t, fault_t_s, fault_motor, fault_fraction, settle_s) -> None:
    """PI-FDI's detection, isolation and severity (at detection and ``settle_s`` after)."""
    t_det = float(rec["detection_time_s"])
    motor = int(rec["detected_motor"])
    out["detection_time_s"] = t_det
    out["false_alarm"] = bool(math.isfinite(t_det) and t_det < fault_t_s)
    out["latency_s"] = t_det - fault_t_s if math.isfinite(t_det) and t_det >= fault_t_s else float("nan")
    out["isolated_motor"] = motor
    out["true_motor"] = int(fault_motor)
    out["true_fraction"] = float(fault_fraction)
    if math.isfinite(t_det):
        i = int(np.searchsorted(t, t_det - 1e-9))
        out["scores_at_detection"] = [float(x) for x in np.asarray(rec["scores"])[i]]
        out["severity_fraction_at_detection"] = float(np.asarray(rec["severity_fraction"])[i])
        j = min(int(np.searchsorted(t, t_det + settle_s - 1e-9)), t.size - 1)
        out["severity_reported_after_s"] = float(settle_s)
        out["severity_fraction"] = float(np.asarray(rec["severity_fraction"])[j])
        out["severity_n"] = float(np.asarray(rec["severity_n"])[j])
        out["scores_settled"] = [float(x) for x in np.asarray(rec["scores"])[j]]
    else:
        out.update(scores_at_detection=None, severity_fraction_at_detection=float("nan"),
                   severity_fraction=float("nan"), severity_n=float("nan"), scores_settled=None)
    out["severity_error_pp"] = 100.0 * (out["severity_fraction"] - fault_fraction) \
        if math.isfinite(out["severity_fraction"]) else float("nan")


def _add_baseline(out: dict, rec, t, base, phases, fault_t_s, threshold_n_m, debounce) -> None:
    """The standard-DOB baseline's detection and the phases where its alarm holds."""
    t_bd = float(rec["baseline_detection_time_s"])
    out["baseline_detection_time_s"] = t_bd
    out["baseline_false_alarm"] = bool(math.isfinite(t_bd) and t_bd < fault_t_s)
    # the baseline's alarm condition phase by phase (debounced, not latched), so a first alarm
    # in P1 does not hide whether the gust alone (P2) also trips it
    above = base > threshold_n_m
    out["baseline_alarm_phases"] = [name for name, (a, b) in phases.items()
                                    if _debounced_any(above & _phase_mask(t, a, b), debounce)]
    out["baseline_false_alarm_in_p2"] = "P2" in out["baseline_alarm_phases"]


def _add_fault_response(out: dict, t, w, wn, post, before, p, fault_t_s) -> None:
    """Rate spike, recovery time and altitude loss after the fault (run past the fault)."""
    out["rate_spike_deg_s"] = float(np.abs(w[post, 0]).max())
    out["rate_spike_pitch_deg_s"] = float(np.abs(w[post, 1]).max())
    level = float(wn[before].max())
    out["prefault_rate_level_deg_s"] = level
    k_peak = np.nonzero(post)[0][np.argmax(wn[post])]
    for k in range(k_peak, t.size):
        if wn[k] <= level:
            win = (t >= t[k]) & (t < t[k] + 0.2)
            if np.all(wn[win] <= level):
                out["recovery_s"] = float(t[k] - fault_t_s)
                break
    alt = -p[:, 2]
    out["altitude_loss_after_fault_m"] = float(alt[t < fault_t_s][-1] - alt[t >= fault_t_s].min())


def _add_flight(out: dict, rec, t, t_start, fault_t_s) -> None:
    """The flight figures from the truth: attitude error, fault response, position error."""
    eu = np.asarray(rec["euler_rad"], float)
    ed = np.asarray(rec["euler_des_rad"], float)
    m = t >= t_start
    err = np.rad2deg(np.abs(eu[m, :2] - ed[m, :2]))
    out["attitude_error_max_deg"] = float(err.max())
    pre = m & (t < fault_t_s)
    out["attitude_error_max_prefault_deg"] = float(np.rad2deg(np.abs(eu[pre, :2] - ed[pre, :2])).max())
    w = np.rad2deg(np.asarray(rec["omega_b_rad_s"], float))
    wn = np.linalg.norm(w[:, :2], axis=1)
    post = (t >= fault_t_s) & (t < fault_t_s + 2.0)
    before = (t >= fault_t_s - 2.0) & (t < fault_t_s)
    p = np.asarray(rec["p_n_m"], float)
    nan = float("nan")
    out.update(rate_spike_deg_s=nan, rate_spike_pitch_deg_s=nan, prefault_rate_level_deg_s=nan,
               recovery_s=nan, altitude_loss_after_fault_m=nan)
    if post.any() and before.any():        # the run reaches past the fault
        _add_fault_response(out, t, w, wn, post, before, p, fault_t_s)
    hold = p[0]
    out["max_position_error_m"] = float(np.linalg.norm(p[t >= t_start] - hold, axis=1).max())


def case1_metrics(rec: Mapping[str, Any], *, phases: Mapping[str, tuple], fault_t_s: float,
                  fault_motor: int, fault_fraction: float, threshold_n_m: float,
                  arm_time_s: float = 1.0, debounce: int = 5, settle_s: float = SETTLE_S) -> dict[str, Any]:
    """All Case 1 figures as a JSON-friendly dict (see module docstring for ``rec``)."""
    t = np.asarray(rec["t_s"], dtype=float)
    res = np.asarray(rec["residual_norm_n_m"], dtype=float)
    t_start = t[0] + arm_time_s
    p1 = phases.get("P1", (0.0, fault_t_s / 2))
    p2 = phases.get("P2", (fault_t_s / 2, fault_t_s))
    m1 = _phase_mask(t, max(p1[0], t_start), p1[1])
    m2 = _phase_mask(t, p2[0], p2[1])
    out: dict[str, Any] = {
        "threshold_n_m": float(threshold_n_m),
        "p1_max_residual_n_m": float(res[m1].max()) if m1.any() else float("nan"),
        "p2_max_residual_n_m": float(res[m2].max()) if m2.any() else float("nan"),
    }
    base = np.linalg.norm(np.asarray(rec["baseline_residual_n_m"], float), axis=1)
    out["p2_raw_dob_max_n_m"] = float(base[m2].max()) if m2.any() else float("nan")
    d_tot = np.linalg.norm(np.asarray(rec["d_total_n_m"], float), axis=1)
    out["p2_raw_dob_abs_max_n_m"] = float(d_tot[m2].max()) if m2.any() else float("nan")
    _add_detection(out, rec, t, fault_t_s, fault_motor, fault_fraction, settle_s)
    _add_baseline(out, rec, t, base, phases, fault_t_s, threshold_n_m, debounce)
    if "euler_rad" in rec and rec["euler_rad"] is not None:
        _add_flight(out, rec, t, t_start, fault_t_s)
    return out


def results_table(m: Mapping[str, Any], title: str = "Case 1") -> str:
    """The results table beside the paper's figures, as text."""
    def row(name, ours, paper):
        return f"| {name:<44} | {ours:<36} | {paper:<24} |"

    lines = [f"{title}: PI-FDI results (threshold {m['threshold_n_m']:.3f} N m)", "",
             row("metric", "pifdi", "paper"), row("-" * 44, "-" * 36, "-" * 24)]
    fa = " (FALSE ALARM)" if m.get("false_alarm") else ""
    lines += [
        row("P1 max residual ||d_fault|| [N m]", _fmt(m["p1_max_residual_n_m"]), PAPER_CASE1["p1_max_residual_n_m"]),
        row("P2 max residual ||d_fault|| [N m]", _fmt(m["p2_max_residual_n_m"]), PAPER_CASE1["p2_max_residual_n_m"]),
        row("P2 raw DOB max, change from trim [N m]", _fmt(m["p2_raw_dob_max_n_m"]), PAPER_CASE1["p2_raw_dob_max_n_m"]),
        row("P2 raw DOB max, absolute [N m]", _fmt(m["p2_raw_dob_abs_max_n_m"]), "-"),
        row("detection time [s]", _fmt(m["detection_time_s"]) + fa, PAPER_CASE1["detection_time_s"]),
        row("detection latency [s]", _fmt(m["latency_s"]), PAPER_CASE1["latency_s"]),
        row("isolated motor (true)", f"{m['isolated_motor']} ({m['true_motor']})", PAPER_CASE1["isolated_motor"]),
        row("scores at detection", " ".join(f"{s:+.2f}" for s in (m.get("scores_at_detection") or [])) or "-",
            "S_1 ~ 1"),
        row(f"severity {m.get('severity_reported_after_s', SETTLE_S):.2f} s after detection [-]",
            f"{_fmt(m['severity_fraction'])} ({_fmt(m['severity_n'], 3)} N)", PAPER_CASE1["severity_fraction"]),
        row("severity error [percentage points]", _fmt(m["severity_error_pp"], 2), "-"),
    ]
    if "attitude_error_max_deg" in m:
        lines += [
            row("attitude tracking error max, pre-fault [deg]", _fmt(m["attitude_error_max_prefault_deg"], 2),
                PAPER_CASE1["attitude_error_max_deg"]),
            row("attitude tracking error max, whole run [deg]", _fmt(m["attitude_error_max_deg"], 2), "-"),
            row("roll-rate spike after fault [deg/s]", _fmt(m["rate_spike_deg_s"], 2), PAPER_CASE1["rate_spike_deg_s"]),
            row("rates back to pre-fault level after [s]", _fmt(m["recovery_s"], 3), PAPER_CASE1["recovery_s"]),
            row("altitude loss after fault [m]", _fmt(m["altitude_loss_after_fault_m"], 3), "no critical loss"),
            row("max distance from the hold point [m]", _fmt(m["max_position_error_m"], 3), "-"),
        ]
    bl = ("false alarm at %.3f s" % m["baseline_detection_time_s"]) if m["baseline_false_alarm"] else \
        ("detects at %s s" % _fmt(m["baseline_detection_time_s"]))
    lines.append(row("standard DOB baseline (same detector)", bl, PAPER_CASE1["baseline"]))
    lines.append(row("  phases where the baseline alarm holds", ",".join(m["baseline_alarm_phases"]) or "none", "P2"))
    return "\n".join(lines)


def write_json(path, obj) -> None:
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if isinstance(v, np.generic):
            return clean(v.item())
        return v
    with open(path, "w") as fh:
        json.dump(clean(obj), fh, indent=2)
        fh.write("\n")
