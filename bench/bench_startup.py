#!/usr/bin/env python3
"""Benchmark: how long the pifdi processes take to start, median of N fresh interpreters.

Every graph run, replay and command pays its processes' start-up: Python imports numpy,
rclpy, the estimators and, for the wind EKF, filterpy. This prints, each the median of
``--repeats`` fresh processes started one after the other on an otherwise idle machine:

* the import of filterpy's ExtendedKalmanFilter as filterpy's package does it (baseline:
  it imports scipy.stats) beside pifdi's way (:func:`pifdi_estimators.wind_ekf._filterpy_ekf_class`,
  without it), and their ratio;
* each node's time from ``Popen`` to its "ready" log line (pifdi-wind-ekf, pifdi-dob,
  pifdi-fault-isolator, pifdi-fdi, pifdi-simulator), alone on a private domain;
* the orchestrator's Case 1 graph from ``Popen`` to "graph connected" and to its exit, for a
  0.2 s run (``--duration 0.2 --no-figures``).

No assertion: speed is measured here, not tested.

    .venv/bin/python bench/bench_startup.py [--repeats 5]
"""
from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
NODES = (("pifdi-wind-ekf", "ready"), ("pifdi-dob", "ready"), ("pifdi-fault-isolator", "ready"),
         ("pifdi-fdi", "ready"), ("pifdi-simulator", "waiting for ~/start"))
IMPORTS = {"filterpy's own import (scipy.stats)": "from filterpy.kalman import ExtendedKalmanFilter",
           "pifdi's (no scipy.stats)": "from pifdi_estimators.wind_ekf import _filterpy_ekf_class; "
                                       "_filterpy_ekf_class()"}


def _env(domain: int) -> dict:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")


def time_import(code: str) -> float:
    """Wall time [s] of a fresh interpreter that imports numpy, then runs ``code`` (the
    difference to one that imports numpy alone is what ``code`` costs)."""
    def run(c):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", c], check=True, cwd=REPO)
        return time.perf_counter() - t0
    return run(f"import numpy; {code}") - run("import numpy")


def time_to_line(cmd: list[str], marker: str, env: dict, timeout_s: float = 60.0) -> float:
    """Wall time [s] from starting ``cmd`` to its first output line containing ``marker``;
    the process is then stopped (SIGINT)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in p.stdout:
            if marker in line:
                return time.perf_counter() - t0
            if time.perf_counter() - t0 > timeout_s:
                break
        raise RuntimeError(f"{cmd[0]}: no line with {marker!r}")
    finally:
        p.send_signal(signal.SIGINT)
        try:
            p.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.communicate()


def time_graph(domain: int) -> tuple[float, float]:
    """(to "graph connected", to exit) [s] of a 0.2 s Case 1 orchestrator run."""
    cmd = [str(BIN / "pifdi-orchestrator"), "--domain-id", str(domain), "--duration", "0.2", "--no-figures"]
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=REPO, env=_env(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    connected = None
    for line in p.stdout:
        if connected is None and "graph connected" in line:
            connected = time.perf_counter() - t0
    p.wait()
    if p.returncode != 0 or connected is None:
        raise RuntimeError(f"orchestrator exited {p.returncode} (graph connected: {connected})")
    return connected, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5, help="fresh processes per figure (median; default 5)")
    ap.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100, help="ROS_DOMAIN_ID of the runs")
    a = ap.parse_args(argv)
    if a.repeats < 1:
        ap.error("--repeats must be >= 1")
    n = a.repeats
    print(f"pifdi start-up, median of {n} fresh processes each (ROS_DOMAIN_ID {a.domain_id}, LOCALHOST)\n")
    print("| filterpy's ExtendedKalmanFilter, import beyond numpy | median | runs |")
    print("| --- | --- | --- |")
    med = {}
    for name, code in IMPORTS.items():
        ts = [time_import(code) for _ in range(n)]
        med[name] = statistics.median(ts)
        print(f"| {name} | {med[name]:.2f} s | {', '.join(f'{t:.2f}' for t in ts)} |", flush=True)
    base, new = med.values()
    print(f"\nratio filterpy's / pifdi's: {base / new:.2f}x "
          f"({base - new:.2f} s less per process that builds the EKF)\n")
    print("| process | to ready, median | runs |")
    print("| --- | --- | --- |")
    env = _env(a.domain_id)
    for cmd, marker in NODES:
        ts = [time_to_line([str(BIN / cmd)], marker, env) for _ in range(n)]
        print(f"| {cmd} alone | {statistics.median(ts):.2f} s | {', '.join(f'{t:.2f}' for t in ts)} |", flush=True)
    runs = [time_graph(a.domain_id) for _ in range(n)]
    conn, total = zip(*runs)
    print(f"| pifdi-orchestrator, Case 1 for 0.2 s: graph connected | {statistics.median(conn):.2f} s | "
          f"{', '.join(f'{t:.2f}' for t in conn)} |")
    print(f"| ... and exited | {statistics.median(total):.2f} s | {', '.join(f'{t:.2f}' for t in total)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
