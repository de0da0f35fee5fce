#!/usr/bin/env python3
"""Benchmark: the wind EKF's two backends (``wind_ekf.backend``), why the switch exists.

The nodes use ``filterpy`` (one ExtendedKalmanFilter per vehicle, the reference); the
Monte Carlo runs ``vectorized``, its batched twin (equal to 1e-9, test_estimators), on
150 vehicles at a time. This times one EKF step of a batch of B vehicles with each
backend (2-D and 3-D wind), median over ``--repeats`` runs of ``--steps`` steps, and
prints the ratio filterpy / vectorized, both measured in this process. No assertion.

    .venv/bin/python bench/bench_ekf_backend.py [--batch 150] [--steps 200] [--repeats 5]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pifdi_estimators.wind_ekf import WindEKF


def time_backend(backend: str, B: int, dim: int, steps: int) -> float:
    """Seconds per step of a batch of B vehicles."""
    ekf = WindEKF(B, c_drag_n_s_m=0.5, mass_kg=2.0, dt_nominal_s=0.002, bandwidth_rad_s=50.0,
                  backend=backend, dim=dim)
    rng = np.random.default_rng(1)
    k = ekf.H_gain
    H = np.broadcast_to(k * np.eye(dim), (B, dim, dim)).copy()
    off = np.zeros((B, dim))
    z = rng.normal(0.0, 0.05, (steps, B, dim))
    t0 = time.perf_counter()
    for i in range(steps):
        ekf.step(0.002, z[i], off, H)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=150, help="vehicles per batch (the Monte Carlo's chunk)")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"wind EKF step, batch of {args.batch}, median of {args.repeats} x {args.steps} steps")
    for dim in (2, 3):
        med = {}
        for backend in ("filterpy", "vectorized"):
            runs = [time_backend(backend, args.batch, dim, args.steps) for _ in range(args.repeats)]
            med[backend] = statistics.median(runs)
            print(f"  {dim}-D {backend:10s}: {1e3 * med[backend]:8.3f} ms per step")
        print(f"  {dim}-D ratio filterpy / vectorized: {med['filterpy'] / med['vectorized']:.1f}x")


if __name__ == "__main__":
    main()
