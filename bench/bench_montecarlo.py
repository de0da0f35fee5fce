#!/usr/bin/env python3
"""Benchmark: wall time of the 300-trial Monte Carlo (median of N, default 3), trials/s.

Measures the batched engine (equal chunks of at most ``CHUNK_SIZE`` trials on the batch axis,
spread over the machine's cores) on the 300 faulty trials of config/scenarios/case2.yaml, and, as the
baseline run in the same process, the plain per-trial path (B = 1, filterpy EKF, one
trial after another) on a few trials, extrapolated to 300. No assertion.

With ``--presets`` (or ``--presets-only``) it also times, in the same run, the 300 + 300
Monte Carlo (300 faulty and 300 fault-free trials of 10 s, ``run_case2``, the engine of
``pifdi-montecarlo``) per preset: the paper-faithful default and the robust preset in
today's world (``case2``) and in ``case2_realistic``, and the realistic presets there
(issue 16's benchmark; vehicle-seconds simulated per wall second beside each). Each run
there is timed twice, alternately: with the default chunking and with chunks of
``--baseline-chunk`` trials (150, the fixed chunk before 2026-12-25), the ratio beside;
``--baseline-chunk 0`` leaves the baseline out.

    .venv/bin/python bench/bench_montecarlo.py [--repeats 3] [--baseline-trials 2] [--presets]
    .venv/bin/python bench/bench_montecarlo.py --presets-only [--repeats 3] [--baseline-chunk 150]
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
from pifdi_sim.experiments.montecarlo.runner import CHUNK_SIZE, balanced_chunk_size, run_case2, run_trials
from pifdi_sim.experiments.scenario import Scenario
from pifdi_sim.config_paths import find_params_file
from pifdi_sim.plant.simulation import merged_params, run_in_process

#: (label, scenario, preset file or None) of the per-preset part
PRESET_RUNS = [
    ("paper-faithful", "case2", None),
    ("robust", "case2", "robust.yaml"),
    ("paper-faithful", "case2_realistic", None),
    ("robust", "case2_realistic", "robust.yaml"),
    ("realistic_joint", "case2_realistic", "realistic_joint.yaml"),
    ("realistic_direction", "case2_realistic", "realistic_direction.yaml"),
    ("realistic_aware", "case2_realistic", "realistic_aware.yaml"),
    ("realistic_lag", "case2_realistic", "realistic_lag.yaml"),
    ("realistic_steady", "case2_realistic", "realistic_steady.yaml"),
    ("realistic_step", "case2_realistic", "realistic_step.yaml"),
]


def bench_presets(repeats: int, workers, n: int = 300, baseline_chunk: int = 150) -> None:
    """Median wall time of the n + n Monte Carlo per (preset, scenario) of PRESET_RUNS, with
    the default chunks and (``baseline_chunk`` > 0) chunks of ``baseline_chunk``, alternately."""
    w = workers or os.cpu_count() or 1
    modes = [("default", CHUNK_SIZE)] + ([("baseline", baseline_chunk)] if baseline_chunk > 0 else [])
    rows = []
    for label, scenario, preset in PRESET_RUNS:
        params = merged_params([] if preset is None else [str(find_params_file(preset))])
        sc = McScenario.load(scenario)
        walls = {m: [] for m, _ in modes}
        for i in range(repeats):
            for mode, chunk in modes:
                t0 = time.perf_counter()
                run_case2(params, sc, n_faulty=n, n_free=n, seed=sc.seed, threshold=sc.threshold_n_m,
                          workers=workers, chunk_size=chunk)
                walls[mode].append(time.perf_counter() - t0)
                print(f"{label} on {scenario}, {mode} chunks, run {i + 1}/{repeats}: {walls[mode][-1]:.1f} s",
                      flush=True)
        rows.append((label, scenario, walls))
    base = statistics.median(rows[0][2]["default"])
    sizes = ", ".join(f"{m} {balanced_chunk_size(2 * n, c)}" for m, c in modes)
    print(f"\nMonte Carlo {n} + {n} trials of 10 s per preset, {w} workers, chunks of {sizes} trials, "
          f"median of {repeats}:")
    head = "| preset | scenario | wall (runs) | vehicle-s / s | vs paper-faithful on case2 |"
    rule = "|---|---|---|---|---|"
    if len(modes) > 1:
        head += f" baseline chunks of {baseline_chunk} (runs) | default / baseline |"
        rule += "---|---|"
    print(head)
    print(rule)
    for label, scenario, walls in rows:
        med = statistics.median(walls["default"])
        runs = ", ".join(f"{x:.1f}" for x in walls["default"])
        line = f"| {label} | {scenario} | {med:.1f} s ({runs}) | {2 * n * 10.0 / med:.0f} | {med / base:.2f}x |"
        if len(modes) > 1:
            bmed = statistics.median(walls["baseline"])
            bruns = ", ".join(f"{x:.1f}" for x in walls["baseline"])
            line += f" {bmed:.1f} s ({bruns}) | {med / bmed:.2f} |"
        print(line)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--baseline-trials", type=int, default=2)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--presets", action="store_true", help="also time the 300 + 300 Monte Carlo per preset")
    ap.add_argument("--presets-only", action="store_true", help="only the per-preset part")
    ap.add_argument("--baseline-chunk", type=int, default=150,
                    help="per-preset part: also time chunks of this many trials (0: not)")
    args = ap.parse_args()
    if args.presets_only:
        bench_presets(args.repeats, args.workers, baseline_chunk=args.baseline_chunk)
        return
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
          f"{args.workers or os.cpu_count()} workers, chunks of "
          f"{balanced_chunk_size(args.trials)}:")
    print(f"  batched engine: median {med:.1f} s over {args.repeats} runs = {args.trials / med:.1f} trials/s "
          f"(target: 300 trials in 15 s)")
    print(f"  baseline, per-trial loop (B = 1): {per_trial:.1f} s per trial -> {per_trial * args.trials / 60:.1f} min "
          f"for {args.trials} (extrapolated from {len(base)} trials)")
    print(f"  speed-up of the batched engine over the per-trial loop: {per_trial * args.trials / med:.1f}x")
    if args.presets:
        print()
        bench_presets(args.repeats, args.workers, baseline_chunk=args.baseline_chunk)


if __name__ == "__main__":
    main()
