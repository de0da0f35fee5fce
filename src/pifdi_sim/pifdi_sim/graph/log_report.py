"""What ``pifdi-replay`` says about a flight log: the declaration, the alarms before a given
fault time, the log's own events beside it, as text, JSON and a PNG.

Input: the replay's messages ({topic: {stamp_ns: message}}, as :func:`replay.analyse_bag`
and the graph recorder give them; only ``fault_status`` is read) and the bag's
``/log_events`` (diagnostic_msgs/DiagnosticArray, one status a log event: pifdi-import).
Times are the bag's stamps: for an imported log, the autopilot's time since boot [s].

* The **declaration** is the first ``fault_status`` with ``detected`` set (a rising edge;
  the isolator latches, so later statuses keep it); its motor (1-based) and kind
  (:class:`~pifdi_estimators.fault_kind.FaultKind` name) are those of that status, not of
  the last one (the isolation may move after the severity settles). The severity is read
  at +0.5 s and +1 s after it: the last status at or before that time (fraction of the
  motor's commanded thrust and newtons, with the motor and kind then), or n/a when the
  record ends first or the value is not finite.
* With a **fault time** T (``--fault-time``, log time [s]): the declarations before T are
  false alarms (time, motor); the latency is that of the first declaration at or after T,
  and the motor is checked against ``--fault-motor``. After a false alarm the detector
  stays latched, so the fault itself cannot be seen: the report says so
  (:data:`NOT_OBSERVABLE`) instead of a latency.
* The **log events** (time, level, name, text), all of them, those within ``window_s`` of
  the declaration marked.
* The **airborne** state, when the isolator's status carries one (a field ``airborne``);
  else "not reported".

No rclpy at import time; matplotlib (Agg, no pyplot) only in :func:`write_png`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from pifdi_estimators.fault_kind import FaultKind

SEVERITY_AFTER_S = (0.5, 1.0)     # severity read this long after the declaration [s]
EVENT_WINDOW_S = 2.0              # log events this close to the declaration are marked [s]
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
NOT_OBSERVABLE = "declared before the fault: the detection of the fault itself is not observable"
_EPS_S = 1e-6                     # stamp comparisons [s] (stamps are integer ns; sums of floats are not)


# ------------------------------------------------------------------ formatting
def finite(x) -> float | None:
    """``x`` as a float, or None when it is missing or not finite (JSON null, printed n/a)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def fmt_percent(fraction) -> str:
    """A fraction as "23.2 %", or "n/a" when not finite."""
    v = finite(fraction)
    return "n/a" if v is None else f"{100 * v:.1f} %"


def fmt_newton(x) -> str:
    """Newtons as "1.18 N", or "n/a" when not finite."""
    v = finite(x)
    return "n/a" if v is None else f"{v:.2f} N"


def kind_name(kind: int) -> str:
    """A FaultStatus.fault_kind value as its FaultKind name (UNKNOWN(k) for another value)."""
    try:
        return FaultKind(int(kind)).name
    except ValueError:
        return f"UNKNOWN({int(kind)})"


# ------------------------------------------------------------------ inputs
@dataclass
class StatusSeries:
    """The isolator's ``fault_status`` messages as arrays (K,), in stamp order; motors 1-based."""

    t_s: np.ndarray
    detected: np.ndarray
    motor: np.ndarray
    kind: np.ndarray
    severity_fraction: np.ndarray
    severity_n: np.ndarray
    residual_norm_n_m: np.ndarray
    threshold_n_m: np.ndarray
    detection_time_s: np.ndarray
    airborne: np.ndarray | None      # None: the status has no airborne field

    @classmethod
    def from_messages(cls, fault_status: Mapping[int, Any]) -> "StatusSeries":
        keys = sorted(fault_status)
        S = [fault_status[k] for k in keys]

        def col(fn, dtype=float):
            return np.array([fn(s) for s in S], dtype=dtype)
        has_airborne = bool(S) and all(hasattr(s, "airborne") for s in S)
        return cls(t_s=np.array(keys, dtype=float) * 1e-9, detected=col(lambda s: s.detected, bool),
                   motor=col(lambda s: s.faulty_motor, int), kind=col(lambda s: s.fault_kind, int),
                   severity_fraction=col(lambda s: s.severity_fraction), severity_n=col(lambda s: s.severity_n),
                   residual_norm_n_m=col(lambda s: s.residual_norm_n_m),
                   threshold_n_m=col(lambda s: s.threshold_n_m),
                   detection_time_s=col(lambda s: s.detection_time.sec + 1e-9 * s.detection_time.nanosec),
                   airborne=col(lambda s: s.airborne, bool) if has_airborne else None)

    def rising_edges(self) -> np.ndarray:
        """Indices of the statuses where ``detected`` becomes true (each a new declaration)."""
        d = self.detected.astype(int)
        return np.flatnonzero(np.diff(np.r_[0, d]) > 0)


def log_events(arrays: Iterable[Any]) -> list[dict[str, Any]]:
    """/log_events DiagnosticArray messages -> [{t_s, level, name, text}] in time order
    (one per status; the time is the array's header stamp [s])."""
    out = []
    for arr in arrays:
        t = arr.header.stamp.sec + 1e-9 * arr.header.stamp.nanosec
        for st in arr.status:
            lv = st.level if isinstance(st.level, int) else int.from_bytes(bytes(st.level), "little")
            out.append({"t_s": t, "level": LEVELS.get(lv, str(lv)), "name": st.name, "text": st.message})
    out.sort(key=lambda e: e["t_s"])
    return out


# ------------------------------------------------------------------ the report
def _declaration(s: StatusSeries, i: int) -> dict[str, Any]:
    """Time, motor, kind of the declaration at status ``i``."""
    t_det = s.detection_time_s[i] if s.detection_time_s[i] > 0 else s.t_s[i]
    return {"t_s": float(t_det), "motor": int(s.motor[i]), "kind": kind_name(s.kind[i])}


def _severity_after(s: StatusSeries, i: int, after_s: float) -> dict[str, Any]:
    """The last status at or before declaration ``i`` + ``after_s`` (n/a: the record or the
    declaration ended first)."""
    t_want = s.t_s[i] + after_s
    j = int(np.searchsorted(s.t_s, t_want + _EPS_S, side="right")) - 1
    out: dict[str, Any] = {"after_s": after_s, "t_s": None, "fraction": None, "n": None, "motor": None,
                           "kind": None}
    reached = s.t_s[-1] >= t_want - _EPS_S
    if reached and j >= i and s.detected[i:j + 1].all():
        out.update(t_s=float(s.t_s[j]), fraction=finite(s.severity_fraction[j]), n=finite(s.severity_n[j]),
                   motor=int(s.motor[j]), kind=kind_name(s.kind[j]))
    return out


def _fault_part(s: StatusSeries, decl: list[dict], edges, fault_time_s: float, fault_motor: int | None):
    """False alarms before the fault time, the latency and the motor of the first declaration after it."""
    T = float(fault_time_s)
    before = [d for d in decl if d["t_s"] < T - _EPS_S]
    after = [d for d in decl if d["t_s"] >= T - _EPS_S]
    out: dict[str, Any] = {"time_s": T, "motor": fault_motor, "false_alarms": [
        {"t_s": d["t_s"], "motor": d["motor"]} for d in before], "declaration": None, "latency_s": None,
        "motor_correct": None, "note": None}
    pre = s.t_s < T - _EPS_S
    out["max_residual_before_n_m"] = finite(np.nanmax(s.residual_norm_n_m[pre])) if pre.any() else None
    if after:
        d = after[0]
        out.update(declaration=d, latency_s=d["t_s"] - T)
        if fault_motor:
            out["motor_correct"] = d["motor"] == int(fault_motor)
    elif s.t_s.size == 0 or s.t_s[-1] < T:
        out["note"] = "the record ends before the fault time"
    elif before and s.detected[int(np.searchsorted(s.t_s, T - _EPS_S))]:
        out["note"] = NOT_OBSERVABLE
    else:
        out["note"] = "not declared at or after the fault time"
    return out


def _airborne_part(s: StatusSeries, decl: list[dict]) -> dict[str, Any] | None:
    """When the isolator reports airborne: the share of samples airborne, the first airborne
    time, whether each declaration was airborne."""
    if s.airborne is None:
        return None
    a = s.airborne
    first = float(s.t_s[np.argmax(a)]) if a.any() else None
    at = [bool(a[int(np.searchsorted(s.t_s, d["t_s"] - _EPS_S))]) if d["t_s"] <= s.t_s[-1] else None
          for d in decl]
    return {"fraction_airborne": float(a.mean()), "first_airborne_s": first, "at_declarations": at}


def build_report(msgs: Mapping[str, Mapping[int, Any]], events: Iterable[Any] = (), *,
                 fault_time_s: float | None = None, fault_motor: int | None = None,
                 window_s: float = EVENT_WINDOW_S, injections: Iterable[Mapping[str, Any]] = ()) -> dict[str, Any]:
    """The report (a JSON-ready dict; see the module docstring) from the replay's messages and
    the bag's /log_events messages ``events``; ``injections`` are the fault injections the
    bag's run info records (pifdi-import: {t_s, earliest_s, motors, source, text}), listed
    as they are (they are not taken as the fault time: that is ``fault_time_s``)."""
    s = StatusSeries.from_messages(msgs.get("fault_status") or {})
    edges = s.rising_edges()
    decl = [_declaration(s, int(i)) for i in edges]
    first = None
    if decl:
        first = dict(decl[0], severity=[_severity_after(s, int(edges[0]), a) for a in SEVERITY_AFTER_S])
    ev = log_events(events)
    for e in ev:
        e["near_declaration"] = first is not None and abs(e["t_s"] - first["t_s"]) <= window_s
    rep: dict[str, Any] = {
        "samples": int(s.t_s.size), "t_range_s": [float(s.t_s[0]), float(s.t_s[-1])] if s.t_s.size else None,
        "declaration": first, "declarations": decl,
        "max_residual_n_m": finite(np.nanmax(s.residual_norm_n_m)) if s.t_s.size else None,
        "fault": (_fault_part(s, decl, edges, fault_time_s, fault_motor) if fault_time_s is not None else None),
        "events": ev, "event_window_s": float(window_s), "airborne": _airborne_part(s, decl),
        "injections": [dict(i) for i in injections]}
    return rep


# ------------------------------------------------------------------ text
def _row(label: str, value: str) -> str:
    return f"  {label:<24}{value}"


def _fault_lines(f: Mapping[str, Any]) -> list[str]:
    motor = f", motor {f['motor']}" if f.get("motor") else ""
    fa = f["false_alarms"]
    lines = [_row("fault time", f"{f['time_s']:.3f} s{motor}"),
             _row("false alarms", f"{len(fa)} before the fault" + (": " + ", ".join(
                 f"{a['t_s']:.3f} s motor {a['motor']} ({a['t_s'] - f['time_s']:+.3f} s)" for a in fa) if fa else ""))]
    if f.get("max_residual_before_n_m") is not None:
        lines.append(_row("max residual before it", f"{f['max_residual_before_n_m']:.3f} N m"))
    if f["declaration"] is not None:
        d = f["declaration"]
        ok = "" if f["motor_correct"] is None else (", the right motor" if f["motor_correct"] else
                                                    f", WRONG motor (the fault is on motor {f['motor']})")
        lines.append(_row("latency", f"{f['latency_s']:+.3f} s (declared at {d['t_s']:.3f} s, motor "
                                     f"{d['motor']}, {d['kind']}{ok})"))
    else:
        lines.append(_row("latency", f"n/a: {f['note']}"))
    return lines


def _declaration_lines(d: Mapping[str, Any] | None, later: list) -> list[str]:
    if d is None:
        return [_row("declaration", "none")]
    lines = [_row("declaration", f"{d['t_s']:.3f} s, motor {d['motor']}, {d['kind']}")]
    for sv in d["severity"]:
        label = f"severity +{sv['after_s']:.1f} s"
        lines.append(_row(label, "n/a (the record or the declaration ends first)") if sv["t_s"] is None else
                     _row(label, f"{fmt_percent(sv['fraction'])} ({fmt_newton(sv['n'])}), motor {sv['motor']}, "
                                 f"{sv['kind']}"))
    if later:
        lines.append(_row("later declarations", ", ".join(f"{x['t_s']:.3f} s motor {x['motor']}" for x in later)))
    return lines


def _airborne_line(a: Mapping[str, Any] | None) -> str:
    if a is None:
        return _row("airborne", "not reported by the isolator")
    first = "n/a" if a["first_airborne_s"] is None else f"{a['first_airborne_s']:.3f} s"
    at = f"; at the declaration: {'yes' if a['at_declarations'][0] else 'no'}" if a["at_declarations"] else ""
    return _row("airborne", f"{100 * a['fraction_airborne']:.0f} % of the samples, first at {first}{at}")


def _event_lines(rep: Mapping[str, Any]) -> list[str]:
    ev = rep["events"]
    if not ev:
        return ["  log events: none in the bag"]
    t_ref = rep["declaration"]["t_s"] if rep["declaration"] else None
    out = [f"  log events ({len(ev)}" + (f"; time after the declaration; * = within {rep['event_window_s']:g} s "
                                         "of it)" if t_ref is not None else ")")]
    for e in ev:
        rel = f"{e['t_s'] - t_ref:+9.3f} s" if t_ref is not None else ""
        out.append(f"  {'*' if e['near_declaration'] else ' '} {e['t_s']:9.3f} s {rel}  {e['level']:<5}  "
                   f"{e['name']}: {e['text']}")
    return out


def report_text(rep: Mapping[str, Any], title: str) -> str:
    """The report as one block of text."""
    mx = rep["max_residual_n_m"]
    lines = [f"{title}: {rep['samples']} fault_status samples" + ("" if mx is None else f", max residual {mx:.3f} N m")]
    lines += _declaration_lines(rep["declaration"], rep["declarations"][1:])
    for i in rep.get("injections") or []:
        span = (f"{i['t_s']:.3f} s" if i["earliest_s"] >= i["t_s"] - _EPS_S
                else f"{i['earliest_s']:.3f}-{i['t_s']:.3f} s")
        motors = ", ".join(str(m) for m in i.get("motors") or []) or "?"
        lines.append(_row("recorded injection", f"{span}, motor {motors} ({i['text']})"))
    if rep["fault"] is not None:
        lines += _fault_lines(rep["fault"])
    lines.append(_airborne_line(rep["airborne"]))
    return "\n".join(lines + _event_lines(rep))


# ------------------------------------------------------------------ figure
EVENT_COLOURS = {"OK": "0.45", "WARN": "tab:orange", "ERROR": "tab:red", "STALE": "0.7"}
LABEL_CHARS = 28                  # an event's label on the figure is cut to this many characters


def _event_clusters(events, span_s: float):
    """Events closer than 1 % of the time span to the previous one, grouped: [(t_s, level, label)]."""
    out: list[list] = []
    rank = {"OK": 0, "STALE": 1, "WARN": 2, "ERROR": 3}
    for e in events:
        short = f"{e['name'].split(': ')[-1]}: {e['text']}"
        short = short if len(short) <= LABEL_CHARS else short[:LABEL_CHARS - 1] + "…"
        if out and e["t_s"] - out[-1][0] <= 0.01 * span_s:
            c = out[-1]
            c[3] += 1
            if rank.get(e["level"], 0) > rank.get(c[1], 0):
                c[1], c[2] = e["level"], short
            continue
        out.append([e["t_s"], e["level"], short, 1])
    return [(t, lv, lab + (f" (+{n - 1})" if n > 1 else "")) for t, lv, lab, n in out]


def write_png(path, msgs: Mapping[str, Mapping[int, Any]], rep: Mapping[str, Any], title: str) -> Path:
    """Residual norm and threshold [N m] against the log time [s], with the declaration, the
    fault time and the log events as vertical lines (short labels), the recorded injections
    as shaded spans."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    s = StatusSeries.from_messages(msgs.get("fault_status") or {})
    fig = Figure(figsize=(12, 5.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    r = np.where(s.residual_norm_n_m > 0, s.residual_norm_n_m, np.nan)
    ax.plot(s.t_s, r, lw=0.9, color="tab:blue", label="residual norm ||d_fault||")
    ax.plot(s.t_s, s.threshold_n_m, lw=1.0, color="k", ls="--", label="threshold")
    if np.isfinite(r).any():
        ax.set_yscale("log")
    span = float(s.t_s[-1] - s.t_s[0]) if s.t_s.size > 1 else 1.0
    for t, lv, label in _event_clusters(rep["events"], span):
        ax.axvline(t, color=EVENT_COLOURS.get(lv, "0.45"), lw=0.7, alpha=0.8)
        ax.text(t, 0.99, label, rotation=90, va="top", ha="right", fontsize=6.5,
                color=EVENT_COLOURS.get(lv, "0.45"), transform=ax.get_xaxis_transform())
    d = rep["declaration"]
    if d is not None:
        ax.axvline(d["t_s"], color="purple", lw=1.6, label=f"declaration {d['t_s']:.3f} s, motor {d['motor']}")
    for i in rep.get("injections") or []:
        ax.axvspan(i["earliest_s"], max(i["t_s"], i["earliest_s"] + 0.002 * span), color="red", alpha=0.15, lw=0,
                   label=f"recorded injection {i['t_s']:.3f} s")
    f = rep["fault"]
    if f is not None:
        motor = f", motor {f['motor']}" if f.get("motor") else ""
        ax.axvline(f["time_s"], color="red", lw=1.6, ls=":", label=f"fault time {f['time_s']:.3f} s{motor}")
    times = np.r_[s.t_s, [e["t_s"] for e in rep["events"]]]
    if times.size:
        pad = 0.01 * max(float(times.max() - times.min()), 1e-3)
        ax.set_xlim(times.min() - pad, times.max() + pad)
    ax.set_xlabel("log time [s]")
    ax.set_ylabel("[N m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
