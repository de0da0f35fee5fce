#!/usr/bin/env python3
"""Make docs/logs.md's results tables from a folder of autopilot logs, with the user's commands.

For every ArduPilot ``.bin`` and PX4 ``.ulg`` under LOGS (default ../shared/logs), in order:

* ``pifdi-import LOG -o OUT/NAME``;
* a log whose import records a fault injection (ArduPilot SITL passthrough, a PX4
  fault-injection topic): ``pifdi-identify`` on its flight before the injection, then
  ``pifdi-replay --in-process`` with the params it wrote and ``--fault-time`` /
  ``--fault-motor`` from the import (the earliest time the injection can have happened);
* the other logs, by folder (one vehicle): each flight whose name contains ``good`` is a
  fault-free reference: ``pifdi-identify`` on the whole of it, then every *other* flight of
  the folder replayed with the params it wrote.

Each failure log, and each reference with its replays, is one job; ``--jobs`` run at a time
(default: the cores), and the rows do not depend on it.

Nothing is written by hand: every parameter comes from the logs. The tables go to stdout,
``--json FILE``, and with ``--write-docs`` between the markers of docs/logs.md.

    .venv/bin/python scripts/log_table.py --out /tmp/logtable --write-docs

``--params FILE`` (repeatable) puts a params file under each identified one in every replay
and ``--set NAME=VALUE`` a parameter over both: a detector preset on the same logs, with the
vehicle's identified values kept (docs/logs.md, "A simulation preset on the logs"). A replay
that refuses the parameters for a log (one that its IMU rate cannot resolve) gives a row
"refused: NAME at RATE" instead of a diagnosis::

    .venv/bin/python scripts/log_table.py --out /tmp/lt_step \
        --params config/presets/realistic_step.yaml --set detector.threshold_mode=fixed
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
START, END = "<!-- log-table:start (scripts/log_table.py) -->", "<!-- log-table:end -->"


class Refused(Exception):
    """A command refused a parameter for this log: its text is "refused: NAME at RATE"."""


def run(cmd: list[str], refusable: bool = False) -> str:
    """Run one pifdi command; its stdout, or SystemExit with its stderr. With ``refusable``, a
    command that refused a parameter for this log (exit 2 and its one line "parameter 'NAME'")
    raises :class:`Refused` instead."""
    p = subprocess.run([str(BIN / cmd[0]), *cmd[1:]], capture_output=True, text=True)
    if refusable and p.returncode == 2:
        why = next((ln for ln in p.stderr.splitlines() if ln.startswith("[ERROR] [") and "parameter '" in ln), None)
        if why:
            raise Refused(_short_refusal(why))
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-2000:]}")
    return p.stdout


def run_info(bag: Path) -> dict:
    from pifdi_sim.graph.bags import bag_run_info
    return bag_run_info(bag)


def import_log(log: Path, out: Path) -> tuple[Path, dict]:
    bag = out / f"{log.parent.name}_{log.stem}"
    run(["pifdi-import", str(log), "-o", str(bag), "--force"])
    return bag, run_info(bag)


def identify(bag: Path) -> tuple[Path, dict]:
    params, js = bag.with_name(bag.name + "_identified.yaml"), bag.with_name(bag.name + "_identify.json")
    run(["pifdi-identify", str(bag), "--write", str(params), "--json", str(js)])
    return params, json.loads(js.read_text())


def replay(bag: Path, params: Path, tag: str, fault=None, under=(), sets=()) -> dict:
    """``pifdi-replay --in-process`` of ``bag`` with the params files ``under``, then the
    identified ``params`` (the vehicle's values win), then ``--set`` each of ``sets``."""
    js, png = bag.with_name(f"{bag.name}_{tag}.json"), bag.with_name(f"{bag.name}_{tag}.png")
    cmd = ["pifdi-replay", str(bag), "--in-process"]
    for f in under:
        cmd += ["--params", str(f)]
    cmd += ["--params", str(params), "--json", str(js), "--png", str(png), "-q"]
    for kv in sets:
        cmd += ["--set", kv]
    if fault:
        cmd += ["--fault-time", f"{fault['earliest_s']:.6f}", "--fault-motor", str(fault["motors"][0])]
    try:
        run(cmd, refusable=True)
    except Refused as exc:            # the parameters do not fit this log (e.g. its IMU rate): a row says so
        return {"refused": str(exc)}
    return json.loads(js.read_text())["log_report"]


def _short_refusal(line: str) -> str:
    """"refused: NAME at RATE" of a command's one-line refusal ("... the bag's IMU runs at
    25.01 Hz: parameter 'NAME': ...")."""
    name = line.split("parameter '", 1)[1].split("'", 1)[0]
    rate = line.split(" Hz:", 1)[0].rsplit(" ", 1)[-1] + " Hz" if "runs at" in line else ""
    return f"refused: {name}" + (f" at {rate}" if rate else "")


def _decl(rep: dict) -> dict | None:
    return rep.get("declaration")


def _after(decl: dict | None, s: float) -> str:
    if not decl:
        return "-"
    sev = next((x for x in decl["severity"] if x["after_s"] == s), None)
    if not sev or sev.get("motor") is None:
        return "n/a"
    n = sev.get("n")
    return f"motor {sev['motor']} {sev['kind']}" + (f", {n:.2f} N" if n is not None else "")


def failure_row(log: Path, info: dict, ident: dict, rep: dict) -> dict:
    inj = info["source"]["injections"][0]
    f = rep.get("fault", {})
    d = f.get("declaration")
    full = rep.get("declaration") if d and rep.get("declaration", {}).get("t_s") == d["t_s"] else None
    return dict(log=f"{log.parent.name}/{log.name}", autopilot=info["source"]["version"].split(" (")[0],
                geometry=info["params"]["airframe.geometry"], imu_hz=info["source"]["rates_hz"]["imu"],
                injection_s=inj["earliest_s"], injection_logged_s=inj["t_s"], motor=inj["motors"][0],
                false_alarms=len(f.get("false_alarms", [])), declared_s=d["t_s"] if d else None,
                declared_motor=d["motor"] if d else None, declared_kind=d["kind"] if d else None,
                latency_s=f.get("latency_s"), motor_correct=f.get("motor_correct"),
                after_05=_after(full, 0.5), after_1=_after(full, 1.0),
                tau_s=ident["params"].get("dob.tau_s"), threshold_n_m=ident["params"].get("detector.threshold_n_m"),
                refused=rep.get("refused"))


def flight_row(ref: Path, flight: Path, ident: dict, rep: dict) -> dict:
    d = _decl(rep)
    return dict(reference=ref.name, flight=flight.name, declared_s=d["t_s"] if d else None,
                declared_motor=d["motor"] if d else None, declared_kind=d["kind"] if d else None,
                after_1=_after(d, 1.0), n_declarations=len(rep.get("declarations") or []),
                tau_s=ident["params"].get("dob.tau_s"), threshold_n_m=ident["params"].get("detector.threshold_n_m"),
                trim_n_m=ident["params"].get("trim.moment_n_m"), refused=rep.get("refused"))


def find_logs(logs: Path, only=()) -> list[Path]:
    """The .bin and .ulg files under ``logs``, sorted; with ``only``, those whose path relative
    to ``logs`` matches one of the glob patterns."""
    found = sorted([*logs.rglob("*.bin"), *logs.rglob("*.ulg")])
    return [p for p in found if not only or any(p.relative_to(logs).match(pat) for pat in only)]


def evaluate(logs: Path, out: Path, progress=print, only=(), under=(), sets=(), jobs: int = 1) -> dict:
    """The rows of every log (module docstring); each replay with the params files ``under``
    beneath the identified file and ``sets`` above it (:func:`replay`). The logs are imported
    one after the other; then each failure log, and each reference flight with the replays of
    the others by its file, is one job, ``jobs`` at a time (each job's commands are processes
    of their own, and its files are its own); the rows keep the order of the logs."""
    out.mkdir(parents=True, exist_ok=True)
    tasks = []                   # (kind, function) in the order of the rows
    groups: dict[Path, list[tuple[Path, Path]]] = {}
    for log in find_logs(logs, only):
        progress(f"import {log.relative_to(logs)}")
        bag, info = import_log(log, out)
        inj = info["source"].get("injections") or []
        if inj and inj[0]["motors"]:
            tasks.append(("failures", lambda log=log, bag=bag, info=info, inj=inj: _failure_job(
                log, bag, info, inj[0], under, sets, logs, progress)))
        else:
            groups.setdefault(log.parent, []).append((log, bag))
    for folder, members in groups.items():
        refs = [m for m in members if "good" in m[0].stem]
        if not refs:
            progress(f"{folder.name}: {len(members)} log(s) without a recorded injection and no 'good' flight "
                     f"to identify the vehicle on: not replayed ({', '.join(m[0].name for m in members)})")
        for ref_log, ref_bag in refs:
            tasks.append(("flights", lambda ref_log=ref_log, ref_bag=ref_bag, members=members, folder=folder:
                          _reference_job(ref_log, ref_bag, members, folder, under, sets, logs, progress)))
    from concurrent.futures import ThreadPoolExecutor
    res = {"failures": [], "flights": []}
    with ThreadPoolExecutor(max(1, int(jobs))) as ex:
        futures = [(kind, ex.submit(fn)) for kind, fn in tasks]
        for kind, fut in futures:
            res[kind] += fut.result()
    return res


def _failure_job(log, bag, info, injection, under, sets, logs, progress) -> list[dict]:
    """The row of one failure log: identified before its injection, replayed with that file."""
    progress(f"identify and replay {log.relative_to(logs)}")
    params, ident = identify(bag)
    return [failure_row(log, info, ident, replay(bag, params, "replay", injection, under, sets))]


def _reference_job(ref_log, ref_bag, members, folder, under, sets, logs, progress) -> list[dict]:
    """The rows of one reference flight: the other flights of its folder replayed with its file."""
    progress(f"identify {ref_log.relative_to(logs)}; replay the other flights of {folder.name}")
    params, ident = identify(ref_bag)
    rows = []
    for log, bag in members:
        if log != ref_log:
            rep = replay(bag, params, f"by_{ref_log.stem}", None, under, sets)
            rows.append(flight_row(ref_log, log, ident, rep))
    return rows


def _t(x, fmt="{:.3f}") -> str:
    return "-" if x is None else fmt.format(x)


def markdown(res: dict) -> str:
    lines = ["| log | autopilot, frame | IMU | injection [s] (motor) | alarms before | declared [s], motor, kind "
             "| latency | at +0.5 s | at +1 s | dob.tau_s, threshold |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["failures"]:
        right = "" if r["motor_correct"] is None else (" (right)" if r["motor_correct"] else " (WRONG)")
        logged = "" if abs(r["injection_logged_s"] - r["injection_s"]) < 1e-6 else \
            f", logged {r['injection_logged_s']:.3f}"
        declared = r.get("refused") or f"{_t(r['declared_s'])}, {r['declared_motor']}{right}, {r['declared_kind']}"
        alarms = "-" if r.get("refused") else r["false_alarms"]
        lines.append(f"| {r['log']} | {r['autopilot']}, {r['geometry']} | {r['imu_hz']:.0f} Hz | "
                     f"{r['injection_s']:.3f}{logged} ({r['motor']}) | {alarms} | "
                     f"{declared} | "
                     f"{_t(r['latency_s'], '{:+.3f} s')} | {r['after_05']} | {r['after_1']} | "
                     f"{r['tau_s']:g} s, {r['threshold_n_m']:.3f} N m |")
    lines += ["", "| flight | params, trim, threshold identified on | first declaration [s], motor, kind | at +1 s "
              "| declarations | dob.tau_s, threshold |", "|---|---|---|---|---|---|"]
    for r in res["flights"]:
        decl = "none" if r["declared_s"] is None else f"{r['declared_s']:.3f}, {r['declared_motor']}, " \
                                                     f"{r['declared_kind']}"
        decl = r.get("refused") or decl
        n = "-" if r.get("refused") else r["n_declarations"]
        lines.append(f"| {r['flight']} | {r['reference']} | {decl} | {r['after_1']} | {n} | "
                     f"{r['tau_s']:g} s, {r['threshold_n_m']:.3f} N m |")
    return "\n".join(lines)


def write_docs(text: str, path: Path = REPO / "docs" / "logs.md") -> None:
    doc = path.read_text()
    if START not in doc or END not in doc:
        raise SystemExit(f"{path}: no {START} ... {END} markers")
    a, b = doc.index(START) + len(START), doc.index(END)
    path.write_text(doc[:a] + "\n" + text + "\n" + doc[b:])


def options_problem(files, sets) -> str | None:
    """What is wrong with ``--params`` / ``--set`` before any log is read (a missing file, a
    misspelled or out-of-range name, as the schema says), else None."""
    from pifdi_sim.graph.replay import parse_sets
    from pifdi_sim.parameters import run_params
    for f in files:
        if not Path(f).is_file():
            return f"no params file {f}"
    try:
        run_params(files, parse_sets(sets))
    except (ValueError, SystemExit) as exc:     # ParameterError is a ValueError
        return str(exc)
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--logs", type=Path, default=REPO.parent / "shared" / "logs", help="folder of logs")
    ap.add_argument("--out", type=Path, required=True, help="folder for the bags, params, JSON and PNG files")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    ap.add_argument("--write-docs", action="store_true", help="put the tables into docs/logs.md")
    ap.add_argument("--only", action="append", default=[], metavar="GLOB",
                    help="only the logs whose path under --logs matches (repeatable), e.g. 'px4_rflymad/*'")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N",
                    help="identify-and-replay jobs at a time (default: the cores, %(default)s); the rows do not "
                         "depend on it")
    ap.add_argument("--params", action="append", default=[], type=Path, metavar="FILE",
                    help="a params file under each identified one in every replay (repeatable), e.g. a "
                         "detector preset: the identified vehicle values win over it")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a parameter over both in every replay (repeatable), e.g. detector.threshold_mode=fixed "
                         "to keep the identified threshold under a preset with an airspeed schedule")
    a = ap.parse_args(argv)
    if not a.logs.is_dir():
        print(f"log_table: error: no folder {a.logs}", file=sys.stderr)
        return 2
    if a.write_docs and a.only:
        print("log_table: error: --write-docs needs every log (no --only)", file=sys.stderr)
        return 2
    if a.write_docs and (a.params or a.set):
        print("log_table: error: --write-docs writes the identified parameters' table (no --params / --set)",
              file=sys.stderr)
        return 2
    if a.jobs < 1:
        print(f"log_table: error: --jobs must be >= 1, got {a.jobs}", file=sys.stderr)
        return 2
    problem = options_problem(a.params, a.set)
    if problem:
        print(f"log_table: error: {problem}", file=sys.stderr)
        return 2
    res = evaluate(a.logs, a.out, progress=lambda s: print(f"[log_table] {s}", file=sys.stderr), only=a.only,
                   under=a.params, sets=a.set, jobs=a.jobs)
    text = markdown(res)
    print(text)
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))
    if a.write_docs:
        write_docs(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
