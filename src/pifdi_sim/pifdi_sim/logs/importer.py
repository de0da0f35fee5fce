"""``pifdi-import LOG [-o BAG]``: an ArduPilot (.bin) or PX4 (.ulg) log into a pifdi bag and a
vehicle params file, for ``pifdi-replay BAG --params BAG_vehicle.yaml``.

The bag (rosbag2 MCAP, pifdi's bag writer) holds the estimators' inputs at their own log
stamps — ``/imu`` (with the attitude), ``/odom``, ``/motor_commands`` (normalised, pifdi's
motor order), ``/battery`` (the voltage, when logged) — and the log's events on
``/log_events``. The params file (ROS 2, ``/**: ros__parameters``) holds the geometry and
the output normalisation derived from the log's parameters, the reference battery voltage
(logs/battery.py), the edge options a replay of autopilot data needs (command_source
motors, normalized commands, sync_mode latest) and fdi.rate_hz = the IMU rate; mass,
inertia and arm length are not in the logs: from ``--vehicle FILE``, else stated guesses.
An unsupported file, a missing message or an unsupported frame: one line, exit 2.
docs/logs.md has the details.
"""
from __future__ import annotations

import argparse
import math
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .common import FlightLog, LogImportError, interval_quantile_s, trim_to_inputs
from .rates import log_settings, rate_matched
from .vehicle import CommandMap, command_map, default_vehicle

GEOMETRY_FILE_NAME = "px4_ca_rotors"


@dataclass
class Imported:
    """What an import made: the log, the command map, the commands, the params and what to say."""

    log: FlightLog
    cmap: CommandMap
    u: np.ndarray                       # (n_out, N) normalised commands, pifdi motor order
    params: dict[str, Any]
    guessed: list[str]                  # parameter names that are guesses ...
    guess_source: str = ""              # ... of this default vehicle (vehicle.DEFAULT_VEHICLE)
    passthrough: list = field(default_factory=list)
    lines: list[str] = field(default_factory=list)
    thrust_scale: np.ndarray | None = None      # (n_out,) battery s(V) at the command stamps
    battery_line: str = ""                      # the summary's reference-voltage line


def read_log(path) -> FlightLog:
    """The log, by its first bytes (a DataFlash .bin or a ULog .ulg); LogImportError otherwise."""
    from .ardupilot import is_dataflash, read_dataflash
    from .px4 import is_ulog, read_ulog
    path = Path(path)
    if not path.is_file():
        raise LogImportError(f"{path}: no such file")
    if is_ulog(path):
        return read_ulog(path)
    if is_dataflash(path):
        return read_dataflash(path)
    raise LogImportError(f"{path}: not an ArduPilot DataFlash (.bin) or PX4 ULog (.ulg) log "
                         "(telemetry .tlog and text .log are not supported)")


def import_log(path, vehicle_file=None, rebuild: bool = True) -> Imported:
    """Read the log and derive the commands and the vehicle params (nothing written).
    ``rebuild=False`` reports a passthrough injection but keeps the logged outputs."""
    log = read_log(path)
    dropped = trim_to_inputs(log)
    cmap = command_map(log)
    imp = Imported(log=log, cmap=cmap, u=cmap.normalize(log.outputs), params={}, guessed=[])
    if dropped:
        imp.lines.append(f"{dropped} IMU / velocity samples dropped: before the first velocity and output "
                         f"sample or outside the attitude's span ({log.att_t_us[0] * 1e-6:.3f}-"
                         f"{log.att_t_us[-1] * 1e-6:.3f} s)")
    if log.autopilot == "ardupilot":
        _rebuild_passthrough(imp, rebuild)
    t_end = min([p.t_on_us for p in imp.passthrough], default=None)
    from . import battery
    v_ref, how = battery.reference_voltage(log, imp.u)
    imp.thrust_scale = battery.scale_at(log, v_ref, cmap.linear_fraction, log.out_t_us)
    imp.battery_line = battery.summary_line(log, v_ref, how, imp.thrust_scale)
    tw = thrust_to_weight(log, cmap, imp.u, t_end, imp.thrust_scale)
    imp.params, imp.guessed, imp.guess_source = vehicle_params(log, cmap, vehicle_file, tw, v_ref)
    return imp


def _rebuild_passthrough(imp: Imported, rebuild: bool = True) -> None:
    """Find SITL's RC-passthrough injection and rebuild the failed motor's command (passthrough.py)."""
    from pifdi_estimators.airframe import build_airframe
    from .passthrough import find_passthrough, rebuild_command
    log, cmap = imp.log, imp.cmap
    alloc = build_airframe({"airframe.geometry": cmap.geometry}).allocation   # its row space is all that counts
    for pt in find_passthrough(log.params, log.param_changes, cmap.channels):
        frac, mask = rebuild_command(log.out_t_us, cmap.thrust_fraction(imp.u), pt.motor, pt.t_on_us, pt.t_off_us,
                                     alloc)
        end = f"{pt.t_off_us * 1e-6:.3f} s" if pt.t_off_us is not None else "the end of the log"
        imp.passthrough.append(pt)
        what = (f"its command is rebuilt from the other {cmap.n_motors - 1} motors (passthrough.py) from "
                f"{pt.t_on_us * 1e-6:.3f} s to {end}, {int(mask.sum())} samples" if rebuild
                else "kept as logged (--no-rebuild)")
        if rebuild:
            imp.u[mask, pt.motor - 1] = cmap.command_from_fraction(frac[mask, pt.motor - 1])
        imp.lines.append(f"passthrough: SERVO{pt.channel}_FUNCTION set to 1 (RC passthrough) at "
                         f"{pt.t_on_us * 1e-6:.3f} s: motor {pt.motor}'s logged output is the RC input, not the "
                         f"mixer's command; {what}")


def _airframe_only(params: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in params.items() if k.startswith("airframe.")}


def thrust_to_weight(log: FlightLog, cmap: CommandMap, u: np.ndarray, t_end_us: int | None,
                     scale: np.ndarray | None = None) -> float | None:
    """Total maximum thrust over weight measured on the log: the median, over the samples with
    every motor above 5 % (in flight) before ``t_end_us``, of N (-a_z) / (g s sum_i t_i), with a_z
    the body-z specific force (IMU, nearest sample), t_i the thrust fractions (mass-free:
    sum_i f_i = m (-a_z)) and s the battery's thrust scale s(V) at each command (``scale``, per
    output sample; None: 1), so it is the thrust at the reference voltage. None with fewer than
    20 such samples."""
    t = log.out_t_us
    keep = np.all(u > 0.05, axis=1) & (t < t_end_us if t_end_us is not None else True)
    if keep.sum() < 20:
        return None
    k = np.clip(np.searchsorted(log.imu_t_us, t[keep]), 0, len(log.imu_t_us) - 1)
    total = np.sum(cmap.thrust_fraction(u[keep]), axis=1) * (1.0 if scale is None else scale[keep])
    ratio = cmap.n_motors * -log.accel[k, 2] / (9.81 * total)
    return float(max(1.0, np.median(ratio)))


def vehicle_params(log: FlightLog, cmap: CommandMap, vehicle_file=None, tw: float | None = None,
                   reference_voltage_v: float = 0.0) -> tuple[dict[str, Any], list[str], str]:
    """(flat params, names that are guesses, the default vehicle they come from): log-derived
    values, then the user's --vehicle file."""
    p: dict[str, Any] = {"airframe.geometry": cmap.geometry}
    rates = log.rates_hz()
    p["fdi.rate_hz"] = round(rates["imu"], 3)
    p.update(log_settings(p["fdi.rate_hz"]))
    p.update({"input_frame": "frd_ned", "command_source": "motors", "motor_command_units": "normalized",
              "sync_mode": "latest", "sync_max_age_s": sync_max_age_s(log),
              "thrust_curve.linear_fraction": round(cmap.linear_fraction, 6), "thrust_curve.max_thrust_n": 0.0,
              "thrust_curve.reference_voltage_v": float(reference_voltage_v)})
    if tw is not None:
        p["airframe.thrust_to_weight"] = round(tw, 4)
    which, guesses = default_vehicle(log)
    if "arm_length_m" in cmap.logged:
        guesses.pop("airframe.arm_length_m")
        p["airframe.arm_length_m"] = cmap.logged["arm_length_m"]
    user = _read_vehicle_file(vehicle_file) if vehicle_file else {}
    guessed = [k for k in guesses if k not in user]
    p.update({k: v for k, v in guesses.items() if k in guessed})
    p.update(user)
    return p, guessed, which


def sync_max_age_s(log: FlightLog) -> float:
    """1.5 x the 99th-percentile interval of the slowest held input (odometry or commands), >= 0.05 s."""
    worst = max(interval_quantile_s(log.vel_t_us, 0.99), interval_quantile_s(log.out_t_us, 0.99))
    return float(min(9.0, max(0.05, math.ceil(150.0 * worst) / 100.0)))


def _read_vehicle_file(path) -> dict[str, Any]:
    """The ``/**`` parameters of a user's params file (its airframe.* and any other)."""
    from pifdi_estimators.params import load_params
    try:
        return load_params([path])
    except (FileNotFoundError, ValueError) as exc:
        raise LogImportError(f"--vehicle {path}: {exc}") from None


# ------------------------------------------------------------------ writing
def write_outputs(imp: Imported, bag: Path, params_out: Path, force: bool = False) -> int:
    """Write the params file (validated) and the bag; returns the bag's message count."""
    from ..graph.bags import write_bag
    from .messages import battery_records, event_records, imu_records, motor_records, odom_records
    if bag.exists():
        if not force:
            raise LogImportError(f"{bag} exists (use --force to overwrite)")
        shutil.rmtree(bag) if bag.is_dir() else bag.unlink()
    write_params(imp, params_out)
    f_max = max_thrust_n(imp.params)
    thrust = f_max * imp.cmap.thrust_fraction(imp.u)
    if imp.thrust_scale is not None:
        thrust = thrust * imp.thrust_scale[:, None]
    # held inputs first: at an equal stamp the bag gives odometry, voltage and commands before the IMU sample
    records = [*odom_records(imp.log), *battery_records(imp.log), *motor_records(imp.log.out_t_us, imp.u, thrust),
               *imu_records(imp.log), *event_records(imp.log)]
    run_info = {"scenario": imp.log.path.stem, "params": imp.params,
                "source": {"log": str(imp.log.path.resolve()), "autopilot": imp.log.autopilot,
                           "version": imp.log.version, "inputs": imp.log.sources,
                           "rates_hz": imp.log.rates_hz(), "guessed": imp.guessed,
                           "guess_source": imp.guess_source,
                           "passthrough": [vars(p) for p in imp.passthrough],
                           "injections": injections(imp)}}
    return write_bag(bag, records, run_info=run_info)


def injections(imp: Imported) -> list[dict]:
    """Every fault injection the log records (the SITL passthroughs and the log's own), sorted:
    {t_s (as logged), earliest_s (the injection is in (earliest_s, t_s]), motors, source, text}."""
    out = [{"t_s": p.t_on_us * 1e-6, "earliest_s": p.t_on_us * 1e-6, "motors": [p.motor],
            "source": "ardupilot SERVOn_FUNCTION", "text": f"SERVO{p.channel}_FUNCTION set to 1 (RC passthrough)"}
           for p in imp.passthrough]
    n = imp.cmap.n_motors
    out += [{"t_s": i["t_us"] * 1e-6, "earliest_s": i["earliest_us"] * 1e-6,
             "motors": [m for m in i["motors"] if m <= n], "source": i["source"], "text": i["text"]}
            for i in imp.log.injections]
    return sorted(out, key=lambda i: i["t_s"])


def max_thrust_n(params: dict[str, Any]) -> float:
    """Per-motor f_max of the params (the airframe's thrust_to_weight m g / N)."""
    from pifdi_estimators.airframe import build_airframe
    return float(build_airframe(_airframe_only(params)).f_max_n)


def write_params(imp: Imported, path: Path) -> None:
    """The vehicle params file (and a geometry file for a CA_ROTOR* layout), validated."""
    import yaml
    from ..parameters import validate_file
    path.parent.mkdir(parents=True, exist_ok=True)
    if imp.cmap.azimuth_deg is not None:
        gfile = path.with_name(path.stem + "_geometries.yaml")
        gfile.write_text(yaml.safe_dump({GEOMETRY_FILE_NAME: {
            "description": f"PX4 CA_ROTOR* layout of {imp.log.path.name}",
            "azimuth_deg": imp.cmap.azimuth_deg, "spin": imp.cmap.spin}}))
        imp.params["airframe.geometry_file"] = str(gfile.resolve())
    from pifdi_estimators.params import nest
    root = nest(imp.params)
    head = [f"# Vehicle params of {imp.log.path.name} ({imp.log.version}), written by pifdi-import.",
            "# From the log: " + ", ".join(f"{k} {v:g}" for k, v in imp.cmap.logged.items()) + ".",
            "# Guesses (not in the log; give pifdi-import --vehicle FILE): " + (", ".join(imp.guessed) or "none")
            + (f" ({imp.guess_source} default vehicle)." if imp.guessed else ".")]
    path.write_text("\n".join(head) + "\n" + yaml.safe_dump({"/**": {"ros__parameters": root}}, sort_keys=False))
    try:
        validate_file(str(path))
        max_thrust_n(imp.params)
    except ValueError as exc:
        raise LogImportError(f"the vehicle params do not validate: {exc}") from None


# ------------------------------------------------------------------ report
def summary(imp: Imported, bag: Path, params_out: Path, n: int) -> list[str]:
    log, cmap, p = imp.log, imp.cmap, imp.params
    r = log.rates_hz()
    span = f"{log.imu_t_us[0] * 1e-6:.3f}-{log.imu_t_us[-1] * 1e-6:.3f} s"
    rng = (f"PWM {cmap.pwm_min[0]:g}-{cmap.pwm_max[0]:g} us, spin {cmap.spin_min:g}-{cmap.spin_max:g}"
           if cmap.kind == "pwm" else "actuator_motors [0, 1]")
    out = [f"pifdi-import: {log.path.name} ({log.version}), log time {span}",
           f"  /imu            {len(log.imu_t_us):6d} msgs {r['imu']:7.2f} Hz  {log.sources['imu']}; attitude "
           f"{log.sources['attitude']} at {r['attitude']:.2f} Hz, slerp to the IMU stamps",
           f"  /odom           {len(log.vel_t_us):6d} msgs {r['velocity']:7.2f} Hz  {log.sources['velocity']} "
           "(velocity rotated into the body frame)",
           f"  /motor_commands {len(log.out_t_us):6d} msgs {r['outputs']:7.2f} Hz  {log.sources['outputs']} "
           f"channels {[c + 1 for c in cmap.channels]} -> motors 1..{cmap.n_motors}; {rng} -> normalized",
           *_battery_topic_line(log),
           f"  /log_events     {len(log.events):6d} msgs",
           f"  geometry {cmap.geometry}; thrust_curve.linear_fraction {cmap.linear_fraction:.4f}; "
           f"sync_mode latest, sync_max_age_s {p['sync_max_age_s']:g}; fdi.rate_hz {p['fdi.rate_hz']:g}"]
    if imp.battery_line:
        out.append("  " + imp.battery_line)
    if "airframe.thrust_to_weight" in p:
        at = " at the reference voltage" if p.get("thrust_curve.reference_voltage_v", 0.0) > 0 else ""
        out.append(f"  airframe.thrust_to_weight {p['airframe.thrust_to_weight']:g}: measured on the log (IMU z "
                   f"specific force against the commands{at}, in flight, before any injection)")
    out += ["  " + s for s in cmap.notes + imp.lines]
    if imp.guessed:
        out.append("  GUESSES (not in the log; give --vehicle FILE): "
                   + ", ".join(f"{k} {p[k]}" for k in imp.guessed) + f" ({imp.guess_source} default vehicle)")
    out.append(f"  for the IMU's {p['fdi.rate_hz']:g} Hz (logs/rates.py): "
               + ", ".join(f"{k} {p[k]:g}" for k in rate_matched(p["fdi.rate_hz"]))
               + "; isolation.sign_test on (loss or gain)")
    out += [f"  bag    -> {bag} ({n} messages, MCAP)", f"  params -> {params_out} (validated)",
            f"  replay: pifdi-replay {bag} --in-process --params {params_out}"]
    return out


def _battery_topic_line(log: FlightLog) -> list[str]:
    from .common import rate_hz
    if not len(log.bat_t_us):
        return []
    return [f"  /battery        {len(log.bat_t_us):6d} msgs {rate_hz(log.bat_t_us):7.2f} Hz  "
            f"{log.sources.get('battery', '')} (voltage, current)"]


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pifdi-import", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log", help="ArduPilot DataFlash .bin or PX4 ULog .ulg")
    ap.add_argument("-o", "--output", metavar="BAG", help="bag directory to write (default: the log's name, here)")
    ap.add_argument("--params-out", metavar="FILE", help="vehicle params file (default: BAG_vehicle.yaml)")
    ap.add_argument("--vehicle", metavar="FILE",
                    help="params file with what the log lacks (airframe.mass_kg, inertia_kg_m2, arm_length_m ...)")
    ap.add_argument("--force", action="store_true", help="overwrite an existing bag")
    ap.add_argument("--no-rebuild", action="store_true",
                    help="keep a passthrough-injected motor's logged output (what it got) instead of rebuilding "
                         "the mixer's command")
    return ap


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    bag = Path(a.output) if a.output else Path.cwd() / Path(a.log).stem
    params_out = Path(a.params_out) if a.params_out else bag.with_name(bag.name + "_vehicle.yaml")
    try:
        imp = import_log(a.log, a.vehicle, rebuild=not a.no_rebuild)
        n = write_outputs(imp, bag, params_out, a.force)
    except LogImportError as exc:
        print(f"pifdi-import: error: {exc}", file=sys.stderr)
        return 2
    print("\n".join(summary(imp, bag, params_out, n)))
    return 0


def cli() -> None:
    sys.exit(main())


if __name__ == "__main__":
    cli()
