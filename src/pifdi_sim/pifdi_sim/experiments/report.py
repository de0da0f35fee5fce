"""``pifdi-report``: run Case 1 and Case 2 and write one Markdown report with the figures,
every number beside the paper's claim. With a robust preset (default) Case 2 also runs with
it on the same trials, the same trials once more with thrust biases (case2_bias) under
both presets, and the complete failures of case2_complete with the loop closed, holding the
position (weathervane) and drifting with the wind (drift), in its gusty wind and in a steady
10 m/s (case2_complete_steady).

    pifdi-report [--out out/report] [--trials 300] [--fault-free 300]
"""
from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.params import ParameterError

from .case1 import metrics_for, trial_record
from ..cli_common import Progress, add_params_args, parse_overrides, setup_logging
from .figures import complete_failure_figure, mc_figures, write_case1_figures
from .montecarlo.draw import McScenario
from .montecarlo.metrics import closed_loop_metrics, mc_metrics
from .montecarlo.runner import case2_trials, run_batches, split_case2
from .montecarlo.tables import metrics_table, table2, write_csv
from .case1_metrics import results_table, write_json
from .scenario import load_scenario
from ..plant.simulation import merged_params, run_in_process

log = logging.getLogger("pifdi.report")


def _pct(x):
    return "-" if x is None else f"{100 * x:.1f} %"


def verdicts(c1: dict, mc: dict) -> list[str]:
    """Plain sentences: where pifdi does better or worse than the paper, and why."""
    a, b = mc["pifdi"], mc["standard_dob"]
    out = []
    lat = c1["latency_s"]
    out.append(f"**Case 1 latency: {lat:.3f} s against the paper's 0.18 s ({'better' if lat < 0.18 else 'worse'}).** "
               "The wind EKF runs at the DOB's bandwidth (50 rad/s), so the residual floor stays far below the "
               "fault and a 5-sample debounce is enough.")
    out.append(f"**Case 1 gust phase: max residual {c1['p2_max_residual_n_m']:.3f} N m (paper < 0.2), raw DOB change "
               f"{c1['p2_raw_dob_max_n_m']:.2f} N m (paper ~0.8); the standard DOB false-alarms at "
               f"{c1['baseline_detection_time_s']:.2f} s**, as the paper says it does.")
    out.append(f"**Severity in Case 1: {100 * c1['severity_fraction']:.1f} % for 20 % injected.** "
               "Across the Monte Carlo "
               "the severity error of correctly isolated faults is "
               f"{a['severity_error_pp']['mean_abs']:.2f} pp on average "
               f"(p95 {a['severity_error_pp']['p95_abs']:.2f} pp)." if a["severity_error_pp"] else
               "No severity error could be computed (no correct isolation).")
    iso = a["isolation_accuracy_detected"]
    out.append(f"**Isolation accuracy of detected faults: {_pct(iso)} (paper > 99 %)"
               f"{' - met' if iso is not None and iso >= 0.99 else ' - NOT met'}.** "
               f"Over all faults, detected or not, it is {_pct(a['isolation_accuracy_overall'])}.")
    out.append(f"**False alarms: {a['false_alarms_fault_free']} in {mc['n_fault_free']} fault-free trials and "
               f"{a['false_alarms_prefault']} in {mc['n_faulty']} pre-fault windows** with the threshold calibrated "
               f"on distinct seeds ({mc['threshold_n_m']:.3f} N m); the standard DOB with the same detector: "
               f"{b['false_alarms_fault_free']} and {b['false_alarms_prefault']}.")
    rates = ", ".join(f"{lab}: {_pct(r)}" for lab, r in zip(mc["severity_bands"], a["detection_rate_by_severity"]))
    wr = ", ".join(f"{lab}: {_pct(r)}" for lab, r in zip(mc["wind_bands"], a["detection_rate_by_wind"]))
    out.append(f"**Detection rate: {_pct(a['detection_rate'])} overall - worse than the paper implies for small "
               f"faults.** By severity: {rates}. By mean wind: {wr}. The paper gives no detection rate. With one "
               "fixed threshold that must stay silent over the whole 0-15 m/s envelope, the residual floor is set "
               "by the windiest trials: vertical turbulence (which the 2-state EKF cannot see, v_w,z = 0 in eq. 2) "
               "enters the yaw moment through C_moment,z and the horizontal estimate through the tilt, and grows "
               "with the wind speed. Small losses at high wind stay under it.")
    return out


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``pifdi-report``."""
    ap = argparse.ArgumentParser(prog="pifdi-report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/report", help="report directory (default: out/report)")
    ap.add_argument("--trials", type=int, default=None, help="Monte Carlo faulty trials (default: the scenario's 300)")
    ap.add_argument("--fault-free", type=int, default=None, help="Monte Carlo fault-free trials (default: 300)")
    ap.add_argument("--complete-trials", type=int, default=None, metavar="N",
                    help="closed-loop complete-failure trials per strategy and wind (default: --trials, at most "
                         "case2_complete's)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    ap.add_argument("--robust", default="config/presets/robust.yaml", metavar="PRESET",
                    help="params preset compared with the paper-faithful default on the same trials "
                         "(default: config/presets/robust.yaml; 'none' to skip)")
    ap.add_argument("--quiet", action="store_true")
    add_params_args(ap)
    return ap


def _run_case1(params, out: Path, quiet: bool):
    """Case 1 in-process: its metrics, wall time [s] and figures."""
    sc1 = load_scenario("case1")
    t0 = time.perf_counter()
    prog = Progress("Case 1", not quiet)
    data = run_in_process(params, sc1, progress=prog)
    prog.done()
    c1 = metrics_for(data, sc1, params)
    c1_wall = time.perf_counter() - t0
    figs1 = write_case1_figures(trial_record(data, 0), sc1.phases, float(data["fault_t_start_s"][0]),
                                c1["threshold_n_m"], out, c1["detection_time_s"])
    return c1, c1_wall, figs1


def _batch(params, sc: McScenario, n_faulty: int, n_free: int, seed: int, threshold: float):
    """One Monte Carlo batch of the report: ((params, trials, duration, threshold), n_faulty)."""
    trials = case2_trials(params, sc, n_faulty=n_faulty, n_free=n_free, seed=seed)
    return (params, trials, sc.duration_s, threshold), n_faulty


def _plan_case2_default(params, args):
    """Case 2 with the paper-faithful parameters: scenario, trial counts, {key: batch}."""
    mc = McScenario.load("case2")
    if mc.threshold_n_m is None or mc.threshold_n_m <= 0:
        raise ValueError("case2 has no calibrated threshold: run `pifdi-calibrate --scenario case2 --write`")
    n_f = mc.n_trials if args.trials is None else args.trials
    n_0 = mc.fault_free_trials if args.fault_free is None else args.fault_free
    return mc, n_f, n_0, {"case2": _batch(params, mc, n_f, n_0, mc.seed, mc.threshold_n_m)}


def _plan_bias(params, params_r, mc, n_f):
    """The Case 2 trials with a thrust bias instead of a loss, under both presets."""
    # fault modes beyond partial loss: the same trials with a thrust bias (gain or loss);
    # their fault-free trials are case2's, counted above
    mb = McScenario.load("case2_bias")
    return mb, {f"bias {label}": _batch(p_b, mb, n_f, 0, mc.seed, mb.threshold_n_m)
                for label, p_b in (("paper-faithful", params), ("robust", params_r))}


COMPLETE_KEYS = ("weathervane", "drift", "weathervane_steady", "drift_steady")


def _plan_complete(args):
    """Complete failures with the loop closed, per failure strategy and wind (gusty, steady)."""
    # complete failures with the loop closed: holding the position or drifting with the wind
    # (case2_complete's gusty wind, and the same trials in a steady 10 m/s: the condition)
    mcc = McScenario.load("case2_complete")
    n_c = args.complete_trials if args.complete_trials is not None else args.trials
    n_c = mcc.n_trials if n_c is None else min(n_c, mcc.n_trials)
    plan = {}
    for scenario in ("case2_complete", "case2_complete_steady"):
        sc_c = McScenario.load(scenario)
        for strategy in ("weathervane", "drift"):
            key = strategy if scenario == "case2_complete" else f"{strategy}_steady"
            p_c = merged_params([*args.params, args.robust],
                                {**parse_overrides(args.set), "controller.reconfigure_on_failure": True,
                                 "controller.failure_strategy": strategy})
            plan[f"complete {key}"] = _batch(p_c, sc_c, n_c, 0, mcc.seed, sc_c.threshold_n_m)
    return mcc, plan


def _plan_robust(args, params, mc, n_f, n_0):
    """The robust preset's runs: Case 2, thrust biases and complete failures."""
    params_r = merged_params([*args.params, args.robust], parse_overrides(args.set))
    plan = {"robust": _batch(params_r, mc, n_f, n_0, mc.seed, mc.threshold_n_m)}
    mb, plan_b = _plan_bias(params, params_r, mc, n_f)
    mcc, plan_c = _plan_complete(args)
    return params_r, mb, mcc, {**plan, **plan_b, **plan_c}


def _run_plan(plan: dict, args, meanwhile=None):
    """Every Monte Carlo batch of the report on one pool of workers (side by side, not one
    after the other), ``meanwhile()`` in this process while they run: {key: (faulty,
    fault-free results)} and the wall time [s]."""
    keys = list(plan)
    n = sum(len(plan[k][0][1]) for k in keys)
    t0 = time.perf_counter()
    prog = Progress(f"Monte Carlo ({n} trials in {len(keys)} batches)", not args.quiet)
    res = run_batches([plan[k][0] for k in keys], workers=args.workers, progress=prog,
                      meanwhile=meanwhile)
    prog.done()
    return {k: split_case2(r, plan[k][1]) for k, r in zip(keys, res)}, time.perf_counter() - t0


def _row(name, x, y):
    """A two-column Markdown table row."""
    return f"| {name} | {x} | {y} |"


def _row3(name, x, y, z):
    """A three-column Markdown table row."""
    return f"| {name} | {x} | {y} | {z} |"


def _lat(s):
    """Latency median / p95 [s], or '-' without detections."""
    return "-" if not s["n"] else f"{s['median']:.3f} / {s['p95']:.3f} s"


def _sev(s):
    """Severity error mean / p95 [pp], or '-' without one."""
    return "-" if not s else f"{s['mean_abs']:.2f} / {s['p95_abs']:.2f} pp"


def _main_sections(c1, c1_wall, figs1, mc, m2, figs2, n_f, n_0, mc_wall) -> list[str]:
    """The report's title, verdict, Case 1, Case 2 and Table 2 sections."""
    lines = ["# pifdi reproduction report", "",
             f"Generated by `pifdi-report` on {time.strftime('%Y-%m-%d %H:%M:%S')}. Case 1 ran in {c1_wall:.0f} s "
             f"beside the Monte Carlo batches of this report (Case 2: {n_f} faulty + {n_0} fault-free trials and "
             f"the runs of the sections below), which ran side by side in {mc_wall:.0f} s.", "",
             "## Verdict", ""] + [f"- {v}" for v in verdicts(c1, m2)] + [
             "", "## Case 1 (seed 1, in-process)", "", "```", results_table(c1), "```", ""]
    lines += [f"![{Path(p).stem}]({Path(p).name})" for p in figs1]
    lines += ["", f"## Case 2: Monte Carlo (seed {mc.seed}; threshold calibrated on seed {mc.calibration_seed})", "",
              "```", metrics_table(m2), "```", "", "## Table 2", "", "```", table2(m2, c1), "```", ""]
    lines += [f"![{Path(p).stem}]({Path(p).name})" for p in figs2]
    return lines


def _robust_preset_summary(fc) -> str:
    """One sentence on what the robust preset sets."""
    schedule = ", ".join(f"{x:.1f} m/s: {y:.3f}"
                         for x, y in zip(fc.detector.schedule_airspeed_m_s, fc.detector.schedule_threshold_n_m))
    return (f"Robust preset: detector threshold scheduled on the estimated airspeed "
            f"({schedule} N m), "
            f"residual axis weights {list(fc.detector.axis_weights)}; "
            f"wind EKF measurement `{fc.wind_ekf.measurement}`, "
            f"isolation `{fc.isolation.method}`, sign test {'on' if fc.isolation.sign_test else 'off'}, "
            f"online calibration {'on' if fc.calibration.online else 'off'}.")


def _robust_section(args, params_r, rf, r0, mc, m2, af, out: Path, n_f, n_0) -> list[str]:
    """The paper-faithful against robust-preset table (writes case2_robust.json)."""
    from pifdi_estimators.pipeline import FdiConfig
    fc = FdiConfig.from_params(params_r)
    mr = mc_metrics(rf, r0, mc, af.n_motors, mc.threshold_n_m)
    write_json(out / "case2_robust.json", mr)
    a, r = m2["pifdi"], mr["pifdi"]
    lines = ["", f"## Paper-faithful against the robust preset (`{args.robust}`), same {n_f} + {n_0} trials", "",
             _robust_preset_summary(fc), "",
             "| metric | paper-faithful | robust |", "| --- | --- | --- |",
             _row("detection rate", _pct(a["detection_rate"]), _pct(r["detection_rate"]))]
    for i, lab in enumerate(m2["severity_bands"]):
        lines.append(_row(f"detection, severity {lab}", _pct(a["detection_rate_by_severity"][i]),
                          _pct(r["detection_rate_by_severity"][i])))
    for i, lab in enumerate(m2["wind_bands"]):
        lines.append(_row(f"detection, wind {lab}", _pct(a["detection_rate_by_wind"][i]),
                          _pct(r["detection_rate_by_wind"][i])))
    lines += [_row("false alarms (fault-free / pre-fault)",
                   f"{a['false_alarms_fault_free']} / {a['false_alarms_prefault']}",
                   f"{r['false_alarms_fault_free']} / {r['false_alarms_prefault']}"),
              _row("isolation accuracy of detected", _pct(a["isolation_accuracy_detected"]),
                   _pct(r["isolation_accuracy_detected"])),
              _row("latency median / p95, 15-25 % faults", _lat(a["latency_s_20pct"]), _lat(r["latency_s_20pct"])),
              _row("severity error mean / p95", _sev(a["severity_error_pp"]), _sev(r["severity_error_pp"]))]
    lines += ["", "The robust preset is calibrated on the same calibration seed as the fixed threshold "
              "(`pifdi-calibrate --scenario case2 --params config/presets/robust.yaml --write-preset ...`)."]
    return lines


def _bias_section(bias_runs, mb, af, out: Path, n_f) -> list[str]:
    """The thrust-bias table, both presets and the standard DOB (writes case2_bias.json)."""
    (bpf, _), (brf, _) = bias_runs
    no_free = {k: v[:0] for k, v in bpf.items()}
    mbp = mc_metrics(bpf, no_free, mb, af.n_motors, mb.threshold_n_m)
    mbr = mc_metrics(brf, no_free, mb, af.n_motors, mb.threshold_n_m)
    write_json(out / "case2_bias.json", {"paper_faithful": mbp, "robust": mbr})
    bp, br, bd = mbp["pifdi"], mbr["pifdi"], mbp["standard_dob"]
    n_gain = int((bpf["fault_bias_n"] > 0).sum())
    return ["", f"## Thrust bias: the same {n_f} trials with a bias instead of a loss (`case2_bias`)", "",
            f"A bias of 5-40 % of the hover thrust on a random motor, {n_gain} gains and {n_f - n_gain} losses. "
            "On the Hexa-X a gain on one motor of a mirror pair makes the moment of a loss on the other: "
            "an isolation counts as correct only with the right motor *and* sign. The paper's eq. 6 is "
            "loss-only (so is the standard DOB here); the robust preset decides the sign from the thrust "
            "deficit (`isolation.sign_test`). Fault-free trials: case2's, above.", "",
            "| metric | paper-faithful | robust | standard DOB |", "| --- | --- | --- | --- |",
            _row3("detection rate", _pct(bp["detection_rate"]), _pct(br["detection_rate"]),
                  _pct(bd["detection_rate"])),
            _row3("pre-fault false alarms", f"{bp['false_alarms_prefault']} / {n_f}",
                  f"{br['false_alarms_prefault']} / {n_f}", f"{bd['false_alarms_prefault']} / {n_f}"),
            _row3("isolation (motor and sign) of detected", _pct(bp["isolation_accuracy_detected"]),
                  _pct(br["isolation_accuracy_detected"]), _pct(bd["isolation_accuracy_detected"])),
            _row3("latency median / p95, 15-25 % biases", _lat(bp["latency_s_20pct"]), _lat(br["latency_s_20pct"]),
                  _lat(bd["latency_s_20pct"])),
            _row3("severity error mean / p95 (pp of hover thrust)", _sev(bp["severity_error_pp"]),
                  _sev(br["severity_error_pp"]), _sev(bd["severity_error_pp"]))]


def _complete_section(cf_runs, mcc, out: Path) -> list[str]:
    """The complete-failure table and figure (writes case2_complete.json)."""
    cf_json = {}
    cf_rows = []
    for key, r in cf_runs.items():
        c = cf_json[key] = closed_loop_metrics(r, tolerance_m=1.0)
        strategy, steady = key.removesuffix("_steady"), key.endswith("_steady")
        wind = "steady 10 m/s" if steady else "10 m/s, turbulence, gust"
        cf_rows.append(f"| `{strategy}` | {wind} | {c['detected']} / {c['n']} | "
                       f"{c['isolated_as_complete']} / {c['n']} | "
                       f"{c['held_within_tolerance']} / {c['n']} | {c['altitude_dev_median_m']:.2f} / "
                       f"{c['altitude_dev_max_m']:.2f} m |")
    write_json(out / "case2_complete.json", cf_json)
    lines = ["", f"## Complete failures with the loop closed (`case2_complete`, seed {mcc.seed}, robust preset)", "",
             f"{mcc.ranges['mean_speed_m_s'][0]:g} m/s of mean wind in any direction, Dryden turbulence, a gust of "
             "up to 8 m/s (`case2_complete`), and the same trials in a steady 10 m/s wind "
             "(`case2_complete_steady`: same motors, failure times and wind directions); on the reported "
             "complete failure the controller drops the motor (`controller.reconfigure_on_failure`). "
             "`weathervane` holds the position; `drift` gives it up first (level, the vehicle flies on with "
             "the wind, so the airspeed and the wind moment decay). The issue asks for altitude held within "
             "1 m in 10 m/s wind; where no split of the five remaining thrusts balances the wind moment, "
             "holding the position cannot do it.", "",
             "| failure strategy | wind | detected | isolated, reported complete | altitude within 1 m | "
             "altitude deviation median / max |", "| --- | --- | --- | --- | --- | --- |"] + cf_rows
    labels = {k: (k.removesuffix("_steady") + ", steady 10 m/s" if k.endswith("_steady")
                  else k + ", turbulence + gust") for k in cf_runs}
    fig_cf = complete_failure_figure({labels[k]: r for k, r in cf_runs.items()}, out)
    lines += ["", f"![{Path(fig_cf).stem}]({Path(fig_cf).name})"]
    return lines


def _write_report(out: Path, lines: list[str]) -> None:
    """Add the closing notes, write report.md and print its head."""
    lines += ["", "Partial losses are isolated under the loss-only hypothesis of eq. (6): on a Hexa-X, motors 1/2, "
              "3/4 and 5/6 are mirror images, so a gain on one would read as a loss on the other.",
              "", "Per-trial results: `case2_trials.csv`; summaries: `case1.json`, `case2.json`, `case2_robust.json`, "
              "`case2_bias.json`, `case2_complete.json`."]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:20]))
    print(f"\nreport: {out / 'report.md'}")


def main(argv=None) -> int:
    """``pifdi-report``: run every case, write the JSON summaries, figures and report.md."""
    args = build_parser().parse_args(argv)
    setup_logging(args.quiet)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        params = merged_params(args.params, parse_overrides(args.set))
        mc, n_f, n_0, plan = _plan_case2_default(params, args)
        robust = None
        if args.robust and args.robust != "none":
            params_r, mb, mcc, plan_r = _plan_robust(args, params, mc, n_f, n_0)
            plan.update(plan_r)
        case1 = []          # Case 1 runs here while the workers run the Monte Carlo
        runs, mc_wall = _run_plan(plan, args, meanwhile=lambda: case1.append(_run_case1(params, out, args.quiet)))
        c1, c1_wall, figs1 = case1[0]
        faulty, free = runs["case2"]
        if args.robust and args.robust != "none":
            robust = (params_r, *runs["robust"], mb, [runs["bias paper-faithful"], runs["bias robust"]], mcc,
                      {key: runs[f"complete {key}"][0] for key in COMPLETE_KEYS})
    except (ParameterError, ValueError, FileNotFoundError) as exc:
        log.error("%s", exc)
        return 2
    af = build_airframe(params)
    m2 = mc_metrics(faulty, free, mc, af.n_motors, mc.threshold_n_m)
    figs2 = mc_figures(faulty, m2, af.mixer, out)
    write_csv(out / "case2_trials.csv", faulty, free)
    write_json(out / "case1.json", c1)
    write_json(out / "case2.json", m2)
    lines = _main_sections(c1, c1_wall, figs1, mc, m2, figs2, n_f, n_0, mc_wall)
    if robust is not None:
        params_r, rf, r0, mb, bias_runs, mcc, cf_runs = robust
        lines += _robust_section(args, params_r, rf, r0, mc, m2, af, out, n_f, n_0)
        lines += _bias_section(bias_runs, mb, af, out, n_f)
        lines += _complete_section(cf_runs, mcc, out)
    _write_report(out, lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
