"""PX4 ULog ``.ulg`` logs (pyulog) -> :class:`FlightLog`.

Inputs, by topic (instance 0):

* ``sensor_combined`` gyro_rad[0..2] [rad/s], accelerometer_m_s2[0..2] [m/s^2]: body FRD;
* ``vehicle_attitude`` q[0..3] (w, x, y, z, body FRD -> NED);
* ``vehicle_local_position`` vx, vy, vz, x, y, z (NED);
* outputs: ``actuator_motors`` control[i] (normalised [0, 1], PX4 >= 1.13) when logged,
  else ``actuator_outputs`` output[i] [PWM us];
* battery: ``battery_status`` voltage_v [V] (else voltage_filtered_v), current_a [A]; none
  when not logged;
* events: the logged messages (``[module] text`` with their level), navigation-state,
  arming and failsafe changes of ``vehicle_status``, failure-detector flags, and changes of
  a fault-injection topic when one is logged (RflySim's ``rfly_ctrl_lxl``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import FlightLog, LogImportError, sorted_unique

NAV_STATES = {0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER", 5: "AUTO_RTL",
              10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD", 15: "STAB", 17: "AUTO_TAKEOFF",
              18: "AUTO_LAND", 19: "AUTO_FOLLOW_TARGET", 20: "AUTO_PRECLAND", 21: "ORBIT", 22: "AUTO_VTOL_TAKEOFF"}
ARMING_STATES = {0: "INIT", 1: "STANDBY", 2: "ARMED", 3: "STANDBY_ERROR", 4: "SHUTDOWN", 5: "IN_AIR_RESTORE"}
LEVELS = {"EMERGENCY": "error", "ALERT": "error", "CRITICAL": "error", "ERROR": "error", "WARNING": "warn"}
INJECTION_TOPICS = ("rfly_ctrl_lxl",)


def is_ulog(path: Path) -> bool:
    """A ULog starts with 'ULog' 0x01 0x12 0x35."""
    with open(path, "rb") as f:
        return f.read(7) == b"ULog\x01\x125"


def read_ulog(path) -> FlightLog:
    """Read the estimators' inputs, the events and the parameters of a ULog."""
    path = Path(path)
    try:
        from pyulog import ULog
        ulog = ULog(str(path))
    except Exception as exc:      # pyulog raises many kinds on a file it cannot parse
        raise LogImportError(f"{path}: not a readable ULog ({type(exc).__name__}: {exc})") from None
    sc = _topic(ulog, path, "sensor_combined", "IMU")
    att = _topic(ulog, path, "vehicle_attitude", "attitude")
    lp = _topic(ulog, path, "vehicle_local_position", "velocity")
    t, gyro, acc = sorted_unique(sc["timestamp"], _vec(sc, "gyro_rad"), _vec(sc, "accelerometer_m_s2"))
    ta, q = sorted_unique(att["timestamp"], _vec(att, "q", 4))
    tv, v, p = sorted_unique(lp["timestamp"], _stack(lp, ("vx", "vy", "vz")), _stack(lp, ("x", "y", "z")))
    to, out, kind, out_src = _outputs(ulog, path)
    params = {k: float(v) for k, v in ulog.initial_parameters.items()}
    changes = [(int(tc), str(n), float(val)) for tc, n, val in ulog.changed_parameters if int(tc) > 0]
    info = ulog.msg_info_dict
    sw = str(info.get("ver_sw", ""))[:8]
    version = f"PX4 {_release(info.get('ver_sw_release'))} ({info.get('ver_hw', '')}, {sw})"
    log = FlightLog(autopilot="px4", path=path, version=version, params=params, param_changes=changes,
                    imu_t_us=t, gyro=gyro, accel=acc, att_t_us=ta, att_q=q, vel_t_us=tv, vel_ned=v, pos_ned=p,
                    out_t_us=to, outputs=out, output_kind=kind, events=_events(ulog, changes),
                    sources={"imu": "sensor_combined", "attitude": "vehicle_attitude",
                             "velocity": "vehicle_local_position", "outputs": out_src})
    _battery(ulog, log)
    log.injections = _injections(ulog)
    return log


def _injections(ulog) -> list[dict]:
    """The changes of a fault-injection topic to a non-zero ``mode``: RflySim's ``rfly_ctrl_lxl``
    (mode 1: ``controls[i]`` is motor i+1's efficiency, 1 = healthy; the motors below 1 are
    the injected ones). The topic is logged at a low rate, after the effect: the injection
    lies between the previous sample (``earliest_us``) and the one that shows it."""
    out = []
    for name in INJECTION_TOPICS:
        d = _dataset(ulog, name)
        if d is None or "mode" not in d:
            continue
        t, mode = d["timestamp"], d["mode"]
        for k in range(1, len(t)):
            if mode[k] != mode[k - 1] and int(mode[k]) != 0:
                ctrl = [float(d[f"controls[{i}]"][k]) for i in range(8) if f"controls[{i}]" in d]
                motors = [i + 1 for i, c in enumerate(ctrl) if c < 1.0] if int(mode[k]) == 1 else []
                out.append({"t_us": int(t[k]), "earliest_us": int(t[k - 1]), "motors": motors, "source": name,
                            "text": f"{name} mode {int(mode[k])}"})
    return out


def _battery(ulog, log: FlightLog) -> None:
    """``battery_status`` (instance 0) voltage_v (else voltage_filtered_v), current_a into ``log.bat_*``."""
    d = _dataset(ulog, "battery_status")
    key = next((k for k in ("voltage_v", "voltage_filtered_v") if d is not None and k in d), None)
    if key is None or len(d["timestamp"]) == 0:
        return
    cur = np.asarray(d["current_a"], dtype=float) if "current_a" in d else np.full(len(d["timestamp"]), np.nan)
    log.bat_t_us, log.bat_voltage_v, log.bat_current_a = sorted_unique(
        d["timestamp"], np.asarray(d[key], dtype=float), cur)
    log.sources["battery"] = f"battery_status {key}"


def _release(v) -> str:
    """ver_sw_release 0xAABBCCTT -> 'vA.B.C' (TT: 0 dev, 255 release, else a pre-release)."""
    if not isinstance(v, int) or v <= 0:
        return "version unknown"
    kind = {0: " dev", 255: ""}.get(v & 0xFF, " pre-release")
    return f"v{v >> 24}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}{kind}"


def _dataset(ulog, name):
    return next((d.data for d in ulog.data_list if d.name == name and d.multi_id == 0), None)


def _topic(ulog, path, name, what):
    d = _dataset(ulog, name)
    if d is None or len(d["timestamp"]) < 2:
        raise LogImportError(f"{path}: no {name} ({what}) in this ULog")
    return d


def _vec(d, field, n=3) -> np.ndarray:
    return np.stack([np.asarray(d[f"{field}[{k}]"], dtype=float) for k in range(n)], axis=1)


def _stack(d, fields) -> np.ndarray:
    return np.stack([np.asarray(d[f], dtype=float) for f in fields], axis=1)


def _outputs(ulog, path):
    """(t_us, outputs, kind, source): actuator_motors (normalised) if logged, else actuator_outputs (PWM)."""
    d = _dataset(ulog, "actuator_motors")
    if d is not None and len(d["timestamp"]) > 1:
        n = sum(1 for k in d if k.startswith("control["))
        t, out = sorted_unique(d["timestamp"], np.nan_to_num(_vec(d, "control", n)))
        return t, out, "normalized", "actuator_motors"
    d = _dataset(ulog, "actuator_outputs")
    if d is None or len(d["timestamp"]) < 2:
        raise LogImportError(f"{path}: no actuator_motors or actuator_outputs (motor outputs) in this ULog")
    n = int(np.max(d["noutputs"])) if "noutputs" in d else sum(1 for k in d if k.startswith("output["))
    t, out = sorted_unique(d["timestamp"], _vec(d, "output", max(n, 1)))
    return t, out, "pwm", "actuator_outputs"


def _events(ulog, changes) -> list[tuple[int, str, str, str]]:
    """(t_us, level, source, text) of the logged messages, state changes and parameter changes."""
    ev = [(int(m.timestamp), LEVELS.get(m.log_level_str(), "info"), "log", str(m.message))
          for m in ulog.logged_messages]
    st = _dataset(ulog, "vehicle_status")
    if st is not None:
        ev += _changes(st, "nav_state", "mode", NAV_STATES)
        ev += _changes(st, "arming_state", "arming", ARMING_STATES)
        for key in ("failsafe", "failure_detector_status"):
            if key in st:
                ev += _changes(st, key, key, {}, level="warn")
    for name in INJECTION_TOPICS:
        d = _dataset(ulog, name)
        if d is not None:
            ev += _injection_changes(d, name)
    ev += [(t, "warn", "param", f"{n} set to {v:g}") for t, n, v in changes]
    return sorted(ev, key=lambda e: e[0])


def _changes(d, key, label, names, level="info"):
    """An event at each change of ``d[key]`` (and its first value)."""
    out, last = [], None
    for t, v in zip(d["timestamp"], d[key]):
        v = int(v)
        if v != last:
            out.append((int(t), level if last is not None else "info", "vehicle_status",
                        f"{label} {names.get(v, str(v))}" + (f" ({v})" if names else "")))
            last = v
    return out


def _injection_changes(d, name):
    """An event at each change of a fault-injection topic's fields (arrays as name=[...])."""
    keys = [k for k in d if k != "timestamp"]
    out, last = [], None
    for i, t in enumerate(d["timestamp"]):
        row = tuple(float(d[k][i]) for k in keys)
        if row != last:
            out.append((int(t), "warn" if last is not None else "info", name,
                        "fault injection: " + _fields_text(keys, row)))
            last = row
    return out


def _fields_text(keys, values) -> str:
    """'a=1, b=[0, 1, 1]' from flattened ULog fields ('b[0]', 'b[1]', ...)."""
    groups: dict[str, list[str]] = {}
    for k, v in zip(keys, values):
        groups.setdefault(k.split("[")[0], []).append(f"{v:.10g}")
    return ", ".join(f"{k}={v[0]}" if len(v) == 1 else f"{k}=[{', '.join(v)}]" for k, v in groups.items())
