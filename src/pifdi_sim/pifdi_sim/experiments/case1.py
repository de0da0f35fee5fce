"""``pifdi-case1``: run the paper's Case 1 in-process, print the results table beside the
paper's figures, write JSON (``--json``) and the PNG figures (Fig. 3, 4, 5)."""
from __future__ import annotations

import argparse
import logging
import sys
import time

import numpy as np

from pifdi_estimators.params import ParameterError

from ..cli_common import Progress, add_params_args, parse_overrides, setup_logging
from .case1_metrics import case1_metrics, results_table, write_json
from .scenario import load_scenario
from ..plant.simulation import merged_params, run_in_process

log = logging.getLogger("pifdi.case1")


def trial_record(data: dict, b: int = 0) -> dict:
    """Slice trial ``b`` out of batched records (K, B, ...) -> (K, ...)."""
    out = {}
    for k, v in data.items():
        v = np.asarray(v)
        if k == "t_s":
            out[k] = v
        elif v.ndim >= 2 and v.shape[0] == data["t_s"].shape[0]:
            out[k] = v[:, b]
        elif v.ndim == 1 and v.shape[0] > b and k != "t_s":
            out[k] = v[b]
        else:
            out[k] = v
    return out


def metrics_for(data: dict, scenario, params, b: int = 0) -> dict:
    from pifdi_estimators.pipeline import FdiConfig
    rec = trial_record(data, b)
    cfg = FdiConfig.from_params(params)
    return case1_metrics(rec, phases=scenario.phases, fault_t_s=float(data["fault_t_start_s"][b]),
                         fault_motor=int(data["fault_motor"][b]), fault_fraction=float(data["fault_fraction"][b]),
                         threshold_n_m=float(np.atleast_1d(data["threshold_n_m"])[0]),
                         arm_time_s=cfg.detector.arm_time_s, debounce=cfg.detector.debounce_samples,
                         settle_s=cfg.isolation.severity_delay_s + cfg.isolation.severity_window_s)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pifdi-case1", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="case1",
                    help="scenario name in config/scenarios or a YAML path (default: case1)")
    ap.add_argument("--seed", type=int, default=None, help="trial seed (default: the scenario's)")
    ap.add_argument("--duration", type=float, default=None, help="override the scenario duration [s]")
    add_params_args(ap)
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    ap.add_argument("--figures", metavar="DIR", default="out/case1",
                    help="directory for the PNG figures (default: out/case1)")
    ap.add_argument("--no-figures", action="store_true", help="do not write figures")
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.quiet)
    try:
        params = merged_params(args.params, parse_overrides(args.set))
        scenario = load_scenario(args.scenario)
        if args.duration is not None:
            if not args.duration > 0:
                raise ValueError(f"--duration must be > 0 s, got {args.duration}")
            scenario.duration_s = args.duration
        seeds = [args.seed] if args.seed is not None else None
        prog = Progress(f"{scenario.name} in-process", not args.quiet)
        t0 = time.perf_counter()
        data = run_in_process(params, scenario, seeds, progress=prog)
        prog.done()
        wall = time.perf_counter() - t0
    except (ParameterError, ValueError, FileNotFoundError) as exc:
        log.error("%s", exc)
        return 2
    m = metrics_for(data, scenario, params)
    m["wall_time_s"] = wall
    m["mode"] = "in-process"
    print(results_table(m, f"{scenario.name} (in-process, seed {int(data['seeds'][0])})"))
    print(f"\nsimulated {scenario.duration_s:.1f} s in {wall:.1f} s wall ({scenario.duration_s / wall:.2f}x real time)")
    if not args.no_figures:
        from .figures import write_case1_figures
        paths = write_case1_figures(trial_record(data, 0), scenario.phases, float(data["fault_t_start_s"][0]),
                                    m["threshold_n_m"], args.figures, m["detection_time_s"])
        m["figures"] = paths
        print("figures: " + ", ".join(paths))
    if args.json:
        write_json(args.json, m)
        print(f"results: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
