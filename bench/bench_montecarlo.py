#!/usr/bin/env python3
"""Benchmark: wall time of the 300-trial Monte Carlo (median of N, default 3), trials/s.

Measures the batched engine (chunks of 150 trials on the batch axis, spread over the
machine's cores) on the 300 faulty trials of config/scenarios/case2.yaml, and, as the
baseline run in the same process, the plain per-trial path (B = 1, filterpy EKF, one
trial after another) on a few trials, extrapolated to 300. No assertion.

    .venv/bin/python bench/bench_montecarlo.py [--repeats 3] [--baseline-trials 2]
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
from pifdi_sim.experiments.montecarlo.runner import run_trials
from pifdi_sim.experiments.scenario import Scenario
from pifdi_sim.plant.simulation import merged_params, run_in_process


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--baseline-trials", type=int, default=2)
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    params = merged_params()
    sc = McScenario.load("case2")
    trials = make_trials(sc, sc.seed, args.trials, True, 6)
    walls = []
    for i in range(args.repeats):
        t0 = time.perf_counter()
        run_trials(params, trials, sc.duration_s, sc.threshold_n_m, workers=args.workers)
        walls.append(time.perf_counter() - t0)
        print(f"batched run {i + 1}/{args.repeats}: {walls[-1]:.1f} s", flush=True)
    base = []
    for tr in trials[:args.baseline_trials]:
        t0 = time.perf_counter()
        run_in_process(params, Scenario("one", sc.duration_s, tr.seed, tr, {}), threshold_n_m=sc.threshold_n_m)
        base.append(time.perf_counter() - t0)
    med = statistics.median(walls)
    per_trial = statistics.median(base)
    print(f"\nMonte Carlo, {args.trials} trials of {sc.duration_s:.0f} s (RK4 1 kHz, IMU 500 Hz), "
          f"{args.workers or os.cpu_count()} workers, chunks of 150:")
    print(f"  batched engine: median {med:.1f} s over {args.repeats} runs = {args.trials / med:.1f} trials/s "
          f"(target: 300 trials in 15 s)")
    print(f"  baseline, per-trial loop (B = 1): {per_trial:.1f} s per trial -> {per_trial * args.trials / 60:.1f} min "
          f"for {args.trials} (extrapolated from {len(base)} trials)")
    print(f"  speed-up of the batched engine over the per-trial loop: {per_trial * args.trials / med:.1f}x")


if __name__ == "__main__":
    main()
