#!/usr/bin/env python3
"""Benchmark: in-process replay of bags (``pifdi-replay BAG --in-process``'s path), median of N.

For each bag it times, in this process:

* reading the bag alone (every message's bytes, no decoding): the floor any replay pays;
* the in-process replay (:func:`pifdi_sim.graph.replay.analyse_bag`: decode, pair the
  inputs as the nodes do, the three estimator stages per IMU sample) on its two paths: the
  message path (``fast=False``: the inputs and truth through rclpy's message objects) and the fast
  path (the default: the estimators' topics only, read from their CDR bytes);
* the fast path once more with Python's cyclic garbage collector left on during the feed
  (as before :func:`pifdi_sim.graph.replay.cyclic_gc_paused`): the baseline of that change;
* on the fast path, the estimator core alone (the stages' ``step`` calls, timed around
  each call) per IMU sample, and the rest (reading, front end, outputs);

and prints the IMU samples, the bag's flight time, the wall times, each path's real-time
factor (flight seconds per wall second) beside issue 18's target of 100x at 500 Hz, and
the ratio of the two paths. No assertion: speed is measured here, not tested.

    .venv/bin/python bench/bench_replay.py [--repeats 3] [--bag BAG ...] [--log LOG ...] [--case1]

``--log`` imports an autopilot log first (``pifdi-import``, the params file it writes is
used); ``--case1`` records Case 1 through the node graph (``pifdi-orchestrator --record``,
about 30 s on 2 cores). Without any, the public log ../shared/logs/ardupilot_sitl/hexa-x_m1.bin
(when present) and ``--case1``.
"""
from __future__ import annotations

import argparse
import contextlib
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


class CoreClock:
    """Wall time [s] inside the estimator stages' ``step`` (WindStage, DobStage,
    IsolatorStage), accumulated per stage while installed (a wrapper around each call)."""

    def __init__(self):
        from pifdi_estimators.isolator.stage import IsolatorStage
        from pifdi_estimators.pipeline import DobStage, WindStage
        self.classes = {"wind": WindStage, "dob": DobStage, "isolator": IsolatorStage}
        self.spent = {k: 0.0 for k in self.classes}
        self.orig = {k: c.step for k, c in self.classes.items()}

    def __enter__(self):
        for k, c in self.classes.items():
            c.step = self._timed(k, self.orig[k])
        return self

    def _timed(self, key, step):
        spent, clock = self.spent, time.perf_counter

        def timed(*args, **kw):
            t0 = clock()
            try:
                return step(*args, **kw)
            finally:
                spent[key] += clock() - t0
        return timed

    def __exit__(self, *exc):
        for k, c in self.classes.items():
            c.step = self.orig[k]


@contextlib.contextmanager
def _collector_left_on():
    """analyse_bag with its feed's ``cyclic_gc_paused`` replaced by a block that changes nothing."""
    from pifdi_sim.graph import replay
    paused = replay.cyclic_gc_paused
    replay.cyclic_gc_paused = contextlib.nullcontext
    try:
        yield
    finally:
        replay.cyclic_gc_paused = paused


def _imu_stamps(bag) -> list[int]:
    """Read every message's bytes (the floor any replay pays); the /imu bag times [ns]."""
    from pifdi_sim.graph.bags import read_bag
    return [t_ns for topic, _, t_ns, _ in read_bag(bag) if topic == "/imu"]


def time_bag(bag: Path, extra_params: list[str], repeats: int) -> dict:
    """Median wall times [s] of reading and of replaying ``bag`` in-process on both paths,
    and the fast path's core time per stage (medians of ``repeats`` runs, same process)."""
    import numpy as np
    from pifdi_sim.graph.replay import analyse_bag, edge_options, replay_params
    import logging
    logging.getLogger("pifdi.replay.estimators").setLevel(logging.CRITICAL)
    params = replay_params(bag, extra_params)
    runs: dict[str, list] = {"read": [], "message": [], "fast": [], "core": [], "gc_on": []}
    stages: dict[str, list] = {}
    t_imu: list[int] = []
    for i in range(repeats):
        t0 = time.perf_counter()
        t_imu = _imu_stamps(bag)
        runs["read"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref = analyse_bag(bag, params, {}, edge_options(params), fast=False)
        runs["message"].append(time.perf_counter() - t0)
        with CoreClock() as core:
            t0 = time.perf_counter()
            msgs = analyse_bag(bag, params, {}, edge_options(params))
            runs["fast"].append(time.perf_counter() - t0)
        runs["core"].append(sum(core.spent.values()))
        with _collector_left_on():
            t0 = time.perf_counter()
            analyse_bag(bag, params, {}, edge_options(params))
            runs["gc_on"].append(time.perf_counter() - t0)
        for k, v in core.spent.items():
            stages.setdefault(k, []).append(v)
        same = len(msgs["fault_status"]) == len(ref["fault_status"])
        print(f"  {bag.name} run {i + 1}/{repeats}: read {runs['read'][-1]:.2f} s, message path "
              f"{runs['message'][-1]:.2f} s, fast path {runs['fast'][-1]:.2f} s (core {runs['core'][-1]:.2f} s; "
              f"collector on {runs['gc_on'][-1]:.2f} s; "
              f"{len(msgs['fault_status'])} statuses{'' if same else ', COUNTS DIFFER'})", flush=True)
    span_s = float(np.ptp(t_imu)) * 1e-9 if t_imu else 0.0
    n_imu = len(t_imu)
    rate = (n_imu - 1) / span_s if span_s > 0 else float("nan")
    med = {k: statistics.median(v) for k, v in runs.items()}
    return dict(bag=bag.name, samples=n_imu, span_s=span_s, rate_hz=rate, read_s=med["read"],
                message_s=med["message"], fast_s=med["fast"], core_s=med["core"], gc_on_s=med["gc_on"],
                stages_s={k: statistics.median(v) for k, v in stages.items()})


def print_rows(rows: list[dict], repeats: int) -> None:
    print(f"\nin-process replay, median of {repeats} (target: {TARGET:.0f}x real time at 500 Hz):")
    print("| bag | IMU samples | IMU rate | flight time | read alone | message path | fast path | ratio | "
          "x real time (message / fast) | per IMU sample (message / fast) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        n = max(r["samples"], 1)
        print(f"| {r['bag']} | {r['samples']} | {r['rate_hz']:.0f} Hz | {r['span_s']:.1f} s | {r['read_s']:.2f} s | "
              f"{r['message_s']:.2f} s | {r['fast_s']:.2f} s | {r['message_s'] / r['fast_s']:.2f} | "
              f"{r['span_s'] / r['message_s']:.1f} / {r['span_s'] / r['fast_s']:.1f} | "
              f"{1e6 * r['message_s'] / n:.0f} / {1e6 * r['fast_s'] / n:.0f} us |")
    print("\nfast path with the cyclic collector left on during the feed (the baseline) and paused (today):")
    print("| bag | collector on | paused | ratio | x real time (on / paused) |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['bag']} | {r['gc_on_s']:.2f} s | {r['fast_s']:.2f} s | {r['gc_on_s'] / r['fast_s']:.2f} | "
              f"{r['span_s'] / r['gc_on_s']:.1f} / {r['span_s'] / r['fast_s']:.1f} |")
    print("\nfast path per IMU sample: the estimator core (stage step calls) and the rest:")
    print("| bag | wind stage | DOB stage | isolator stage | core | rest (read, front end, outputs) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        n, st = max(r["samples"], 1), r["stages_s"]
        print(f"| {r['bag']} | {1e6 * st['wind'] / n:.0f} us | {1e6 * st['dob'] / n:.0f} us | "
              f"{1e6 * st['isolator'] / n:.0f} us | {1e6 * r['core_s'] / n:.0f} us | "
              f"{1e6 * (r['fast_s'] - r['core_s']) / n:.0f} us |")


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
    print_rows(rows, a.repeats)


if __name__ == "__main__":
    main()
