"""``pifdi-calibrate``: set the detector threshold from fault-free runs.

Runs the scenario with its fault removed for a batch of calibration seeds (distinct
from the evaluation seeds: the scenarios use seeds below 1000, calibration uses 1000 and
up), takes the largest residual norm ``||d_fault||`` seen after the detector's arm time
in any run, and proposes ``threshold = margin x max``. ``--write-preset FILE`` writes it
as a params file (``detector.threshold_n_m``; for a Monte Carlo scenario the airspeed
schedule) to run with ``--params FILE``. The shipped default (config/fdi.yaml) is generated
from the parameter schema, where it was set from this command's Case 1 result.
"""
from __future__ import annotations

import argparse
import logging
import re
import sys
import time
from pathlib import Path

import numpy as np

from pifdi_estimators.params import ParameterError
from pifdi_estimators.pipeline import FdiConfig

from ..cli_common import Progress, add_params_args, parse_overrides, setup_logging
from .case1_metrics import write_json
from .scenario import load_scenario
from ..plant.simulation import merged_params, run_in_process

log = logging.getLogger("pifdi.calibrate")
CALIBRATION_SEED_BASE = 1000


def parse_seeds(text: str) -> list[int]:
    """'1000-1019' or '1000,1003,1005'."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def calibrate(params, scenario, seeds, margin: float, progress=None) -> dict:
    cfg = FdiConfig.from_params(params)
    sc = scenario.without_fault()
    p = dict(params)
    p["wind_ekf.backend"] = "vectorized"      # same equations as filterpy, batched (tested to 1e-9)
    p.update({"detector.threshold_mode": "fixed", "detector.sequential": "none"})   # nothing declared
    data = run_in_process(p, sc, seeds, threshold_n_m=1e9, progress=progress)
    t = data["t_s"]
    m = t >= t[0] + cfg.detector.arm_time_s
    per_trial = data["residual_norm_n_m"][m].max(axis=0)
    worst = float(per_trial.max())
    return {"scenario": sc.name, "seeds": [int(s) for s in seeds], "margin": margin,
            "max_residual_per_trial_n_m": [float(x) for x in per_trial],
            "max_residual_n_m": worst, "p95_of_trial_max_n_m": float(np.percentile(per_trial, 95)),
            "threshold_n_m": worst * margin}


def calibrate_montecarlo(params, mc, n_trials: int, margin: float, workers=None, progress=None) -> dict:
    """Fault-free Monte Carlo trials drawn with the scenario's *calibration* seed."""
    from pifdi_estimators.airframe import build_airframe

    from .montecarlo.draw import make_trials
    from .montecarlo.runner import run_trials
    trials = make_trials(mc, mc.calibration_seed, n_trials, False, build_airframe(params).n_motors)
    # nothing may be declared while calibrating: a declaration changes the estimators (the
    # body_3d wind freezes its vertical channel), so the detector is disabled in this pass
    quiet = {"detector.threshold_mode": "fixed", "detector.sequential": "none"}
    res = run_trials(dict(params, **quiet), trials, mc.duration_s, 1e9, workers=workers, progress=progress)
    # (with detector.inhibit_on_saturation: not the samples where a motor has been at its limit
    # long enough that no declaration can start, see IsolatorStage.counts_for_calibration)
    per_trial = res["max_prefault_res_calib"]
    worst = float(per_trial.max())
    from .montecarlo.runner import AIRSPEED_BIN_EDGES_M_S
    from pifdi_estimators.pipeline import FdiConfig
    cfg = FdiConfig.from_params(params)
    counted = res["stat_bin_max"].max(axis=0)
    blocked = res["stat_bin_max_blocked"].max(axis=0)     # reported: what the saturation inhibit kept out
    env = np.maximum.accumulate(counted)     # upper envelope, non-decreasing
    seen = counted > 0
    last = int(np.nonzero(seen)[0].max()) + 1 if seen.any() else 1
    schedule = {"airspeed_m_s": [float(x) for x in AIRSPEED_BIN_EDGES_M_S[:last]],
                "threshold_n_m": [float(max(x, 1e-3) * margin) for x in env[:last]]}
    max_cusum = 0.0
    if cfg.detector.sequential == "cusum":
        # the CUSUM runs on stat / threshold: a second pass with the thresholds just found
        p2 = dict(params, **{"detector.schedule_airspeed_m_s": schedule["airspeed_m_s"],
                             "detector.schedule_threshold_n_m": schedule["threshold_n_m"],
                             "detector.cusum_limit_s": 1e9})     # the CUSUM itself must not declare
        res2 = run_trials(p2, trials, mc.duration_s, worst * margin, workers=workers, progress=progress)
        max_cusum = float(res2["max_prefault_cusum"].max())
    return {"schedule": schedule, "max_cusum_s": max_cusum, "scenario": mc.name,
            "calibration_seed": mc.calibration_seed, "n_trials": n_trials, "margin": margin,
            "max_residual_n_m": worst, "p95_of_trial_max_n_m": float(np.percentile(per_trial, 95)),
            "threshold_n_m": worst * margin,
            "max_blocked_statistic_per_bin_n_m": [float(x) for x in blocked[:last]],
            "max_residual_per_trial_n_m": [float(x) for x in per_trial]}


def write_schedule_preset(path: Path, schedule: dict, weights, cusum_limit_s: float | None = None) -> None:
    """Write the airspeed schedule into a detector preset (a ROS 2 params file).

    An existing preset keeps everything but its two schedule lines and, with
    ``cusum_limit_s``, its ``cusum_limit_s`` line (comments kept); a new one gets the
    robust preset's template.
    """
    xs = ", ".join(f"{x:.1f}" for x in schedule["airspeed_m_s"])
    ys = ", ".join(f"{y:.4f}" for y in schedule["threshold_n_m"])
    ws = ", ".join(f"{w:.2f}" for w in weights)
    if path.exists():
        text = path.read_text()
        for key, val in (("schedule_airspeed_m_s", xs), ("schedule_threshold_n_m", ys)):
            text, n = re.subn(rf"(^\s*{key}:\s*)\[[^\]]*\]", lambda mm: f"{mm.group(1)}[{val}]", text,
                              count=1, flags=re.M)
            if n != 1:
                raise ValueError(f"no '{key}: [...]' line found in {path}")
        if cusum_limit_s is not None:
            text, n = re.subn(r"(^\s*cusum_limit_s:\s*)([0-9.eE+-]+)", lambda mm: f"{mm.group(1)}{cusum_limit_s:.4f}",
                              text, count=1, flags=re.M)
            if n != 1:
                raise ValueError(f"no 'cusum_limit_s:' line found in {path} (detector.sequential is cusum)")
        path.write_text(text)
        return
    path.write_text(f"""# Robust detector preset (ROS 2 params file), merged after config/fdi.yaml:
#   pifdi-montecarlo --params {path}
# The schedule is written by `pifdi-calibrate --scenario case2 --params {path} --write-preset {path}`
# from fault-free Monte Carlo trials on the calibration seed: the threshold is margin x the
# largest detector statistic seen at each estimated airspeed (upper envelope, non-decreasing).
/**:
  ros__parameters:
    wind_ekf:
      measurement: body_3d          # 3-D wind from all three accelerometer axes (thrust from the command)
      vertical_bandwidth_rad_s: 20.0   # bandwidth of the vertical wind channel; frozen while a fault is \
declared [rad/s]
    detector:
      threshold_mode: airspeed_schedule   # fixed | airspeed_schedule
      axis_weights: [{ws}]   # weights of roll, pitch, yaw in the detector's residual norm [-]
      schedule_airspeed_m_s: [{xs}]   # estimated horizontal airspeed breakpoints [m/s]
      schedule_threshold_n_m: [{ys}]   # threshold at each breakpoint, linear in between [N m]
    isolation:
      sign_test: true              # loss or gain: decide mirror-pair ties with the thrust deficit (accelerometer z)
      complete_failure_fraction: 0.75  # a loss of at least this fraction is reported as a complete failure: \
a complete failure reads 0.75-1.0 in saturated flight (10 % inertia error), a 40 % loss at most 0.5 [-]
      complete_failure_lead: true       # complete failure also from the lead-compensated residual, which undoes \
the DOB and smoothing lags: reported ~20 ms after the failure instead of ~80-180 ms
      complete_failure_min_loss_n: 2.0  # ... and only with at least this much thrust lost: a 1.3 N bias (40 % of \
hover) on a lightly loaded motor is, for a moment, most of its thrust [N]
""")


def write_threshold(path: Path, value: float) -> None:
    """Replace the first ``threshold_n_m:`` value of ``path`` (a scenario or a params file);
    a params file that does not exist yet is created with ``detector.threshold_n_m`` alone."""
    if not path.exists() and path.suffix == ".yaml":
        path.write_text("# Detector threshold written by pifdi-calibrate; use it with --params (nodes:\n"
                        "# --params-file).\n/**:\n  ros__parameters:\n    detector:\n"
                        f"      threshold_n_m: {value:.4f}\n")
        return
    text = path.read_text()
    new, n = re.subn(r"(^\s*threshold_n_m:\s*)([0-9.eE+-]+)", lambda mm: f"{mm.group(1)}{value:.4f}", text,
                     count=1, flags=re.M)
    if n != 1:
        raise ValueError(f"no 'threshold_n_m:' line found in {path}")
    path.write_text(new)


def build_parser() -> argparse.ArgumentParser:
    """The ``pifdi-calibrate`` argument parser."""
    ap = argparse.ArgumentParser(prog="pifdi-calibrate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="case1", help="scenario whose fault-free variant is run (default: case1)")
    ap.add_argument("--bag", nargs="+", metavar="BAG", help="instead of a scenario: fault-free flights of one vehicle "
                    "(bags written by pifdi-import; give its identified params with --params)")
    ap.add_argument("--seeds", default=f"{CALIBRATION_SEED_BASE}-{CALIBRATION_SEED_BASE + 19}",
                    help="calibration seeds, e.g. 1000-1019 or 1000,1001 (must be >= 1000)")
    ap.add_argument("--margin", type=float, default=1.25,
                    help="threshold = margin x max fault-free residual (default 1.25)")
    ap.add_argument("--write", action="store_true",
                    help="Monte Carlo scenarios: write the threshold into the scenario file "
                         "(Case 1: use --write-preset)")
    ap.add_argument("--trials", type=int, default=None,
                    help="Monte Carlo scenarios: number of fault-free calibration trials "
                         "(default: the scenario's fault_free_trials)")
    ap.add_argument("--workers", type=int, default=None,
                    help="Monte Carlo scenarios: worker processes (default: all cores)")
    ap.add_argument("--write-preset", metavar="FILE", default=None,
                    help="write the result as a params file: Monte Carlo scenarios an airspeed-scheduled threshold "
                         "preset, Case 1 detector.threshold_n_m (config/fdi.yaml is generated from the schema)")
    add_params_args(ap)
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    ap.add_argument("--quiet", action="store_true")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.quiet)
    if args.bag:
        return _main_bags(args)
    seeds = parse_seeds(args.seeds)
    if not seeds or min(seeds) < CALIBRATION_SEED_BASE:
        log.error("calibration seeds must be >= %d (evaluation seeds are below)", CALIBRATION_SEED_BASE)
        return 2
    if not np.isfinite(args.margin) or args.margin < 1.0:
        log.error("--margin must be >= 1, got %s", args.margin)
        return 2
    try:
        params = merged_params(args.params, parse_overrides(args.set))
        mc = _load_montecarlo_scenario(args.scenario)
        if mc is not None:
            return _main_montecarlo(args, params, mc)
        if args.write:
            log.error("--write: config/fdi.yaml is generated from the parameter schema; write a params file "
                      "with --write-preset FILE and run with --params FILE (or change the default in "
                      "pifdi_estimators/schema.py and run pifdi-params --write)")
            return 2
        scenario = load_scenario(args.scenario)
        prog = Progress(f"calibration ({len(seeds)} fault-free runs)", not args.quiet)
        t0 = time.perf_counter()
        res = calibrate(params, scenario, seeds, args.margin, prog)
        prog.done()
    except (ParameterError, ValueError, FileNotFoundError) as exc:
        log.error("%s", exc)
        return 2
    res["wall_time_s"] = time.perf_counter() - t0
    _report_fault_free(args, scenario, seeds, res)
    return 0


def _main_bags(args) -> int:
    """``--bag``: the threshold from fault-free flights (:mod:`pifdi_sim.logs.calibrate_bags`)."""
    from ..logs.calibrate_bags import calibrate_bags, report
    if args.write:
        log.error("--write is for scenarios; with --bag use --write-preset FILE")
        return 2
    if not np.isfinite(args.margin) or args.margin < 1.0:
        log.error("--margin must be >= 1, got %s", args.margin)
        return 2
    try:
        res = calibrate_bags(args.bag, args.params, parse_overrides(args.set), args.margin)
    except (ParameterError, ValueError, FileNotFoundError) as exc:
        log.error("%s", exc)
        return 2
    print(report(res))
    if args.write_preset:
        path = Path(args.write_preset)
        try:
            write_threshold(path, res["threshold_n_m"])     # a new file, or the threshold line of an existing one
        except ValueError as exc:
            log.error("%s", exc)
            return 2
        print(f"  preset -> {path} (use it after the vehicle's params: --params VEHICLE --params {path})")
    if args.json:
        write_json(args.json, res)
    return 0


def _load_montecarlo_scenario(name):
    """The Monte Carlo scenario ``name``, or None when it is not one (a Case 1 style scenario)."""
    from .montecarlo.draw import McScenario
    try:
        return McScenario.load(name)
    except ValueError:
        return None


def _main_montecarlo(args, params, mc) -> int:
    """Calibrate on fault-free Monte Carlo trials; print, write (``--write-preset``, ``--write``, ``--json``)."""
    n = args.trials or mc.fault_free_trials
    prog = Progress(f"calibration ({n} fault-free Monte Carlo trials, seed {mc.calibration_seed})", not args.quiet)
    t0 = time.perf_counter()
    res = calibrate_montecarlo(params, mc, n, args.margin, args.workers, prog)
    prog.done()
    res["wall_time_s"] = time.perf_counter() - t0
    print(f"fault-free {mc.name}: {n} trials (calibration seed {mc.calibration_seed}), max ||d_fault|| = "
          f"{res['max_residual_n_m']:.4f} N m (p95 of per-trial maxima {res['p95_of_trial_max_n_m']:.4f}); "
          f"threshold = {args.margin} x max = {res['threshold_n_m']:.4f} N m")
    if args.write_preset:
        _write_montecarlo_preset(args, params, res)
    if args.write:
        path = Path(mc.path)
        write_threshold(path, res["threshold_n_m"])
        print(f"wrote threshold_n_m = {res['threshold_n_m']:.4f} into {path}")
    if args.json:
        write_json(args.json, res)
    return 0


def _write_montecarlo_preset(args, params, res: dict) -> None:
    """Write the airspeed schedule (and, for the CUSUM detector, its limit) into ``--write-preset``."""
    fcfg = FdiConfig.from_params(params)
    h = args.margin * res["max_cusum_s"] if fcfg.detector.sequential == "cusum" else None
    if h is not None and h <= 0:
        h = 1e-3   # the CUSUM never left 0 on fault-free data
    write_schedule_preset(Path(args.write_preset), res["schedule"], fcfg.detector.axis_weights, h)
    if h is not None:
        print(f"wrote cusum_limit_s = {h:.4f} s (margin x largest fault-free CUSUM "
              f"{res['max_cusum_s']:.4f} s) into {args.write_preset}")
    print(f"wrote the airspeed schedule {res['schedule']} into {args.write_preset}")


def _report_fault_free(args, scenario, seeds, res: dict) -> None:
    """Print the fault-free runs' result; write ``--write-preset`` and ``--json``."""
    print(f"fault-free {scenario.name}: {len(seeds)} runs (seeds {seeds[0]}..{seeds[-1]}), "
          f"max ||d_fault|| = {res['max_residual_n_m']:.4f} N m (p95 of per-run maxima "
          f"{res['p95_of_trial_max_n_m']:.4f}); threshold = {args.margin} x max = {res['threshold_n_m']:.4f} N m")
    if args.write_preset:
        write_threshold(Path(args.write_preset), res["threshold_n_m"])
        print(f"wrote detector.threshold_n_m = {res['threshold_n_m']:.4f} into {args.write_preset}")
    if args.json:
        write_json(args.json, res)


if __name__ == "__main__":
    sys.exit(main())
