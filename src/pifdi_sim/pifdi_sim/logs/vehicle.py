"""The vehicle from the log's parameters: motor layout and order, output normalisation,
and the vehicle params file a replay needs.

Output -> command (``motor_commands.normalized`` = u, thrust f = f_max (a u + (1 - a) u^2)):

* ArduPilot: ``act = (pwm - pwm_min) / (pwm_max - pwm_min)`` with MOT_PWM_MIN/MAX (RC3_MIN/MAX
  when those are 0, as ArduPilot does), then ``u = (act - MOT_SPIN_MIN) / (MOT_SPIN_MAX -
  MOT_SPIN_MIN)`` clipped to [0, 1] (the inverse of AP_MotorsMulticopter's thrust-to-actuator
  map), and a = 1 - MOT_THST_EXPO. Battery-voltage compensation (MOT_BAT_VOLT_MAX > 0) is
  modelled by the thrust's battery scale against MOT_BAT_VOLT_MAX (logs/battery.py).
* PX4: ``actuator_motors`` control is u already (relative thrust; a = 1, the thrust model
  THR_MDL_FAC is applied after it); ``actuator_outputs`` PWM: ``u = (pwm - PWM_MIN) / (PWM_MAX -
  PWM_MIN)`` (PWM_MAIN_MINn/MAXn per channel, else PWM_MIN/MAX, else 1000/2000) and
  a = 1 - THR_MDL_FAC.

Motor order: pifdi's motor i is the autopilot's motor i (the geometry presets use the
autopilot's numbering); ArduPilot motor i is output channel n with SERVOn_FUNCTION = 32 + i
(Motor1..8; 82..85 for Motor9..12), PX4 motor i is output i (PWM_MAIN_FUNCn = 100 + i when set).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .common import FlightLog, LogImportError

# (FRAME_CLASS, FRAME_TYPE) -> geometries.yaml preset
AP_FRAMES = {(1, 0): "quad_plus", (1, 1): "quad_x", (1, 3): "quad_h", (1, 6): "quad_plusrev", (1, 12): "quad_bf_x",
             (1, 13): "quad_dji_x", (1, 14): "quad_cw_x", (1, 18): "quad_bf_x_rev",
             (2, 0): "hexa_plus_ap", (2, 1): "hexa_x", (2, 13): "hexa_dji_x", (2, 14): "hexa_cw_x",
             (3, 0): "octo_plus", (3, 1): "octo_x", (3, 13): "octo_dji_x", (3, 14): "octo_cw_x"}
AP_CLASS_NAMES = {1: "QUAD", 2: "HEXA", 3: "OCTA", 4: "OCTAQUAD", 5: "Y6", 7: "TRI", 10: "DODECAHEXA",
                  12: "DECA", 14: "SCRIPTING"}
AP_TYPE_NAMES = {0: "PLUS", 1: "X", 2: "V", 3: "H", 4: "VTAIL", 5: "ATAIL", 6: "PLUSREV", 10: "Y6B", 11: "Y6F",
                 12: "BF_X", 13: "DJI_X", 14: "CW_X", 18: "BF_X_REV"}
PX4_MAV_TYPES = {2: "quad_x"}          # without CA_ROTOR*: PX4's default quad-X order
# guesses when the user gives no --vehicle file (not in the logs)
DEFAULT_VEHICLE = {
    # ArduPilot SITL's default copter model (SIM_Frame): 3.0 kg, motors 0.35 m from the centre,
    # inertia m/4 (d/2)^2, m/2 (d/2)^2 with d = 0.35 m
    "ardupilot_sitl": {"airframe.mass_kg": 3.0, "airframe.arm_length_m": 0.35,
                       "airframe.inertia_kg_m2": [0.023, 0.023, 0.0459]},
    # anything else (real ArduPilot vehicles, PX4): a 450 mm class quad of about 2 kg
    # (RflyMAD's Droneyee X450 class)
    "generic": {"airframe.mass_kg": 2.0, "airframe.arm_length_m": 0.225,
                "airframe.inertia_kg_m2": [0.02, 0.02, 0.04]},
}


def default_vehicle(log: FlightLog) -> tuple[str, dict]:
    """(which, guesses): ArduPilot SITL's default copter for a SITL log (it has SIM_* parameters),
    else a generic 450 mm class quad."""
    sitl = log.autopilot == "ardupilot" and any(k.startswith("SIM_") for k in log.params)
    which = "ardupilot_sitl" if sitl else "generic"
    return which, dict(DEFAULT_VEHICLE[which])


@dataclass
class CommandMap:
    """How the logged outputs become pifdi's normalised motor commands."""

    geometry: str
    azimuth_deg: list[float] | None     # set when the geometry is written to a file (PX4 CA_ROTOR*)
    spin: list[str] | None
    channels: list[int]                 # output column of pifdi motor i (0-based)
    kind: str                           # "pwm" | "normalized"
    pwm_min: np.ndarray
    pwm_max: np.ndarray
    spin_min: float
    spin_max: float
    linear_fraction: float
    logged: dict[str, float] = field(default_factory=dict)   # params derived from the log, with values
    notes: list[str] = field(default_factory=list)

    @property
    def n_motors(self) -> int:
        return len(self.channels)

    def normalize(self, outputs: np.ndarray) -> np.ndarray:
        """(n, channels) logged outputs -> (n, N) u in [0, 1], pifdi motor order."""
        x = np.nan_to_num(np.asarray(outputs, dtype=float)[:, self.channels])
        act = (x - self.pwm_min) / (self.pwm_max - self.pwm_min) if self.kind == "pwm" else x
        return np.clip((act - self.spin_min) / (self.spin_max - self.spin_min), 0.0, 1.0)

    def thrust_fraction(self, u: np.ndarray) -> np.ndarray:
        """u -> f / f_max = a u + (1 - a) u^2."""
        a = self.linear_fraction
        return a * u + (1.0 - a) * u * u

    def command_from_fraction(self, t: np.ndarray) -> np.ndarray:
        """f / f_max -> u (the inverse of :meth:`thrust_fraction`), t clipped to [0, 1]."""
        t = np.clip(t, 0.0, 1.0)
        a = self.linear_fraction
        if a >= 1.0 - 1e-9:
            return t
        return (-a + np.sqrt(a * a + 4.0 * (1.0 - a) * t)) / (2.0 * (1.0 - a))


def command_map(log: FlightLog) -> CommandMap:
    """The layout and the normalisation of the log's vehicle (LogImportError for a frame not supported)."""
    return ardupilot_map(log) if log.autopilot == "ardupilot" else px4_map(log)


def ardupilot_geometry(params) -> str:
    """FRAME_CLASS / FRAME_TYPE -> a geometries.yaml preset."""
    if "FRAME_CLASS" not in params:
        raise LogImportError("the log has no FRAME_CLASS parameter: the motor layout is unknown")
    c, t = int(params["FRAME_CLASS"]), int(params.get("FRAME_TYPE", 1))
    if (c, t) not in AP_FRAMES:
        known = ", ".join(f"{AP_CLASS_NAMES[a]}/{AP_TYPE_NAMES[b]}" for a, b in AP_FRAMES)
        raise LogImportError(f"frame {AP_CLASS_NAMES.get(c, c)}/{AP_TYPE_NAMES.get(t, t)} (FRAME_CLASS {c}, "
                             f"FRAME_TYPE {t}) is not supported; supported: {known}")
    return AP_FRAMES[(c, t)]


def ardupilot_channels(params, n_motors: int, n_outputs: int) -> list[int]:
    """Output column of motor 1..N from SERVOn_FUNCTION (channel i for motor i when not logged)."""
    funcs = {int(params[f"SERVO{k}_FUNCTION"]): k - 1 for k in range(1, 33) if f"SERVO{k}_FUNCTION" in params}
    if not funcs:
        return list(range(n_motors))
    out = []
    for i in range(1, n_motors + 1):
        f = 32 + i if i <= 8 else 73 + i
        if f not in funcs:
            raise LogImportError(f"motor {i} has no output channel (no SERVOn_FUNCTION = {f} in the log)")
        if funcs[f] >= n_outputs:
            raise LogImportError(f"motor {i} is on channel {funcs[f] + 1}, which RCOU does not log")
        out.append(funcs[f])
    return out


def ardupilot_map(log: FlightLog) -> CommandMap:
    from pifdi_estimators.airframe import get_geometry
    p = log.params
    geom = ardupilot_geometry(p)
    n = get_geometry(geom).n_motors
    notes = []
    lo, hi = p.get("MOT_PWM_MIN", 0.0), p.get("MOT_PWM_MAX", 0.0)
    if lo <= 0 or hi <= lo:
        lo, hi = p.get("RC3_MIN", 1100.0), p.get("RC3_MAX", 1900.0)
        notes.append(f"MOT_PWM_MIN/MAX are 0: PWM range from RC3_MIN/MAX ({lo:g}-{hi:g})")
    expo = float(p.get("MOT_THST_EXPO", 0.65))
    a = _linear_fraction(1.0 - expo, f"1 - MOT_THST_EXPO ({expo:g})", notes)
    logged = {"FRAME_CLASS": p["FRAME_CLASS"], "FRAME_TYPE": p.get("FRAME_TYPE", 1), "pwm_min": lo, "pwm_max": hi,
              "MOT_SPIN_MIN": p.get("MOT_SPIN_MIN", 0.15), "MOT_SPIN_MAX": p.get("MOT_SPIN_MAX", 0.95),
              "MOT_THST_EXPO": expo}
    hover = p.get("MOT_THST_HOVER")
    if hover is not None:
        logged["MOT_THST_HOVER"] = hover
    return CommandMap(geometry=geom, azimuth_deg=None, spin=None,
                      channels=ardupilot_channels(p, n, log.outputs.shape[1]), kind="pwm",
                      pwm_min=np.full(n, lo), pwm_max=np.full(n, hi), spin_min=float(logged["MOT_SPIN_MIN"]),
                      spin_max=float(logged["MOT_SPIN_MAX"]), linear_fraction=a, logged=logged, notes=notes)


def _linear_fraction(a: float, what: str, notes: list[str]) -> float:
    if not 0.0 <= a <= 1.0:
        notes.append(f"thrust_curve.linear_fraction {what} = {a:g} is outside [0, 1]: clipped")
    return float(min(1.0, max(0.0, a)))


def px4_rotors(params) -> tuple[list[float], list[str], float] | None:
    """(azimuth_deg, spin, arm length [m]) from CA_ROTOR_COUNT / CA_ROTORn_PX, _PY, _KM, or None."""
    n = int(params.get("CA_ROTOR_COUNT", 0))
    if n <= 0 or f"CA_ROTOR{n - 1}_PX" not in params:
        return None
    px = np.array([params[f"CA_ROTOR{i}_PX"] for i in range(n)], dtype=float)
    py = np.array([params[f"CA_ROTOR{i}_PY"] for i in range(n)], dtype=float)
    km = np.array([params.get(f"CA_ROTOR{i}_KM", 0.05) for i in range(n)], dtype=float)
    az = [round(float(math.degrees(math.atan2(y, x))), 3) for x, y in zip(px, py)]
    spin = ["CCW" if k > 0 else "CW" for k in km]     # PX4: KM > 0 for a CCW rotor
    return az, spin, float(np.mean(np.hypot(px, py)))


def matching_preset(az_deg, spin) -> str | None:
    """The geometries.yaml preset with these azimuths (within 1 deg) and spins, in this order."""
    from pifdi_estimators.airframe import load_geometries
    sigma = np.array([1.0 if s == "CCW" else -1.0 for s in spin])
    for name, g in load_geometries().items():
        if g.n_motors != len(az_deg):
            continue
        d = np.rad2deg(np.angle(np.exp(1j * (g.azimuth_rad - np.deg2rad(az_deg)))))
        if np.all(np.abs(d) < 1.0) and np.array_equal(g.sigma, sigma):
            return name
    return None


def px4_map(log: FlightLog) -> CommandMap:
    p = log.params
    notes, logged = [], {}
    rotors = px4_rotors(p)
    az = spin = None
    if rotors is not None:
        az, spin, arm = rotors
        logged.update(CA_ROTOR_COUNT=len(az), arm_length_m=round(arm, 4))
        notes.append(f"geometry from CA_ROTOR0..{len(az) - 1}: azimuths {az} deg, spins {spin}")
        geom = matching_preset(az, spin) or "px4_ca_rotors"
        if geom != "px4_ca_rotors":
            az = spin = None
    else:
        mav = int(p.get("MAV_TYPE", 2))
        if mav not in PX4_MAV_TYPES:
            raise LogImportError(f"PX4 vehicle MAV_TYPE {mav} without CA_ROTOR* parameters is not supported "
                                 "(only a quadrotor, MAV_TYPE 2, has a default layout)")
        geom = PX4_MAV_TYPES[mav]
        notes.append(f"no CA_ROTOR* parameters (PX4 < 1.13): PX4's default quad-X order ({geom}), "
                     f"MAV_TYPE {mav}, SYS_AUTOSTART {int(p.get('SYS_AUTOSTART', 0))}")
    n = len(az) if az is not None else _n_motors(geom)
    channels = px4_channels(p, n, log.outputs.shape[1])
    fac = float(p.get("THR_MDL_FAC", 0.0))
    logged["THR_MDL_FAC"] = fac
    if log.output_kind == "normalized":
        lo, hi, a = np.zeros(n), np.ones(n), 1.0
        notes.append("actuator_motors is relative thrust (THR_MDL_FAC is applied after it): linear_fraction 1")
    else:
        lo, hi = px4_pwm_range(p, channels, notes)
        a = _linear_fraction(1.0 - fac, f"1 - THR_MDL_FAC ({fac:g})", notes)
        logged.update(pwm_min=float(lo[0]), pwm_max=float(hi[0]))
    hover = p.get("MPC_THR_HOVER")
    if hover is not None:
        logged["MPC_THR_HOVER"] = hover
    return CommandMap(geometry=geom, azimuth_deg=az, spin=spin, channels=channels, kind=log.output_kind,
                      pwm_min=lo, pwm_max=hi, spin_min=0.0, spin_max=1.0, linear_fraction=a, logged=logged,
                      notes=notes)


def _n_motors(geom: str) -> int:
    from pifdi_estimators.airframe import get_geometry
    return get_geometry(geom).n_motors


def px4_channels(params, n_motors: int, n_outputs: int) -> list[int]:
    """Output column of motor 1..N: PWM_MAIN_FUNCn = 100 + i when set, else output i."""
    funcs = {int(params[f"PWM_MAIN_FUNC{k}"]): k - 1 for k in range(1, 17) if f"PWM_MAIN_FUNC{k}" in params}
    out = [funcs.get(100 + i, i - 1) for i in range(1, n_motors + 1)]
    if max(out) >= n_outputs:
        raise LogImportError(f"the log has {n_outputs} outputs, fewer than the {n_motors} motors of the frame")
    return out


def px4_pwm_range(params, channels, notes) -> tuple[np.ndarray, np.ndarray]:
    """Per-motor PWM min / max: PWM_MAIN_MINn/MAXn, else PWM_MIN/MAX, else 1000/2000."""
    lo, hi = [], []
    for c in channels:
        lo.append(params.get(f"PWM_MAIN_MIN{c + 1}", params.get("PWM_MIN", 1000.0)))
        hi.append(params.get(f"PWM_MAIN_MAX{c + 1}", params.get("PWM_MAX", 2000.0)))
    if not any(k.startswith(("PWM_MAIN_MIN", "PWM_MIN")) for k in params):
        notes.append("no PWM_MIN / PWM_MAIN_MINn in the log: PX4's default PWM range 1000-2000")
    return np.array(lo, dtype=float), np.array(hi, dtype=float)
