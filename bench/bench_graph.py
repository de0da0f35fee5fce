"""Benchmark of the pifdi ROS 2 node graph (real processes over DDS, private domain).

Prints:
1. the highest IMU rate (of 250 / 500 / 1000 Hz) the graph sustains in real time with no
   message lost: short real-time runs (``--precompute``: the plant is simulated before the
   run, so the publication schedule is not limited by the Python plant), lossless = every
   recorded topic has every sample and the run kept up with the wall clock;
2. the end-to-end latency IMU publication -> fault_status of the same sample at 250 and 500 Hz
   (median, p99), measured by a separate subscriber process from the receive times of
   /imu and /fault_status with the same stamp; twice: the full graph (the simulator also
   publishes six truth topics and /clock every sample, all recorded), and the inputs as an
   autopilot gives them (``--no-truth --clock-rate 100``: imu, odom, cmd_wrench,
   motor_commands per sample, /clock at 100 Hz), which is what a drop-in FDI node sees;
3. Case 1 wall time in lockstep next to the in-process run's;
4. the estimator stages in three processes against one (``--fdi-process separate`` /
   ``single``, pifdi-fdi) at 500 and 1000 Hz with the deployment inputs, each run both
   ways: the sustained-rate verdict of 1. and the latency of 2. from the same run, the
   medians over ``--repeat`` runs and the ratios single / separate.

Usage: .venv/bin/python bench/bench_graph.py [--quick] [--rates 250,500,1000] [--repeat N]
[--fdi-only] [--fdi-rates 500,1000] (--quick skips the Case 1 comparison; --fdi-only runs
only 4.). A few minutes on 2 cores.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _domain(i: int) -> int:
    return 1 + (os.getpid() * 7 + 31 * i) % 100


def _env(domain: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


def _orchestrate(domain: int, *args: str, timeout: float = 600) -> tuple[dict, float, subprocess.CompletedProcess]:
    with tempfile.TemporaryDirectory() as td:
        out = Path(td) / "r.json"
        t0 = time.monotonic()
        p = subprocess.run([str(BIN / "pifdi-orchestrator"), "--domain-id", str(domain), "--no-figures", "-q",
                            "--json", str(out), *args], cwd=REPO, env=_env(domain), capture_output=True, text=True,
                           timeout=timeout)
        wall = time.monotonic() - t0
        if p.returncode not in (0, 3) or not out.exists():   # 3: messages lost (measured here)
            raise RuntimeError(f"orchestrator failed (rc {p.returncode}):\n{p.stderr[-3000:]}")
        return json.loads(out.read_text()), wall, p


# ------------------------------------------------------------------ 1. sustained rate
def rate_run(rate: int, duration: float, domain: int) -> dict:
    r, _, p = _orchestrate(domain, "--pacing", "realtime", "--realtime-factor", "1.0", "--precompute",
                           "--node-output", "all", "--duration", str(duration),
                           "--set", f"sensors.imu_rate_hz={float(rate)}", "--set", f"fdi.rate_hz={float(rate)}")
    return _rate_verdict(rate, r, p)


def _rate_verdict(rate: int, r: dict, p: subprocess.CompletedProcess) -> dict:
    """Messages lost, publication speed, late samples and the sustained verdict of one run
    (``r`` its --json, ``p`` the orchestrator, run with ``--node-output all``)."""
    lost = sum(r["messages_missing"].values()) if r["messages_missing"] else 0
    # the simulator's own account: publication speed and samples published late
    m = re.search(r"\(([\d.]+)x real time\).*?late samples (\d+)", p.stderr)
    speed = float(m.group(1)) if m else r["simulated_s"] / r["wall_time_s"]
    late = int(m.group(2)) if m else -1
    return {"rate_hz": rate, "samples": r["samples"], "expected": r["samples_expected"], "lost": lost,
            "speed": speed, "late": late,
            "ok": lost == 0 and r["samples"] == r["samples_expected"] and speed >= 0.98}


# ------------------------------------------------------------------ 2. latency
def _listen(out_path: str, duration_s: float) -> None:
    """Separate process: receive times (monotonic) of /imu and /fault_status per stamp."""
    import rclpy
    from pifdi_msgs.msg import FaultStatus
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Imu

    rclpy.init()
    node = Node("bench_listener")
    t_imu: dict[int, float] = {}
    t_st: dict[int, float] = {}

    def rec(store):
        def cb(raw: bytes):
            sec, nsec = struct.unpack_from("<iI", raw, 4)   # CDR: 4-byte encapsulation, then header.stamp
            store.setdefault(sec * 1_000_000_000 + nsec, time.monotonic())   # first receipt (not a later
            # "no data" status carrying the last sample's stamp)
        return cb
    from pifdi_sim.graph.namespace import DEFAULT_NAMESPACE as NS      # the orchestrator's default
    node.create_subscription(Imu, f"{NS}/imu", rec(t_imu), QoSProfile(depth=1000), raw=True)
    node.create_subscription(FaultStatus, f"{NS}/fault_status", rec(t_st), QoSProfile(depth=1000), raw=True)
    ex = EventsExecutor()
    ex.add_node(node)
    t_end = time.monotonic() + duration_s
    while time.monotonic() < t_end and not os.path.exists(out_path + ".stop"):
        ex.spin_once(timeout_sec=0.1)
    lat = [t_st[k] - t_imu[k] for k in t_imu if k in t_st]
    Path(out_path).write_text(json.dumps({"latency_s": lat, "imu": len(t_imu), "status": len(t_st)}))
    rclpy.try_shutdown()


# the graph as an autopilot feeds it: no truth topics, /clock at 100 Hz (see 2. in the docstring)
DEPLOY = ("--no-truth", "--clock-rate", "100")


def latency_run(rate: int, duration: float, domain: int, extra: tuple = ()) -> dict:
    with tempfile.TemporaryDirectory() as td:
        out = str(Path(td) / "lat.json")
        lst = subprocess.Popen([sys.executable, __file__, "_listen", out, "300"], env=_env(domain), cwd=REPO)
        try:
            time.sleep(3.0)   # the listener is discovered while the graph starts (~5 s)
            r, _, p = _orchestrate(domain, "--pacing", "realtime", "--realtime-factor", "1.0", "--precompute",
                                   "--node-output", "all", "--duration", str(duration), *extra,
                                   "--set", f"sensors.imu_rate_hz={float(rate)}", "--set", f"fdi.rate_hz={float(rate)}")
            Path(out + ".stop").write_text("")
            lst.wait(timeout=30)
        finally:
            if lst.poll() is None:
                lst.kill()
        d = json.loads(Path(out).read_text())
    lat = sorted(d["latency_s"])
    verdict = _rate_verdict(rate, r, p)
    if not lat:
        return {**verdict, "n": 0}
    p99 = lat[min(len(lat) - 1, int(round(0.99 * (len(lat) - 1))))]
    return {**verdict, "n": len(lat), "median_ms": 1e3 * statistics.median(lat), "p99_ms": 1e3 * p99,
            "max_ms": 1e3 * lat[-1]}


# ------------------------------------------------------------------ 3. Case 1 wall time
def case1_run(domain: int) -> dict:
    r, wall_total, _ = _orchestrate(domain, "--pacing", "lockstep")
    t0 = time.monotonic()
    p = subprocess.run([str(BIN / "pifdi-case1"), "--no-figures", "--quiet"], cwd=REPO, capture_output=True, text=True)
    wall_ip = time.monotonic() - t0
    if p.returncode != 0:
        raise RuntimeError(p.stderr[-2000:])
    return {"graph_run_s": r["wall_time_s"], "graph_total_s": wall_total, "in_process_s": wall_ip,
            "graph_t_det": r["detection_time_s"], "graph_motor": r["isolated_motor"],
            "graph_severity": r["severity_fraction"]}


# ------------------------------------------------------------------ 4. one process against three
FDI_MODES = ("separate", "single")


def fdi_process_comparison(rates, duration: float, repeat: int, first_domain: int) -> int:
    """4.: per rate, ``repeat`` runs of each --fdi-process, alternated (the VM's drift is shared);
    prints the medians and the ratios single / separate. Returns the next domain index."""
    med, i = statistics.median, first_domain
    print("== 4. estimator stages in three processes vs one (--fdi-process), deployment inputs "
          f"({' '.join(DEPLOY)}), precomputed plant, real time, {duration:g} s a run, medians of {repeat}")
    for rate in rates:
        runs: dict[str, list] = {m: [] for m in FDI_MODES}
        for _ in range(repeat):
            for mode in FDI_MODES:
                i += 1
                runs[mode].append(latency_run(rate, duration, _domain(i), DEPLOY + ("--fdi-process", mode)))
        got = {}
        for mode, rs in runs.items():
            lat = [x for x in rs if x.get("n")]
            got[mode] = g = {"speed": med([x["speed"] for x in rs]), "lost": med([x["lost"] for x in rs]),
                             "late": med([x["late"] for x in rs]), "sustained": sum(x["ok"] for x in rs),
                             "median_ms": med([x["median_ms"] for x in lat]) if lat else math.nan,
                             "p99_ms": med([x["p99_ms"] for x in lat]) if lat else math.nan}
            print(f"  {rate:5d} Hz {mode:8s}: speed {g['speed']:.2f}x, lost {g['lost']:.0f} messages, "
                  f"{g['late']:.0f} samples >1 period late, sustained in {g['sustained']}/{len(rs)} runs; "
                  f"latency median {g['median_ms']:.2f} ms, p99 {g['p99_ms']:.2f} ms "
                  f"(p99 of the runs: {', '.join('%.1f' % x['p99_ms'] for x in lat)} ms)")
        a, b = got["single"], got["separate"]
        print(f"  {rate:5d} Hz single / separate: latency median x{a['median_ms'] / b['median_ms']:.2f}, "
              f"p99 x{a['p99_ms'] / b['p99_ms']:.2f}; lost {a['lost']:.0f} vs {b['lost']:.0f}")
    return i


def _sustained_rates(a, i: int) -> int:
    """Part 1: the highest rate sustained without loss; returns the runs' domain counter."""
    med = statistics.median
    print("== 1. real-time IMU rate without loss (precomputed plant, realtime factor 1)")
    best = None
    for rate in (int(x) for x in a.rates.split(",")):
        runs = []
        for _ in range(a.repeat):
            i += 1
            runs.append(rate_run(rate, a.duration, _domain(i)))
        ok = all(r["ok"] for r in runs)
        print(f"  {rate:5d} Hz: speed {med([r['speed'] for r in runs]):.2f}x real time, lost "
              f"{med([r['lost'] for r in runs]):.0f} messages, {med([r['late'] for r in runs]):.0f} samples published "
              f">1 period late (fault_status recorded {runs[0]['samples']}/{runs[0]['expected']}) "
              f"-> {'sustained' if ok else 'NOT sustained'}")
        if ok:
            best = rate
    print(f"  highest sustained IMU rate: {best or 'none'}{' Hz' if best else ''}")
    return i


def _latencies(a, i: int) -> int:
    """Part 2: IMU-to-status latency, full graph and deployment inputs; returns the counter."""
    med = statistics.median
    for rate in [int(x) for x in a.latency_rates.split(",") if x.strip()]:
        print(f"== 2. end-to-end latency, IMU publication -> fault_status ({rate} Hz, real time; "
              "target at 500 Hz: p99 <= 10 ms)")
        for label, extra in (("full graph (11 simulator topics, /clock per sample)", ()),
                             ("deployment inputs (--no-truth --clock-rate 100)", DEPLOY)):
            lats = []
            for _ in range(a.repeat):
                i += 1
                lats.append(latency_run(rate, a.duration, _domain(i), extra))
            if lats[0].get("n"):
                print(f"  {label}: median {med([x['median_ms'] for x in lats]):.2f} ms, "
                      f"p99 {med([x['p99_ms'] for x in lats]):.2f} ms, max {med([x['max_ms'] for x in lats]):.2f} ms "
                      f"over {lats[0]['n']} samples (p99 of the runs: "
                      f"{', '.join('%.1f' % x['p99_ms'] for x in lats)} ms)")
            else:
                print(f"  {label}: no sample received")
    return i


def main(argv=None) -> int:
    if argv is None and len(sys.argv) > 1 and sys.argv[1] == "_listen":
        _listen(sys.argv[2], float(sys.argv[3]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rates", default="250,500,1000", help="IMU rates to try [Hz] (default 250,500,1000)")
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per rate run (default 4)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per measurement; medians are printed (default 1)")
    ap.add_argument("--quick", action="store_true", help="skip the Case 1 lockstep vs in-process comparison")
    ap.add_argument("--latency-rates", default="250,500",
                    help="IMU rates of the latency measurement [Hz] "
                         "(default 250,500: one the graph sustains, and the target)")
    ap.add_argument("--fdi-rates", default="500,1000", help="IMU rates of 4. [Hz] (default 500,1000)")
    ap.add_argument("--fdi-only", action="store_true", help="run only 4. (one process against three)")
    a = ap.parse_args(argv)
    med = statistics.median
    if a.fdi_only:
        fdi_process_comparison([int(x) for x in a.fdi_rates.split(",")], a.duration, a.repeat, 0)
        return 0
    i = _sustained_rates(a, 0)
    i = _latencies(a, i)
    if not a.quick:
        print("== 3. Case 1 (20 s) wall time")
        cs = []
        for _ in range(a.repeat):
            i += 1
            cs.append(case1_run(_domain(i)))
        print(f"  graph, lockstep: {med([c['graph_run_s'] for c in cs]):.1f} s run "
              f"({med([c['graph_total_s'] for c in cs]):.1f} s incl. start-up, recording decode and report); "
              f"in-process: {med([c['in_process_s'] for c in cs]):.1f} s")
        c = cs[0]
        print(f"  graph result: detection {c['graph_t_det']:.3f} s, motor {c['graph_motor']}, "
              f"severity {c['graph_severity']:.3f}")
    fdi_process_comparison([int(x) for x in a.fdi_rates.split(",") if x.strip()], a.duration, a.repeat, i)
    return 0


if __name__ == "__main__":
    sys.exit(main())
