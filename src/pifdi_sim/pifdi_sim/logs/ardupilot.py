"""ArduPilot DataFlash ``.bin`` logs (pymavlink) -> :class:`FlightLog`.

Inputs, by message (the lowest IMU instance and the lowest EKF core, or the first found):

* ``IMU`` GyrX..Z [rad/s], AccX..Z [m/s^2]: body FRD, specific force (z = -g at rest);
* attitude: ``XKQ`` (EKF3) or ``NKQ`` (EKF2) Q1..Q4, else ``AHR2`` Q1..Q4 (w, x, y, z, body FRD -> NED);
* velocity / position: ``XKF1`` (EKF3) or ``NKF1`` (EKF2) VN, VE, VD, PN, PE, PD (NED);
* outputs: ``RCOU`` C1..C14 [PWM us], one column per servo channel;
* battery: ``BAT`` Volt [V] (the measured voltage, not the resting estimate VoltR), Curr
  [A], instance 0 (else the lowest); none when the log has no BAT;
* events: ``MSG`` texts, ``EV`` ids, ``ERR`` subsystem / code, ``MODE`` changes and the
  parameter changes after the start (``PARM``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import FlightLog, LogImportError, sorted_unique

COPTER_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
                7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD",
                17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS", 21: "SMART_RTL",
                22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL"}
# ArduCopter LogEvent ids (the common ones; others are given as numbers)
EVENTS = {10: "ARMED", 11: "DISARMED", 15: "AUTO_ARMED", 17: "LAND_COMPLETE_MAYBE", 18: "LAND_COMPLETE",
          19: "LOST_GPS", 25: "SET_HOME", 28: "NOT_LANDED", 54: "MOTORS_EMERGENCY_STOPPED",
          55: "MOTORS_EMERGENCY_STOP_CLEARED", 56: "MOTORS_INTERLOCK_DISABLED", 57: "MOTORS_INTERLOCK_ENABLED",
          62: "EKF_YAW_RESET", 80: "LANDING_GEAR_DEPLOYED", 81: "LANDING_GEAR_RETRACTED"}
# LogErrorSubsystem
ERR_SUBSYSTEMS = {1: "MAIN", 2: "RADIO", 3: "COMPASS", 4: "OPTFLOW", 5: "FAILSAFE_RADIO", 6: "FAILSAFE_BATT",
                  7: "FAILSAFE_GPS", 8: "FAILSAFE_GCS", 9: "FAILSAFE_FENCE", 10: "FLIGHT_MODE", 11: "GPS",
                  12: "CRASH_CHECK", 13: "FLIP", 14: "AUTOTUNE", 15: "PARACHUTES", 16: "EKFCHECK",
                  17: "FAILSAFE_EKFINAV", 18: "BARO", 19: "CPU", 20: "FAILSAFE_ADSB", 21: "TERRAIN",
                  22: "NAVIGATION", 23: "FAILSAFE_TERRAIN", 24: "EKF_PRIMARY", 25: "THRUST_LOSS_CHECK",
                  26: "FAILSAFE_SENSORS", 27: "FAILSAFE_LEAK", 28: "PILOT_INPUT", 29: "FAILSAFE_VIBE"}
WANTED = ["IMU", "XKQ", "NKQ", "AHR2", "XKF1", "NKF1", "RCOU", "BAT", "PARM", "MSG", "EV", "ERR", "MODE"]
N_RCOU = 14


def is_dataflash(path: Path) -> bool:
    """A DataFlash log starts with the message header 0xA3 0x95."""
    with open(path, "rb") as f:
        return f.read(2) == b"\xa3\x95"


def read_dataflash(path) -> FlightLog:
    """Read the estimators' inputs, the events and the parameters of a DataFlash log."""
    path = Path(path)
    rows = _collect(path)
    params, changes = _params(rows["PARM"])
    imu, imu_src = _pick(rows, ["IMU"], "I", path, "IMU (gyro and accelerometer)")
    att, att_src = _pick(rows, ["XKQ", "NKQ", "AHR2"], "C", path, "XKQ, NKQ or AHR2 (attitude quaternion)")
    vel, vel_src = _pick(rows, ["XKF1", "NKF1"], "C", path, "XKF1 or NKF1 (EKF velocity)")
    if not rows["RCOU"]:
        raise LogImportError(f"{path}: no RCOU messages (motor outputs) in this DataFlash log")
    t, gyro, acc = sorted_unique(_col(imu, "TimeUS"), _cols(imu, ("GyrX", "GyrY", "GyrZ")),
                                 _cols(imu, ("AccX", "AccY", "AccZ")))
    ta, q = sorted_unique(_col(att, "TimeUS"), _cols(att, ("Q1", "Q2", "Q3", "Q4")))
    tv, v, p = sorted_unique(_col(vel, "TimeUS"), _cols(vel, ("VN", "VE", "VD")), _cols(vel, ("PN", "PE", "PD")))
    rc = [d for _, d in rows["RCOU"]]
    chans = [f"C{k}" for k in range(1, N_RCOU + 1) if f"C{k}" in rc[0]]
    to, out = sorted_unique(_col(rc, "TimeUS"), _cols(rc, chans))
    version = next((m["Message"] for _, m in rows["MSG"] if str(m["Message"]).startswith(("ArduCopter", "Ardu"))),
                   "ArduPilot")
    log = FlightLog(autopilot="ardupilot", path=path, version=version, params=params, param_changes=changes,
                    imu_t_us=t, gyro=gyro, accel=acc, att_t_us=ta, att_q=q, vel_t_us=tv, vel_ned=v, pos_ned=p,
                    out_t_us=to, outputs=out.astype(float), output_kind="pwm", events=_events(rows, changes),
                    sources={"imu": imu_src, "attitude": att_src, "velocity": vel_src, "outputs": "RCOU"})
    _battery(rows["BAT"], log)
    return log


def _battery(recs, log: FlightLog) -> None:
    """``BAT`` Volt, Curr of instance 0 (the lowest logged) into ``log.bat_*``; nothing without BAT."""
    recs = [d for _, d in recs if "Volt" in d]
    if not recs:
        return
    inst = [int(d.get("Instance", d.get("Inst", 0))) for d in recs]
    sel = [d for d, i in zip(recs, inst) if i == min(inst)]
    log.bat_t_us, log.bat_voltage_v, log.bat_current_a = sorted_unique(
        _col(sel, "TimeUS"), np.array([float(d["Volt"]) for d in sel]),
        np.array([float(d.get("Curr", np.nan)) for d in sel]))
    log.sources["battery"] = f"BAT[{min(inst)}]" if len(set(inst)) > 1 else "BAT"


def _collect(path: Path) -> dict[str, list]:
    """{type: [(t_us, fields), ...]} for the message types the importer reads, one pass."""
    try:
        from pymavlink import DFReader
        log = DFReader.DFReader_binary(str(path), zero_time_base=False)
    except Exception as exc:      # pymavlink raises many kinds on a file it cannot parse
        raise LogImportError(f"{path}: not a readable DataFlash log ({type(exc).__name__}: {exc})") from None
    rows: dict[str, list] = {k: [] for k in WANTED}
    while True:
        try:
            m = log.recv_match(type=WANTED)
        except Exception as exc:
            raise LogImportError(f"{path}: corrupt DataFlash log ({type(exc).__name__}: {exc})") from None
        if m is None:
            break
        d = m.to_dict()
        rows[m.get_type()].append((int(d.get("TimeUS", 0)), d))
    return rows


def _pick(rows, types, inst_key, path, what):
    """The records of the first type present, of its lowest instance / core."""
    for typ in types:
        recs = rows[typ]
        if recs:
            inst = [r[1].get(inst_key, 0) for r in recs]
            lowest = min(inst)
            sel = [r[1] for r, i in zip(recs, inst) if i == lowest]
            label = f"{typ}[{inst_key}={lowest}]" if any(i != lowest for i in inst) else typ
            return sel, label
    raise LogImportError(f"{path}: no {what} messages in this DataFlash log")


def _col(recs, key) -> np.ndarray:
    return np.array([r[key] for r in recs], dtype=np.int64)


def _cols(recs, keys) -> np.ndarray:
    return np.array([[float(r[k]) for k in keys] for r in recs], dtype=float)


def _params(parm) -> tuple[dict[str, float], list[tuple[int, str, float]]]:
    """(first value of each parameter, later changes (t_us, name, value))."""
    params: dict[str, float] = {}
    last: dict[str, float] = {}
    changes = []
    for t, d in parm:
        name, value = str(d["Name"]), float(d["Value"])
        if name not in params:
            params[name] = last[name] = value
        elif value != last[name]:
            changes.append((t, name, value))
            last[name] = value
    return params, changes


def _events(rows, changes) -> list[tuple[int, str, str, str]]:
    """(t_us, level, source, text) of MSG, EV, ERR, MODE and the parameter changes."""
    ev = [(t, "info", "MSG", str(d["Message"])) for t, d in rows["MSG"]]
    ev += [(t, "info", "EV", EVENTS.get(int(d["Id"]), f"event id {int(d['Id'])}")) for t, d in rows["EV"]]
    ev += [(t, "error" if int(d["ECode"]) else "info", "ERR",
            f"{ERR_SUBSYSTEMS.get(int(d['Subsys']), 'subsystem ' + str(int(d['Subsys'])))} code {int(d['ECode'])}")
           for t, d in rows["ERR"]]
    ev += [(t, "info", "MODE", f"mode {COPTER_MODES.get(int(d['Mode']), str(int(d['Mode'])))} "
            f"(number {int(d['Mode'])}, reason {int(d.get('Rsn', 0))})") for t, d in rows["MODE"]]
    ev += [(t, "warn", "PARM", f"{name} set to {value:g}") for t, name, value in changes]
    return sorted(ev, key=lambda e: e[0])
