"""What a Monte Carlo run prints and writes: the metrics table, the paper's Table 2
regenerated, and the per-trial CSV."""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np


def _fmt_pct(x):
    return "-" if x is None else f"{100 * x:.1f} %"


def metrics_table(m: Mapping[str, Any]) -> str:
    a, b = m["pifdi"], m["standard_dob"]

    def row(name, x, y):
        return f"| {name:<42} | {x:<20} | {y:<20} |"

    def lat(s):
        return "-" if not s or s["n"] == 0 else f"{s['median']:.3f} / {s['p95']:.3f} / {s['max']:.3f}"

    thr = (f"PI-FDI threshold scheduled on airspeed ({m['schedule']}), standard DOB fixed "
           f"{m['threshold_n_m']:.3f} N m" if m.get("schedule") else
           f"threshold {m['threshold_n_m']:.3f} N m (same detector for both)")
    lines = [f"Monte Carlo: {m['n_faulty']} faulty + {m['n_fault_free']} fault-free trials, {thr}", "",
             row("metric", "PI-FDI", "standard DOB"), row("-" * 42, "-" * 20, "-" * 20),
             row("detection rate (all faults)", _fmt_pct(a["detection_rate"]), _fmt_pct(b["detection_rate"]))]
    for i, lab in enumerate(m["severity_bands"]):
        lines.append(row(f"  severity {lab}", _fmt_pct(a["detection_rate_by_severity"][i]),
                         _fmt_pct(b["detection_rate_by_severity"][i])))
    for i, lab in enumerate(m["wind_bands"]):
        lines.append(row(f"  mean wind {lab}", _fmt_pct(a["detection_rate_by_wind"][i]),
                         _fmt_pct(b["detection_rate_by_wind"][i])))
    lines += [
        row("false alarms, fault-free trials", f"{a['false_alarms_fault_free']} / {m['n_fault_free']}",
            f"{b['false_alarms_fault_free']} / {m['n_fault_free']}"),
        row("false alarms, pre-fault windows", f"{a['false_alarms_prefault']} / {m['n_faulty']}",
            f"{b['false_alarms_prefault']} / {m['n_faulty']}"),
        row("isolation accuracy, detected faults", _fmt_pct(a["isolation_accuracy_detected"]),
            _fmt_pct(b["isolation_accuracy_detected"])),
        row("isolation accuracy, all faults", _fmt_pct(a["isolation_accuracy_overall"]),
            _fmt_pct(b["isolation_accuracy_overall"])),
        row("latency median / p95 / max [s]", lat(a["latency_s"]), lat(b["latency_s"])),
    ]
    for i, lab in enumerate(m["severity_bands"]):
        lines.append(row(f"  latency, severity {lab}", lat(a["latency_s_by_severity"][i]),
                         lat(b["latency_s_by_severity"][i])))

    def sev(s):
        return "-" if not s else f"{s['mean_abs']:.2f} / {s['p95_abs']:.2f}"
    lines.append(row("severity error mean / p95 [pp]", sev(a["severity_error_pp"]), sev(b["severity_error_pp"])))

    def n3(x):
        return "-" if x is None else f"{x:.3f}"          # None: no fault-free trials
    lines.append(row("max residual, fault-free trials [N m]", n3(a["max_residual_fault_free_n_m"]),
                     n3(b["max_residual_fault_free_n_m"])))
    c = m.get("closed_loop")
    if c:                 # the loop was closed on PI-FDI's reports
        n = c["n"]
        lines += [row("reported complete, right motor", f"{c['isolated_as_complete']} / {n}", "-"),
                  row("allocation reconfigured", f"{c['reconfigured']} / {n}", "-"),
                  row("  after the fault median / p95 / max [s]", lat(c["reconfiguration_latency_s"]), "-"),
                  row(f"altitude within {c['tolerance_m']:g} m after the fault", f"{c['held_within_tolerance']} / {n}",
                      "-"),
                  row("altitude deviation median / max [m]",
                      f"{c['altitude_dev_median_m']:.2f} / {c['altitude_dev_max_m']:.2f}", "-")]
    return "\n".join(lines)


def table2(m: Mapping[str, Any], case1: Mapping[str, Any] | None = None) -> str:
    """The paper's Table 2, regenerated from these runs (Case 1 figures when given)."""
    a, b = m["pifdi"], m["standard_dob"]

    def row(name, x, y, px, py):
        return f"| {name:<36} | {x:<22} | {y:<22} | {px:<18} | {py:<14} |"
    lat_b = "N/A (false alarm)" if case1 and case1.get("baseline_false_alarm") else "-"
    lines = ["Table 2 (regenerated)", "",
             row("metric", "standard DOB (ours)", "PI-FDI (ours)", "standard DOB (paper)", "PI-FDI (paper)"),
             row("-" * 36, "-" * 22, "-" * 22, "-" * 18, "-" * 14)]
    if case1:
        lines.append(row("max residual, wind only (Case 1 P2)", f"{case1['p2_raw_dob_max_n_m']:.2f} N m",
                         f"{case1['p2_max_residual_n_m']:.2f} N m", "0.8 N m", "0.2 N m"))
        lines.append(row("detection latency (Case 1, 20 %)", lat_b, f"{case1['latency_s']:.3f} s",
                         "N/A (false alarm)", "0.18 s"))

    def nm(x):
        return "-" if x is None else f"{x:.2f} N m"        # None: no fault-free trials
    lines.append(row("max residual, fault-free MC trials", nm(b["max_residual_fault_free_n_m"]),
                     nm(a["max_residual_fault_free_n_m"]), "-", "-"))
    s20a, s20b = a["latency_s_20pct"], b["latency_s_20pct"]
    lines.append(row("MC latency, 15-25 % faults (median)", "-" if not s20b["n"] else f"{s20b['median']:.3f} s",
                     "-" if not s20a["n"] else f"{s20a['median']:.3f} s", "-", "-"))
    lines.append(row(f"isolation accuracy ({m['n_faulty']} trials)",
                     f"{_fmt_pct(b['isolation_accuracy_detected'])} of detected",
                     f"{_fmt_pct(a['isolation_accuracy_detected'])} of detected", "Low (ambiguity)", ">99 %"))
    lines.append(row("false alarms (fault-free trials)", f"{b['false_alarms_fault_free']} / {m['n_fault_free']}",
                     f"{a['false_alarms_fault_free']} / {m['n_fault_free']}", "-", "near zero"))
    return "\n".join(lines)


def write_csv(path, faulty, free) -> None:
    keys = [k for k in faulty.keys() if np.asarray(faulty[k]).ndim == 1]
    with open(path, "w") as fh:
        fh.write("kind,index," + ",".join(keys) + "\n")
        for kind, d in (("faulty", faulty), ("fault_free", free)):
            n = d[keys[0]].size
            for i in range(n):
                vals = []
                for k in keys:
                    v = d[k][i]
                    vals.append("" if not np.isfinite(v) else repr(float(v)))
                fh.write(f"{kind},{i}," + ",".join(vals) + "\n")
