#!/usr/bin/env python3
"""Benchmark: in-process replay of bags (``pifdi-replay BAG --in-process``'s path), median of N.

For each bag it times, in this process:

* reading the bag alone (every message's bytes, no decoding): the floor any replay pays;
* the in-process replay (:func:`pifdi_sim.graph.replay.analyse_bag`: decode, pair the
  inputs as the nodes do, the three estimator stages per IMU sample);

and prints the IMU samples, the bag's flight time, the wall times and the replay's
real-time factor (flight seconds per wall second) beside issue 18's target of 100x at
500 Hz. No assertion: speed is measured here, not tested.

    .venv/bin/python bench/bench_replay.py [--repeats 3] [--bag BAG ...] [--log LOG ...] [--case1]

``--log`` imports an autopilot log first (``pifdi-import``, the params file it writes is
used); ``--case1`` records Case 1 through the node graph (``pifdi-orchestrator --record``,
about 30 s on 2 cores). Without any, the public log ../shared/logs/ardupilot_sitl/hexa-x_m1.bin
(when present) and ``--case1``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DEFAULT_LOG = REPO.parent / "shared" / "logs" / "ardupilot_sitl" / "hexa-x_m1.bin"
TARGET = 100.0


def _run(cmd: list[str], env=None) -> None:
    p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=env)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-2000:]}")


def import_log(log: Path, out: Path) -> tuple[Path, list[str]]:
    """``pifdi-import LOG -o OUT``: (the bag, [its params file])."""
    _run([str(BIN / "pifdi-import"), str(log), "-o", str(out)])
    return out, [str(p) for p in sorted(out.parent.glob(out.name + "_vehicle.yaml"))]


def record_case1(out: Path) -> Path:
    """Case 1 recorded through the node graph on a private domain."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(150 + os.getpid() % 50), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    _run([str(BIN / "pifdi-orchestrator"), "--record", str(out), "--no-figures", "-q"], env=env)
    return out


def time_bag(bag: Path, extra_params: list[str], repeats: int) -> dict:
    """Median wall times [s] of reading and of replaying ``bag`` in-process."""
    import numpy as np
    from pifdi_sim.graph.bags import read_bag
    from pifdi_sim.graph.replay import analyse_bag, edge_options, replay_params
    import logging
    logging.getLogger("pifdi.replay.estimators").setLevel(logging.CRITICAL)
    params = replay_params(bag, extra_params)
    read, replay, n_imu, t_imu = [], [], 0, []
    for i in range(repeats):
        t0 = time.perf_counter()
        n_imu, t_imu = 0, []
        for topic, _, t_ns, _ in read_bag(bag):
            if topic == "/imu":
                n_imu += 1
                t_imu.append(t_ns)
        read.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        msgs = analyse_bag(bag, params, {}, edge_options(params))
        replay.append(time.perf_counter() - t0)
        print(f"  {bag.name} run {i + 1}/{repeats}: read {read[-1]:.2f} s, replay {replay[-1]:.2f} s "
              f"({len(msgs['fault_status'])} statuses)", flush=True)
    span_s = float(np.ptp(t_imu)) * 1e-9 if t_imu else 0.0
    rate = (n_imu - 1) / span_s if span_s > 0 else float("nan")
    return dict(bag=bag.name, samples=n_imu, span_s=span_s, rate_hz=rate,
                read_s=statistics.median(read), replay_s=statistics.median(replay))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bag", action="append", default=[], help="a pifdi bag (repeatable)")
    ap.add_argument("--log", action="append", default=[], help="an autopilot log to import first (repeatable)")
    ap.add_argument("--case1", action="store_true", help="record Case 1 through the node graph and replay it")
    a = ap.parse_args()
    if not (a.bag or a.log or a.case1):
        a.log = [str(DEFAULT_LOG)] if DEFAULT_LOG.is_file() else []
        a.case1 = True
    with tempfile.TemporaryDirectory(prefix="bench-replay-") as tmp:
        jobs = [(Path(b), []) for b in a.bag]
        for log in a.log:
            jobs.append(import_log(Path(log), Path(tmp) / Path(log).stem))
        if a.case1:
            print("recording Case 1 through the node graph ...", flush=True)
            jobs.append((record_case1(Path(tmp) / "case1_bag"), []))
        rows = [time_bag(bag, extra, a.repeats) for bag, extra in jobs]
    print(f"\nin-process replay, median of {a.repeats} (target: {TARGET:.0f}x real time at 500 Hz):")
    print("| bag | IMU samples | IMU rate | flight time | read alone | replay | x real time | per IMU sample |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['bag']} | {r['samples']} | {r['rate_hz']:.0f} Hz | {r['span_s']:.1f} s | {r['read_s']:.2f} s | "
              f"{r['replay_s']:.2f} s | {r['span_s'] / r['replay_s']:.1f} | "
              f"{1e6 * r['replay_s'] / max(r['samples'], 1):.0f} us |")


if __name__ == "__main__":
    main()
