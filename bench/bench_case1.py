#!/usr/bin/env python3
"""Benchmark: wall time of one Case 1 run in-process (median of N, default 5).

Prints the median wall time, the simulated-to-wall time ratio, and, as a baseline run in
the same process, the simulator alone (same scenario, no estimators), so the share of
the PI-FDI chain is visible. No assertion: speed is measured here, not tested.

    .venv/bin/python bench/bench_case1.py [--repeats 5] [--duration 20]
"""
from __future__ import annotations

import argparse
import statistics
import time

from pifdi_sim.experiments.scenario import load_scenario
from pifdi_sim.plant.simulation import Simulation, merged_params, run_in_process


def sim_only(params, scenario):
    sim = Simulation(params, scenario.trials())
    n = int(round(scenario.duration_s / sim.dt_imu_s)) + 1
    for _ in range(n):
        sim.step()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, default=None, help="override the scenario duration [s]")
    args = ap.parse_args()
    params = merged_params()
    sc = load_scenario("case1")
    if args.duration:
        sc.duration_s = args.duration
    full, base = [], []
    for i in range(args.repeats):
        t0 = time.perf_counter()
        run_in_process(params, sc)
        full.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sim_only(params, sc)
        base.append(time.perf_counter() - t0)
        print(f"run {i + 1}/{args.repeats}: full {full[-1]:.2f} s, simulator only {base[-1]:.2f} s", flush=True)
    mf, mb = statistics.median(full), statistics.median(base)
    print(f"\nCase 1 in-process ({sc.duration_s:.0f} s simulated, IMU 500 Hz, RK4 1 kHz), median of {args.repeats}:")
    print(f"  full run (plant + controller + sensors + PI-FDI + records): {mf:.2f} s wall, "
          f"simulated/wall = {sc.duration_s / mf:.2f}")
    print(f"  baseline, simulator alone:                                   {mb:.2f} s wall, "
          f"simulated/wall = {sc.duration_s / mb:.2f}")
    print(f"  ratio full / simulator alone: {mf / mb:.2f} "
          f"(PI-FDI chain and recording: {100 * (mf - mb) / mf:.0f} % of the run)")


if __name__ == "__main__":
    main()
