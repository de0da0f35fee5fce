"""``pifdi-robustness``: false alarms and detection of detector presets in an imperfect world.

For each preset (default: the paper-faithful configuration and ``presets/robust.yaml``)
it runs the Monte Carlo of a scenario with imperfections (default ``case2_realistic``,
docs/realistic.md) row by row: today's world (no imperfection), each imperfection group
alone at 1x and 2x its range (about the nominal value), and the combined world at the
same scales. Every row runs the same trial indices (the same wind, gust, fault and sensor
noise; only the imperfections differ), all rows of a preset in one batched run. It writes
a markdown table, a JSON file and a PNG of the fault-free false alarms and the detection
rate per row; progress goes to stderr.
"""
from __future__ import annotations

import json
import logging
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

log = logging.getLogger("pifdi.robustness")

TODAY = "today's world (none)"


@dataclass(frozen=True)
class Row:
    """One world of the table: the imperfection groups drawn (None: all) at ``scale`` x their range."""

    label: str
    groups: tuple | None
    scale: float


def build_rows(group_names: Sequence[str], scales: Sequence[float], combined: bool = True) -> list[Row]:
    """Today's world, each group alone at each scale, then the combined world at each scale."""
    rows = [Row(TODAY, (), 1.0)]
    for g in group_names:
        rows += [Row(f"{g} {s:g}x", (g,), float(s)) for s in scales]
    if combined:
        rows += [Row(f"combined {s:g}x", None, float(s)) for s in scales]
    return rows


def row_trials(sc, rows: Sequence[Row], seed: int, n_faulty: int, n_free: int, n_motors: int, hover_n: float):
    """All rows' trials in one list (per row: faulty, then fault-free) and the row's slices."""
    from .montecarlo.draw import make_trials
    trials, spans = [], []
    for r in rows:
        s = sc.with_imperfections(r.groups, r.scale)
        start = len(trials)
        trials += make_trials(s, seed, n_faulty, True, n_motors, hover_thrust_n=hover_n)
        trials += make_trials(s, seed, n_free, False, n_motors)
        spans.append((start, start + n_faulty, start + n_faulty + n_free))
    return trials, spans


def _row_result(res, span, sc, n_motors: int, thr: float, duration_s: float) -> dict[str, Any]:
    """PI-FDI's metrics of one row, from the preset's per-trial summary ``res``; the detection
    figures are None when no faulty trial's fault started before the trials' end."""
    from .montecarlo.metrics import mc_metrics
    a, b, c = span
    faulty = {k: v[a:b] for k, v in res.items()}
    free = {k: v[b:c] for k, v in res.items()}
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)        # means of empty bands
        m = mc_metrics(faulty, free, sc, n_motors, thr)["pifdi"]
    if not np.any(faulty["fault_t"] < duration_s):
        m.update(detection_rate=None, detection_rate_by_severity=[None], isolation_accuracy_detected=None)
    sev = m["detection_rate_by_severity"]
    return {"n_faulty": b - a, "n_fault_free": c - b,
            "false_alarms_fault_free": m["false_alarms_fault_free"],
            "false_alarms_prefault": m["false_alarms_prefault"],
            "detection_rate": m["detection_rate"],
            "detection_rate_5_10": sev[0] if sev else None,
            "isolation_accuracy_detected": m["isolation_accuracy_detected"],
            "latency_median_s": m["latency_s"]["median"],
            "max_residual_fault_free_n_m": m["max_residual_fault_free_n_m"]}


def run_preset(params, sc, rows, *, seed, n_faulty, n_free, duration_s, threshold, workers, chunk_size,
               progress=None) -> list[dict[str, Any]]:
    """Every row of one preset in one batched run: a result dict per row."""
    from pifdi_estimators.airframe import build_airframe

    from .montecarlo.runner import run_trials
    af = build_airframe(params)
    trials, spans = row_trials(sc, rows, seed, n_faulty, n_free, af.n_motors, af.hover_thrust_n)
    res = run_trials(params, trials, duration_s, threshold, workers=workers, chunk_size=chunk_size,
                     progress=progress)
    return [_row_result(res, sp, sc, af.n_motors, threshold, duration_s) for sp in spans]


# ------------------------------------------------------------------ output
def _frac(n, d) -> str:
    return f"{n} / {d}" if d else "-"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def markdown_table(report: dict[str, Any]) -> str:
    """The table: per row and preset, fault-free and pre-fault false alarms and detection."""
    labels = list(report["presets"])
    head = ["world"]
    for lb in labels:
        head += [f"{lb}: false alarms fault-free", "pre-fault", "detected", "5-10 %", "isolated"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for row in report["rows"]:
        cells = [row["row"]]
        for lb in labels:
            r = row["results"][lb]
            cells += [_frac(r["false_alarms_fault_free"], r["n_fault_free"]),
                      _frac(r["false_alarms_prefault"], r["n_faulty"]), _pct(r["detection_rate"]),
                      _pct(r["detection_rate_5_10"]), _pct(r["isolation_accuracy_detected"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(report: dict[str, Any], path: Path) -> str:
    """Horizontal bars per row: share of fault-free trials with a false alarm, and detection rate."""
    from .figures import _plt
    plt = _plt()
    rows, labels = report["rows"], list(report["presets"])
    y = np.arange(len(rows))
    h = 0.8 / max(1, len(labels))
    fig, axes = plt.subplots(1, 2, figsize=(12, 0.32 * len(rows) + 2), sharey=True)
    for i, lb in enumerate(labels):
        fa = [r["results"][lb]["false_alarms_fault_free"] / max(1, r["results"][lb]["n_fault_free"]) for r in rows]
        det = [r["results"][lb]["detection_rate"] or 0.0 for r in rows]
        axes[0].barh(y + i * h, np.multiply(fa, 100), h, label=lb)
        axes[1].barh(y + i * h, np.multiply(det, 100), h, label=lb)
    axes[0].set_yticks(y + h * (len(labels) - 1) / 2, [r["row"] for r in rows])
    axes[0].invert_yaxis()
    axes[0].set_xlabel("fault-free trials with a false alarm [%]")
    axes[1].set_xlabel("faults detected [%]")
    for ax in axes:
        ax.set_xlim(0, 100)
        ax.grid(alpha=0.3, axis="x")
    axes[1].legend(loc="lower right")
    fig.suptitle(f"{report['scenario']}, seed {report['seed']}: {report['n_faulty']} faulty + "
                 f"{report['n_fault_free']} fault-free trials per row")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


# ------------------------------------------------------------------ command line
def build_parser():
    import argparse
    from ..cli_common import add_params_args
    ap = argparse.ArgumentParser(prog="pifdi-robustness", description=(
        "False alarms and detection of detector presets in a world that is not the model: the "
        "Monte Carlo of a scenario with imperfections (default case2_realistic) in today's world, with "
        "each imperfection group alone at 1x and 2x its range, and with all of them. Writes "
        "robustness.md, robustness.json and robustness.png; progress on stderr."))
    ap.add_argument("--scenario", default="case2_realistic", help="scenario with an imperfections section "
                    "(default: case2_realistic)")
    ap.add_argument("--preset", action="append", default=[], metavar="LABEL=FILE",
                    help="a detector configuration: a label and a params file (empty: the defaults); repeatable "
                    "(default: paper-faithful= and robust=<config>/presets/robust.yaml)")
    ap.add_argument("--trials", type=int, default=None, help="faulty trials per row (default 60; --quick 1)")
    ap.add_argument("--fault-free", type=int, default=None, help="fault-free trials per row (default 60; --quick 1)")
    ap.add_argument("--seed", type=int, default=None, help="master seed (default: the scenario's evaluation seed)")
    ap.add_argument("--scales", default="1,2", help="range scales of the rows, comma-separated (default 1,2)")
    ap.add_argument("--groups", default=None, help="imperfection groups to run alone, comma-separated "
                    "(default: every group of the scenario)")
    ap.add_argument("--no-combined", action="store_true", help="leave out the combined-world rows")
    ap.add_argument("--duration", type=float, default=None, help="trial length [s] (default: the scenario's)")
    ap.add_argument("--threshold", type=float, default=None,
                    help="fixed detector threshold [N m] (default: the scenario's threshold_n_m)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    from .montecarlo.runner import CHUNK_SIZE
    ap.add_argument("--chunk-size", type=int, default=CHUNK_SIZE,
                    help=f"most trials one worker steps together (default {CHUNK_SIZE})")
    ap.add_argument("--out", default="out/robustness", help="output directory (default: out/robustness)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: 1 + 1 trials per row, 1 s trials, "
                    "scale 1, the first group and the combined world")
    ap.add_argument("--no-figure", action="store_true", help="do not write the PNG")
    ap.add_argument("--quiet", action="store_true", help="no progress on stderr")
    add_params_args(ap)
    return ap


def _presets(items: Sequence[str]) -> dict[str, list[str]]:
    """Label -> params files, from --preset LABEL=FILE (the default pair when none)."""
    if not items:
        from pifdi_estimators.params import config_dir
        return {"paper-faithful": [], "robust": [str(config_dir() / "presets" / "robust.yaml")]}
    out = {}
    for it in items:
        label, sep, path = it.partition("=")
        if not sep or not label.strip():
            raise ValueError(f"--preset expects LABEL=FILE (FILE may be empty), got {it!r}")
        if path and not Path(path).is_file():
            raise ValueError(f"--preset {label}: no such params file {path!r}")
        out[label.strip()] = [path] if path else []
    return out


def _settings(args) -> dict[str, Any]:
    """The run's settings from the arguments (ValueError on a bad one)."""
    from .montecarlo.draw import McScenario
    sc = McScenario.load(args.scenario)
    if not sc.imperfections:
        raise ValueError(f"scenario {sc.name!r} has no imperfections section")
    try:
        scales = [float(x) for x in args.scales.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"--scales expects numbers separated by commas, got {args.scales!r}") from None
    groups = list(sc.imperfections) if args.groups is None else [g.strip() for g in args.groups.split(",") if g.strip()]
    n, duration = (1, 1.0 if args.duration is None else args.duration) if args.quick else (60, args.duration)
    n_faulty = n if args.trials is None else args.trials
    n_free = n if args.fault_free is None else args.fault_free
    if args.quick:
        scales, groups = [1.0], groups[:1]
    for g in groups:
        sc.with_imperfections([g])                 # refuses an unknown group
    if n_faulty < 0 or n_free < 0 or n_faulty + n_free < 1:
        raise ValueError("--trials and --fault-free must be >= 0, together >= 1")
    if not scales or any(not np.isfinite(s) or s < 0 for s in scales):
        raise ValueError(f"--scales must be finite numbers >= 0, got {args.scales!r}")
    seed = sc.seed if args.seed is None else args.seed
    if seed == sc.calibration_seed:
        raise ValueError("the evaluation seed must differ from the calibration seed")
    thr = sc.threshold_n_m if args.threshold is None else args.threshold
    if thr is None or not np.isfinite(thr) or thr <= 0:
        raise ValueError("no valid threshold: give --threshold or a threshold_n_m in the scenario")
    duration = sc.duration_s if duration is None else duration
    if not duration > 0:
        raise ValueError(f"--duration must be > 0, got {duration}")
    return {"sc": sc, "rows": build_rows(groups, scales, not args.no_combined), "seed": seed, "n_faulty": n_faulty,
            "n_free": n_free, "duration_s": float(duration), "threshold": float(thr),
            "presets": _presets(args.preset)}


def run(args) -> dict[str, Any]:
    """Run every preset over every row; the report dict (what the JSON holds)."""
    from ..cli_common import Progress, parse_overrides
    from ..plant.simulation import merged_params
    s = _settings(args)
    sc, rows = s["sc"], s["rows"]
    report = {"scenario": sc.name, "seed": s["seed"], "n_faulty": s["n_faulty"], "n_fault_free": s["n_free"],
              "duration_s": s["duration_s"], "threshold_n_m": s["threshold"], "presets": s["presets"],
              "params": list(args.params), "set": list(args.set), "wall_time_s": {},
              "rows": [{"row": r.label, "groups": None if r.groups is None else list(r.groups), "scale": r.scale,
                        "results": {}} for r in rows]}
    overrides = parse_overrides(args.set)
    for label, files in s["presets"].items():
        params = merged_params([*args.params, *files], overrides)
        n = len(rows) * (s["n_faulty"] + s["n_free"])
        prog = Progress(f"{label}: {len(rows)} rows, {n} trials", not args.quiet)
        t0 = time.perf_counter()
        results = run_preset(params, sc, rows, seed=s["seed"], n_faulty=s["n_faulty"], n_free=s["n_free"],
                             duration_s=s["duration_s"], threshold=s["threshold"], workers=args.workers,
                             chunk_size=args.chunk_size, progress=prog)
        prog.done()
        report["wall_time_s"][label] = time.perf_counter() - t0
        for row, r in zip(report["rows"], results):
            row["results"][label] = r
    return report


def main(argv=None) -> int:
    """``pifdi-robustness``: run, print the table, write robustness.{md,json,png}."""
    from pifdi_estimators.params import ParameterError

    from ..cli_common import setup_logging
    args = build_parser().parse_args(argv)
    setup_logging(args.quiet)
    try:
        report = run(args)
    except (ParameterError, ValueError, FileNotFoundError) as exc:
        log.error("%s", exc)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(report)
    head = (f"{report['scenario']}, seed {report['seed']}, {report['n_faulty']} faulty + {report['n_fault_free']} "
            f"fault-free trials per row, {report['duration_s']:g} s each")
    (out / "robustness.md").write_text(f"{head}\n\n{table}\n")
    if not args.no_figure:
        report["figure"] = figure(report, out / "robustness.png")
    (out / "robustness.json").write_text(json.dumps(report, indent=2) + "\n")
    print(head + "\n\n" + table)
    print(f"\nwrote {out / 'robustness.md'}, {out / 'robustness.json'}"
          + ("" if args.no_figure else f", {out / 'robustness.png'}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
