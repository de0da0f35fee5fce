"""``pifdi-montecarlo``: the Monte Carlo of the paper (Case 2) from the command line."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .draw import McScenario
from .metrics import closed_loop_metrics, mc_metrics
from .runner import CHUNK_SIZE, run_case2
from .tables import metrics_table, table2, write_csv


def build_parser():
    import argparse
    ap = argparse.ArgumentParser(prog="pifdi-montecarlo", description=(
        "Case 2: the Monte Carlo of the paper. Runs N faulty and N fault-free randomised trials "
        "(config/scenarios/case2.yaml) on the batch axis over the machine's cores, prints the "
        "metrics for PI-FDI and the standard-DOB baseline side by side and Table 2, writes a "
        "per-trial CSV, a JSON summary and PNG figures."))
    ap.add_argument("--scenario", default="case2", help="Monte Carlo scenario (default: case2)")
    ap.add_argument("--trials", type=int, default=None, help="number of faulty trials (default: the scenario's)")
    ap.add_argument("--fault-free", type=int, default=None,
                    help="number of fault-free trials (default: the scenario's)")
    ap.add_argument("--seed", type=int, default=None, help="master seed (default: the scenario's evaluation seed)")
    ap.add_argument("--threshold", type=float, default=None,
                    help="detector threshold [N m] (default: the scenario's calibrated threshold_n_m)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    ap.add_argument("--chunk-size", type=int, default=CHUNK_SIZE,
                    help=f"most trials one worker steps together (default {CHUNK_SIZE}); the trials are cut into "
                         "an even number of equal chunks, whatever --workers, so results do not depend on it")
    ap.add_argument("--out", default="out/case2", help="directory for CSV, JSON and figures (default: out/case2)")
    ap.add_argument("--json", metavar="PATH", help="JSON summary path (default: OUT/case2.json)")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    from ...cli_common import add_params_args
    add_params_args(ap)
    return ap


def _run(args):
    """Load the parameters and the scenario, check the run's settings and run the trials."""
    import time

    from ...cli_common import Progress, parse_overrides
    from ...plant.simulation import merged_params

    params = merged_params(args.params, parse_overrides(args.set))
    sc = McScenario.load(args.scenario)
    thr = args.threshold if args.threshold is not None else sc.threshold_n_m
    if thr is None or not np.isfinite(thr) or thr <= 0:
        raise ValueError(f"no valid threshold: run `pifdi-calibrate --scenario {sc.name} --write` or pass --threshold")
    n_faulty = sc.n_trials if args.trials is None else args.trials
    n_free = sc.fault_free_trials if args.fault_free is None else args.fault_free
    if n_faulty < 1 or n_free < 0:
        raise ValueError("--trials must be >= 1 and --fault-free >= 0")
    seed = sc.seed if args.seed is None else args.seed
    if seed == sc.calibration_seed:
        raise ValueError("the evaluation seed must differ from the calibration seed")
    prog = Progress(f"{sc.name}: {n_faulty + n_free} trials", not args.quiet)
    t0 = time.perf_counter()
    faulty, free = run_case2(params, sc, n_faulty=n_faulty, n_free=n_free, seed=seed, threshold=thr,
                             workers=args.workers, chunk_size=args.chunk_size, progress=prog)
    prog.done()
    wall = time.perf_counter() - t0
    return params, sc, thr, seed, n_faulty, n_free, faulty, free, wall


def _summary(args, params, sc, thr, seed, n_trials, faulty, free, wall, n_motors):
    """The run's metrics, closed-loop metrics, threshold schedule and run facts."""
    m = mc_metrics(faulty, free, sc, n_motors, thr)
    closed = closed_loop_metrics(faulty)
    if closed:
        m["closed_loop"] = closed
    from pifdi_estimators.pipeline import FdiConfig
    fc = FdiConfig.from_params(params)
    if fc.detector.threshold_mode == "airspeed_schedule":
        m["schedule"] = {"airspeed_m_s": list(fc.detector.schedule_airspeed_m_s),
                         "threshold_n_m": list(fc.detector.schedule_threshold_n_m),
                         "axis_weights": list(fc.detector.axis_weights)}
    m.update(wall_time_s=wall, seed=seed, workers=args.workers, chunk_size=args.chunk_size,
             trials_per_s=n_trials / wall)
    return m


def _print_tables(m, n_trials: int, wall: float) -> None:
    """Print the metrics table and Table 2 (with Case 1's results when out/case1 has them)."""
    print(metrics_table(m))
    case1_json = Path("out/case1/case1.json")
    c1 = None
    if case1_json.is_file():
        import json
        c1 = json.loads(case1_json.read_text())
    print()
    print(table2(m, c1))
    print(f"\n{n_trials} trials in {wall:.1f} s wall ({m['trials_per_s']:.1f} trials/s)")


def main(argv=None) -> int:
    """``pifdi-montecarlo``: run, print the tables, write the CSV, figures and JSON."""
    import logging

    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.params import ParameterError

    from ...cli_common import setup_logging
    from ..case1_metrics import write_json

    args = build_parser().parse_args(argv)
    setup_logging(args.quiet)
    log = logging.getLogger("pifdi.montecarlo")
    try:
        params, sc, thr, seed, n_faulty, n_free, faulty, free, wall = _run(args)
    except (ParameterError, ValueError, FileNotFoundError) as exc:
        log.error("%s", exc)
        return 2
    af = build_airframe(params)
    m = _summary(args, params, sc, thr, seed, n_faulty + n_free, faulty, free, wall, af.n_motors)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _print_tables(m, n_faulty + n_free, wall)
    write_csv(out / "trials.csv", faulty, free)
    if not args.no_figures:
        from ..figures import mc_figures
        m["figures"] = mc_figures(faulty, m, af.mixer, out)
    jpath = args.json or str(out / "case2.json")
    write_json(jpath, m)
    print(f"per-trial results: {out / 'trials.csv'}; summary: {jpath}")
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
