"""The parameter schema: every parameter of pifdi declared once.

Each :class:`Param` carries its name (dotted, as in a ROS 2 params file), type, default,
unit, range or choices, description and whether it is experimental. It is the only place
defaults live: the nodes declare their ROS 2 parameters from it (with
``FloatingPointRange`` / ``IntegerRange`` descriptors, see :mod:`pifdi_estimators.ros`),
the in-process commands validate against it, and ``config/*.yaml`` and
``docs/parameters.md`` are generated from it (``pifdi-params``).

This module declares the estimators' parameters (the airframe model, the wind EKF, the
DOB, the isolator and the estimator nodes' edge options). The simulator's parameters
(``truth.*``, ``sim.*``, ``sensors.*``, ``controller.*`` and its nodes') are declared by
``pifdi_sim.schema`` in the same way; the estimators know only the names of those
sections (:data:`FOREIGN_SECTIONS`), so that a params file meant for the whole graph can be
given to an estimator node, while a misspelled name is refused by the package that owns it.

Unknown names are errors: :meth:`Schema.check_names` raises :class:`ParameterError`
naming the parameter and the closest known name.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .params import ParameterError

TYPES = ("double", "int", "bool", "string", "double_array", "string_array")

#: sections of parameters owned by pifdi_sim (the truth plant, the simulator and its nodes)
FOREIGN_SECTIONS = ("truth", "sim", "sensors", "controller")


@dataclass(frozen=True)
class Param:
    """One parameter.

    ``min``/``max`` bound a number (or every element of an array), inclusive unless
    ``min_open``/``max_open``; ``length`` is the exact length of an array (None: any
    length >= 1); ``choices`` the allowed strings. ``file`` is the generated params file
    that lists it (``airframe``, ``fdi``, ``sim``) or ``node`` for a node-specific
    parameter that no shared file carries. ``live``: settable on a running node
    (``ros2 param set``), in force from the next sample; every other parameter is
    read-only once the node runs, for the reason :func:`read_only_reason` gives.
    """

    name: str
    type: str
    default: Any
    unit: str
    description: str
    min: float | None = None
    max: float | None = None
    min_open: bool = False
    max_open: bool = False
    choices: tuple[str, ...] | None = None
    length: int | None = None
    experimental: bool = False
    file: str = "fdi"
    live: bool = False

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f"{self.name}: unknown type {self.type!r}")
        self.check(self.default)     # a default must pass its own checks

    @property
    def section(self) -> str:
        return self.name.split(".", 1)[0] if "." in self.name else ""

    def range_text(self) -> str:
        """The allowed values, for docs and --help (e.g. ``(0, 1]``, ``fixed | airspeed_schedule``)."""
        if self.choices:
            return " | ".join(self.choices)
        if self.min is None and self.max is None:
            return ""
        lo = "-inf" if self.min is None else _num(self.min)
        hi = "inf" if self.max is None else _num(self.max)
        return (f"{'(' if self.min_open or self.min is None else '['}{lo}, "
                f"{hi}{')' if self.max_open or self.max is None else ']'}")

    def _check_number(self, raw, what: str) -> None:
        v = float(raw)
        if not math.isfinite(v):
            raise ParameterError(self.name, f"{what}must be finite, got {v}")
        if self.min is not None and (v <= self.min if self.min_open else v < self.min):
            raise ParameterError(self.name,
                                 f"{what}must be {'>' if self.min_open else '>='} {_num(self.min)}, got {raw}")
        if self.max is not None and (v >= self.max if self.max_open else v > self.max):
            raise ParameterError(self.name,
                                 f"{what}must be {'<' if self.max_open else '<='} {_num(self.max)}, got {raw}")

    def check(self, value: Any) -> Any:
        """Validate one value; returns it (ints are accepted for doubles). Raises ParameterError."""
        t = self.type
        if t == "bool":
            if not isinstance(value, bool):
                raise ParameterError(self.name, f"expected true/false, got {value!r}")
        elif t in ("double", "int"):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ParameterError(self.name, f"expected {'an integer' if t == 'int' else 'a number'}, got {value!r}")
            if t == "int" and not isinstance(value, (int, np.integer)):
                raise ParameterError(self.name, f"expected an integer, got {value!r}")
            self._check_number(value, "")
        elif t == "string":
            if not isinstance(value, str):
                raise ParameterError(self.name, f"expected a string, got {value!r}")
            if self.choices and value not in self.choices:
                hint = _suggest(value, self.choices)
                raise ParameterError(self.name, f"must be one of {', '.join(self.choices)}, got {value!r}{hint}")
        elif t == "string_array":
            if (isinstance(value, str) or not isinstance(value, (list, tuple))
                    or not all(isinstance(x, str) for x in value)):
                raise ParameterError(self.name, f"expected a list of strings, got {value!r}")
        else:   # double_array
            if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
                raise ParameterError(self.name, f"expected a list of numbers, got {value!r}")
            if any(isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) for x in value):
                raise ParameterError(self.name, f"expected a list of numbers, got {value!r}")
            n = len(value)
            if self.length is not None and n != self.length:
                raise ParameterError(self.name, f"expected {self.length} numbers, got {n}")
            if n < 1:
                raise ParameterError(self.name, "expected at least one number")
            for i, x in enumerate(value):
                self._check_number(x, f"element {i} ")
        return value


def _num(x: float) -> str:
    return f"{x:g}"


def _suggest(name: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


class Schema:
    """An ordered set of :class:`Param`, looked up by name."""

    def __init__(self, params: Iterable[Param], foreign_sections: Sequence[str] = ()):
        self.params: dict[str, Param] = {}
        for p in params:
            if p.name in self.params:
                raise ValueError(f"parameter {p.name!r} declared twice")
            self.params[p.name] = p
        self.foreign_sections = tuple(foreign_sections)

    def __add__(self, other: "Schema") -> "Schema":
        own = {p.section for p in [*self.params.values(), *other.params.values()]}
        foreign = [s for s in (*self.foreign_sections, *other.foreign_sections) if s not in own]
        return Schema([*self.params.values(), *other.params.values()], foreign)

    def __contains__(self, name: str) -> bool:
        return name in self.params

    def __getitem__(self, name: str) -> Param:
        return self.params[name]

    def __iter__(self):
        return iter(self.params.values())

    def defaults(self) -> dict[str, Any]:
        """Every parameter's default, as a flat dict (arrays as lists)."""
        return {n: (list(p.default) if isinstance(p.default, tuple) else p.default) for n, p in self.params.items()}

    def is_foreign(self, name: str) -> bool:
        return "." in name and name.split(".", 1)[0] in self.foreign_sections

    def unknown_error(self, name: str, where: str = "") -> ParameterError:
        hint = _suggest(name, self.params)
        src = f" in {where}" if where else ""
        return ParameterError(name, f"unknown parameter{src}{hint}")

    def check_names(self, names: Iterable[str], where: str = "") -> None:
        """Refuse a name that is neither declared here nor in a foreign section."""
        for n in names:
            if n not in self.params and not self.is_foreign(n):
                raise self.unknown_error(n, where)

    def validate(self, values: Mapping[str, Any], where: str = "") -> dict[str, Any]:
        """Check names and values; returns the defaults updated with ``values``."""
        self.check_names(values, where)
        out = self.defaults()
        for n, v in values.items():
            if n in self.params:
                self.params[n].check(v)
            out[n] = v
        return out


# ----------------------------------------------------------------------------- helpers
def _f(name, default, unit, description, **kw) -> Param:
    return Param(name, "double", float(default), unit, description, **kw)


def _v(name, default, unit, description, **kw) -> Param:
    return Param(name, "double_array", tuple(float(x) for x in default), unit, description, **kw)


def _s(name, default, description, choices=None, **kw) -> Param:
    return Param(name, "string", default, "", description, choices=tuple(choices) if choices else None, **kw)


def _b(name, default, description, **kw) -> Param:
    return Param(name, "bool", bool(default), "", description, **kw)


def _i(name, default, unit, description, **kw) -> Param:
    return Param(name, "int", int(default), unit, description, **kw)


INPUT_TOPICS = ("imu", "odom", "cmd_wrench", "motor_commands", "disturbance", "wind_moment", "air_data", "battery")

AIRFRAME = [
    _s("airframe.geometry", "hexa_x", "motor layout: a preset of config/geometries.yaml (hexa_x, paper_eq5, "
       "quad_x, octo_x, ...)", file="airframe"),
    _s("airframe.geometry_file", "", "a geometries YAML file of one's own to look airframe.geometry up in "
       "(empty: config/geometries.yaml)", file="airframe"),
    _f("airframe.mass_kg", 2.0, "kg", "vehicle mass m", min=0.0, min_open=True, file="airframe"),
    _f("airframe.arm_length_m", 0.25, "m", "arm length L, centre to rotor", min=0.0, min_open=True, file="airframe"),
    _v("airframe.inertia_kg_m2", (0.02, 0.02, 0.04), "kg m^2", "nominal principal inertia J_n = diag(Jx, Jy, Jz), "
       "body FRD", length=3, min=0.0, min_open=True, file="airframe"),
    _f("airframe.k_thrust_n_s2", 1.0e-5, "N s^2", "rotor thrust coefficient, f = k_thrust w^2",
       min=0.0, min_open=True, file="airframe"),
    _f("airframe.k_drag_n_m_s2", 1.0e-6, "N m s^2", "rotor drag-torque coefficient, q = k_drag w^2; the yaw lever "
       "is k_drag / k_thrust", min=0.0, file="airframe"),
    _f("airframe.c_drag_n_s_m", 0.5, "N s/m", "isotropic linear translational drag, F = c_drag (v_wind - v) (eq. 1)",
       min=0.0, file="airframe"),
    _v("airframe.c_moment_n_s", (0.1, 0.1, 0.05), "N s", "wind-moment coefficients C_moment x, y, z, in N m per "
       "m/s of airspeed (eq. 2)", length=3, file="airframe"),
    _s("airframe.wind_moment_law", "paper_eq2", "wind-moment law assumed by the estimators: paper_eq2 (eq. 2 as "
       "written) or flapping", ("paper_eq2", "flapping"), file="airframe"),
    _f("airframe.rotor_time_constant_s", 0.02, "s", "first-order rotor (thrust) lag time constant",
       min=0.0, min_open=True, file="airframe"),
    _f("airframe.thrust_to_weight", 2.0, "-", "total maximum thrust over weight; per-motor maximum "
       "= thrust_to_weight m g / N", min=1.0, file="airframe"),
    _f("airframe.min_thrust_n", 0.0, "N", "per-motor minimum thrust", min=0.0, file="airframe"),
    _f("airframe.gravity_m_s2", 9.81, "m/s^2", "gravitational acceleration", min=0.0, min_open=True, file="airframe"),
]

EDGE = [
    _f("fdi.rate_hz", 500.0, "Hz", "nominal estimator rate (= the IMU rate); dt itself comes from the stamps",
       min=0.0, min_open=True),
    _s("sync_mode", "exact", "input pairing: exact (every input with the same stamp: the pifdi graph and its bags) "
       "or latest (autopilot topics with their own stamps: odom and commands are taken as their latest value "
       "within sync_max_age_s of each IMU / disturbance sample)", ("exact", "latest")),
    _f("sync_max_age_s", 0.05, "s", "latest pairing: the largest stamp difference accepted between an IMU (or "
       "disturbance) sample and the held odometry / command values", min=0.0, max=10.0, min_open=True, max_open=True),
    _i("sync_queue_size", 50, "-", "stamps buffered while pairing the inputs by exact stamp", min=1),
    _s("input_frame", "frd_ned", "frame of the incoming imu / odom / cmd_wrench: frd_ned (body FRD, world NED: the "
       "paper, PX4) or flu_enu (REP-103 body FLU, world ENU: MAVROS); converted at the edge, outputs stay FRD/NED",
       ("frd_ned", "flu_enu")),
    _s("command_source", "wrench", "where the command comes from: wrench (cmd_wrench, WrenchStamped) or motors "
       "(motor_commands through the allocation matrix)", ("wrench", "motors")),
    _s("motor_command_units", "newton", "motor_commands field used: newton (thrust_n [N]) or normalized "
       "(normalized in [0, 1] through the thrust curve)", ("newton", "normalized")),
    _f("thrust_curve.max_thrust_n", 0.0, "N", "thrust curve: per-motor thrust at u = 1; <= 0 means the airframe's "
       "(thrust_to_weight m g / N)"),
    _f("thrust_curve.linear_fraction", 1.0, "-", "thrust curve f = f_max (a u + (1 - a) u^2): a (PX4: 1 - THR_MDL_FAC)",
       min=0.0, max=1.0),
    _f("thrust_curve.reference_voltage_v", 0.0, "V", "battery voltage at which max_thrust_n holds; > 0: f_max follows "
       "the battery topic (sensor_msgs/BatteryState) as f_max (a v + (1 - a) v^2), v = V / reference (ArduPilot's "
       "lift_max model); 0: no battery input", min=0.0),
    *[_s(f"input_qos.{t}", "reliable", f"QoS of the '{t}' subscription: reliable, or best_effort (sensor-data QoS, "
         "as PX4's uXRCE-DDS bridge and MAVROS publish)", ("reliable", "best_effort")) for t in INPUT_TOPICS],
    _f("stamp_reset_jump_s", 1.0, "s", "a stamp jumping back by more than this resets the estimators (bag loop, sim "
       "restart; once stamp_jump_samples samples follow it); smaller steps back are dropped as out of order",
       min=0.0, min_open=True),
    _f("stamp_gap_reset_s", 0.5, "s", "a stamp jumping forward by more than this (an input silent, a node paused, a "
       "bag with a cut) re-arms the estimators as a jump back does; the core would take it as one time step (a "
       "1.5 s cut of the Case 1 bag declared a thrust fault on motor 2, a 1 s cut did not)", min=0.0, min_open=True),
    _i("stamp_jump_samples", 5, "-", "a forward gap or a jump back re-arms the estimators only once this many "
       "consecutive samples of the input follow it (a new timeline); fewer, followed by the old timeline, are "
       "dropped as stray stamps and counted", min=1),
    _s("frame_check", "warn", "header frame_id of the inputs (and odom's child_frame_id) against body_frame_ids / "
       "world_frame_ids: warn (counted, WARN in /diagnostics, the sample used), reject (the sample dropped, with "
       "the reason) or off", ("warn", "reject", "off")),
    Param("body_frame_ids", "string_array", ("base_link_frd",), "", "frame_ids accepted as the body frame: imu, "
          "cmd_wrench, motor_commands, disturbance, wind_moment, odom's child_frame_id (the simulator and "
          "pifdi-import write base_link_frd)"),
    Param("world_frame_ids", "string_array", ("map_ned",), "", "frame_ids accepted as the world frame: odom, "
          "air_data (the simulator and pifdi-import write map_ned)"),
    _f("input_limits.angular_rate_rad_s", 100.0, "rad/s", "largest gyro rate accepted, per axis (MEMS gyros "
       "saturate at 35-70 rad/s, 2000-4000 deg/s); beyond it the sample is rejected", min=0.0, min_open=True),
    _f("input_limits.specific_force_m_s2", 1000.0, "m/s^2", "largest specific force accepted, per axis (about "
       "100 g; accelerometers saturate at 16-32 g)", min=0.0, min_open=True),
    _f("input_limits.velocity_m_s", 1000.0, "m/s", "largest odometry velocity and air_data airspeed accepted, per "
       "axis", min=0.0, min_open=True),
    _f("input_limits.quaternion_norm_tolerance", 0.1, "-", "an attitude quaternion (imu orientation) whose norm "
       "differs from 1 by more than this is rejected (an all-zero 'orientation unknown' too)", min=0.0,
       min_open=True),
    _f("input_limits.torque_n_m", 1000.0, "N m", "largest torque accepted, per axis: the command (cmd_wrench, or "
       "motor_commands through the allocation), disturbance, wind_moment", min=0.0, min_open=True),
    _f("input_limits.thrust_n", 1.0e4, "N", "largest total thrust of the command and air_data thrust deficit "
       "accepted (a 1-tonne vehicle hovers at 1e4 N)", min=0.0, min_open=True),
    _f("input_limits.motor_thrust_n", 1.0e4, "N", "largest per-motor thrust accepted (motor_commands, in N after "
       "the thrust curve)", min=0.0, min_open=True),
    _f("rate_tolerance", 0.25, "-", "an input whose stamp rate differs from fdi.rate_hz by more than this fraction "
       "is WARN in /diagnostics", min=0.0, min_open=True),
    _f("stale_timeout_s", 2.0, "s", "an input without messages for this long (wall time) is STALE in /diagnostics "
       "and the status says 'no data'", min=0.0, min_open=True, live=True),
    _f("diagnostic_period_s", 1.0, "s", "period of /diagnostics (wall time)", min=0.0, min_open=True),
    _s("hardware_id", "pifdi_multirotor", "hardware_id of the diagnostic statuses (the vehicle)", file="node"),
]

WIND_EKF = [
    _f("wind_ekf.bandwidth_rad_s", 50.0, "rad/s", "closed-loop bandwidth of the wind EKF, matched to the DOB's "
       "(1 / dob.tau_s); sets the random-walk process noise", min=0.0, min_open=True),
    _f("wind_ekf.accel_noise_m_s2", 0.05, "m/s^2", "measurement noise std of the accelerometer",
       min=0.0, min_open=True),
    _f("wind_ekf.initial_std_m_s", 5.0, "m/s", "initial wind uncertainty (1 sigma)", min=0.0, min_open=True),
    _s("wind_ekf.backend", "filterpy", "filterpy (an ExtendedKalmanFilter per vehicle) or vectorized (the batched "
       "twin, equal to 1e-9; the Monte Carlo uses it for speed)", ("filterpy", "vectorized"), experimental=True),
    _s("wind_ekf.measurement", "body_xy", "body_xy: the IMU's a_x, a_y, thrust-free (default); body_3d: 3-D wind "
       "from a_x, a_y, a_z with the thrust from the command (robust preset); ned_command: NED acceleration with the "
       "thrust from the command (eq. 1 literally; a thrust loss leaks into the wind)",
       ("body_xy", "body_3d", "ned_command")),
    _b("wind_ekf.publish_air_data", False, "publish air_data (pifdi_msgs/AirData: airspeed, thrust deficit), needed "
       "by the isolator's airspeed schedule and sign test"),
    _f("wind_ekf.vertical_bandwidth_rad_s", 5.0, "rad/s", "body_3d: bandwidth of the vertical wind channel, frozen "
       "while a fault is declared", min=0.0, min_open=True),
]

DOB = [
    _f("dob.tau_s", 0.02, "s", "Q-filter time constant of the DOB, Q(s) = 1 / (tau s + 1)", min=0.0, min_open=True),
]

DETECTOR = [
    _f("detector.threshold_n_m", 0.2327, "N m", "residual-norm threshold (threshold_mode fixed); set by "
       "pifdi-calibrate", min=0.0, min_open=True, live=True),
    _i("detector.debounce_samples", 5, "-", "consecutive samples above the threshold before a fault is declared",
       min=1, live=True),
    _f("detector.arm_time_s", 1.0, "s", "the detector is disarmed this long after the first sample (filter start-up)",
       min=0.0),
    _s("detector.threshold_mode", "fixed", "fixed (threshold_n_m) or airspeed_schedule (the table "
       "schedule_airspeed_m_s -> schedule_threshold_n_m; see config/presets/robust.yaml)",
       ("fixed", "airspeed_schedule")),
    _v("detector.axis_weights", (1.0, 1.0, 1.0), "-", "weights of the roll, pitch, yaw residual in the detector's "
       "norm (paper: 1, 1, 1); at least one > 0", length=3, min=0.0, live=True),
    _v("detector.schedule_airspeed_m_s", (0.0,), "m/s", "airspeed_schedule: estimated horizontal airspeed "
       "breakpoints, strictly increasing"),
    _v("detector.schedule_threshold_n_m", (0.2327,), "N m", "airspeed_schedule: threshold at each breakpoint, linear "
       "in between (one per schedule_airspeed_m_s entry)", min=0.0, min_open=True),
    _b("detector.inhibit_on_saturation", False, "no new declaration while a motor command has been at its limit since "
       "before the residual rose (the vehicle at the edge of its authority)"),
    _f("detector.saturation_hold_s", 0.0, "s", "inhibit_on_saturation: a saturation lasts this long after a motor "
       "last touched its limit (bridges chattering)", min=0.0),
    _b("detector.saturation_exempt_complete", False, "inhibit_on_saturation: a residual with one motor's "
       "complete-failure signature (aligned with -m_i, 0.9-1.2 of its thrust, at least "
       "isolation.complete_failure_min_loss_n) is declared even while saturated"),
    _s("detector.sequential", "none", "none, or cusum: a one-sided CUSUM on statistic / threshold beside the "
       "threshold test, whichever fires first (docs/results.md: faster on small losses, one false alarm in 300)",
       ("none", "cusum"), experimental=True),
    _f("detector.cusum_drift", 0.6, "-", "cusum: drift nu, the fraction of the threshold the statistic must exceed "
       "to accumulate", min=0.0, min_open=True, experimental=True),
    _f("detector.cusum_limit_s", 0.2, "s", "cusum: decision limit h on g = sum max(0, stat / threshold - nu) dt; set "
       "by pifdi-calibrate --write-preset", min=0.0, min_open=True, experimental=True),
]

ISOLATION = [
    _f("isolation.smoothing_s", 0.01, "s", "low-pass time constant of the residual used for the scores before a "
       "detection", min=0.0),
    _f("isolation.severity_window_s", 1.0, "s", "after a detection, the severity uses the mean residual over this "
       "window", min=0.0),
    _f("isolation.severity_delay_s", 0.06, "s", "... starting this long after the detection, once the DOB has "
       "settled (about 3 dob.tau_s)", min=0.0),
    _s("isolation.method", "paper", "paper: eq. 6 scores, eq. 7 norm; weighted_projection: scores on the "
       "axis-weighted residual, least-squares severity", ("paper", "weighted_projection")),
    _b("isolation.sign_test", False, "false: the paper's loss-only hypothesis (eq. 6); true: loss or gain, decided "
       "by the thrust deficit (needs air_data)"),
    _f("isolation.complete_failure_fraction", 0.9, "-", "a loss of at least this fraction of the motor's thrust is "
       "reported as a complete failure", min=0.0, max=1.0),
    _f("isolation.complete_failure_min_loss_n", 0.0, "N", "a loss is reported as complete only with at least this "
       "much thrust lost (0 = any)", min=0.0),
    _b("isolation.complete_failure_lead", False, "a second, faster complete-failure test on the lead-compensated "
       "residual r + (dob.tau_s + smoothing_s) dr/dt, from the detection until the severity settles (paper: off)"),
]

CALIBRATION = [
    _b("calibration.online", False, "RLS estimate of C_moment from fault-free flight (frozen while a fault is "
       "suspected)"),
    _b("calibration.learn_trim", False, "with calibration.online: the RLS learns a per-axis trim beside C_moment "
       "(regressor [phi, 1]): the offset of a vehicle that is not its model is not read as a coefficient error"),
    _f("calibration.forgetting", 0.999, "-", "RLS forgetting factor per sample (time constant dt / (1 - lambda): "
       "2 s at 500 Hz)", min=0.9, max=1.0),
    _f("calibration.min_airspeed_m_s", 0.0, "m/s", "the RLS learns only while the estimated horizontal airspeed "
       "is at least this: in a weak wind its regressor is mostly the wind estimate's noise, which biases the "
       "coefficient towards zero (0: always; needs the air data, on with threshold_mode airspeed_schedule or "
       "isolation.sign_test)", min=0.0),
    _f("calibration.warmup_s", 3.0, "s", "with online calibration the detector arms this much later", min=0.0),
    _f("calibration.freeze_fraction", 0.5, "-", "the RLS learns only while the detector statistic is below this "
       "fraction of the threshold", min=0.0, max=1.0),
    _f("calibration.converged_std_fraction", 0.05, "-", "/diagnostics: an excited axis is converged when its "
       "1-sigma is below this fraction of its nominal C_moment", min=0.0, min_open=True),
]

TRIM = [
    _v("trim.moment_n_m", (0.0, 0.0, 0.0), "N m", "the vehicle's trim: the constant residual of fault-free flight "
       "(centre-of-gravity offset, rotor spread), body FRD, subtracted from d_fault (eq. 4); set by pifdi-identify",
       length=3),
]

AIRBORNE = [
    _f("airborne.min_thrust_fraction", 0.0, "-", "detection is enabled only while the commanded total thrust is at "
       "least this fraction of the weight m g (0: always, as in the simulator; pifdi-import sets it for logs)",
       min=0.0, max=2.0),
    _f("airborne.settle_s", 2.0, "s", "... and has been for this long (take-off transients, ground contact)",
       min=0.0),
]

BASELINE = [
    _v("baseline.reference_window_s", (1.0, 3.0), "s", "standard-DOB baseline (Table 2): window, from the start, of "
       "its trim reference [start, end]", length=2, min=0.0),
]

ONLINE_TRIM = [
    _f("online_trim.time_constant_s", 0.0, "s", "online trim (isolator/online_trim.py): time constant of the residual "
       "baseline learnt while nothing is suspected and taken off d_fault (0: off, the paper)", min=0.0),
    _f("online_trim.freeze_fraction", 0.5, "-", "online trim: the baseline learns only while the detector statistic "
       "is below this fraction of the threshold (and nothing is detected)", min=0.0, max=1.0),
    _f("online_trim.max_freeze_s", 1.0e9, "s", "online trim: a freeze (statistic above freeze_fraction x "
       "threshold) longer than this without a detection ends and the baseline learns again", min=0.0),
    _f("online_trim.warmup_s", 0.0, "s", "online trim: the detector arms this much later (the baseline converges)",
       min=0.0),
]

NOISE_THRESHOLD = [
    _f("noise_threshold.sigmas", 0.0, "-", "noise-scaled threshold (isolator/noise_threshold.py): the threshold is "
       "raised to this many times the detector statistic's online rms (0: off, the paper)", min=0.0),
    _f("noise_threshold.time_constant_s", 2.0, "s", "noise-scaled threshold: time constant of the statistic's mean "
       "square", min=0.0, min_open=True),
    _f("noise_threshold.freeze_fraction", 0.5, "-", "noise-scaled threshold: the rms learns only while the statistic "
       "is below this fraction of the threshold in force (and nothing is detected)", min=0.0, max=1.0),
]

NORMALISED_THRESHOLD = [
    _f("normalised_threshold.sigmas", 0.0, "-", "normalised threshold (isolator/noise_threshold.py): the threshold "
       "is raised to the detector statistic's online mean plus this many of its online standard deviations "
       "(0: off, the paper)", min=0.0),
    _f("normalised_threshold.time_constant_s", 2.0, "s", "normalised threshold: time constant of the statistic's "
       "mean and mean square", min=0.0, min_open=True),
    _f("normalised_threshold.freeze_fraction", 0.5, "-", "normalised threshold: the mean and mean square learn "
       "only while the statistic is below this fraction of the threshold in force (and nothing is detected)",
       min=0.0, max=1.0),
]

WHITENED_TEST = [
    _f("whitened_test.sigmas", 0.0, "-", "whitened test (isolator/whitened.py): declare when the residual, each axis "
       "divided by its online rms (floored at threshold / (sigmas w_a)), has a norm above this many (0: off, the "
       "paper)", min=0.0),
    _f("whitened_test.time_constant_s", 2.0, "s", "whitened test: time constant of the per-axis mean square",
       min=0.0, min_open=True),
    _f("whitened_test.freeze_fraction", 0.5, "-", "whitened test: the per-axis mean square learns only while the "
       "statistic is below this fraction of the threshold (and nothing is detected)", min=0.0, max=1.0),
    _f("whitened_test.wind_moment_uncertainty", 0.0, "-", "whitened test: each axis' noise includes the wind "
       "moment's uncertainty: the posterior sd of the coefficient from a prior of this relative 1-sigma error of the "
       "nominal C_moment and what the online RLS has learnt (0: off; needs calibration.online)", min=0.0),
    _f("whitened_test.rotor_lag_uncertainty_s", 0.0, "s", "whitened test: each axis' noise includes this much "
       "uncertainty of the rotor time constant times the modelled moment's rate (0: off)", min=0.0),
    _b("whitened_test.full_covariance", False, "whitened test: whiten by the residual's online 3x3 mean square "
       "(correlated axes) instead of each axis's own, with the same floor"),
    _b("whitened_test.learn_on_noise_only", False, "whitened test with model terms: its per-axis mean square and the "
       "regressor mean it widens by learn only while the residual over its noise alone (the "
       "model-uncertainty terms left out) is below their freeze level, so a fault the widening hides in a gust is "
       "not learnt as noise (the online trim still learns on the detector's statistic; needs "
       "wind_moment_uncertainty, rotor_lag_uncertainty_s or lag_calibration.widen)"),
]

DIRECTION_TEST = [
    _f("direction_test.drift", 0.0, "-", "direction test (isolator/direction_test.py): a CUSUM per motor of the "
       "whitened residual along that motor's loss signature, less this drift in noise standard deviations "
       "(0: off; needs whitened_test.sigmas > 0)", min=0.0),
    _f("direction_test.limit_s", 0.2, "s", "direction test: declare when a motor's CUSUM exceeds this many "
       "standard-deviation seconds; at least 5 IMU samples (5 / fdi.rate_hz)", min=0.0, min_open=True),
    _f("direction_test.freeze_fraction", 0.1, "-", "direction test: the learners (online trim, RLS, the "
       "whitened rms) freeze while a motor's CUSUM is above this fraction of the limit", min=0.0, max=1.0),
    _f("direction_test.steady_drift", 0.0, "-", "direction test: a second CUSUM on the same whitened residual "
       "with this lower drift, only in steady air (below); 0: off; needs whitened_test.wind_moment_uncertainty "
       "> 0", min=0.0),
    _f("direction_test.steady_limit_s", 0.1, "s", "steady-air CUSUM: declare when a motor's CUSUM exceeds this "
       "many standard-deviation seconds; at least 5 IMU samples", min=0.0, min_open=True),
    _f("direction_test.steady_noise_share", 0.95, "-", "steady-air CUSUM: runs while the noise is at least this "
       "share of the whitened test's variance on every axis (the rest: the wind-moment law's uncertainty in a "
       "gust)", min=0.0, max=1.0),
    _f("direction_test.steady_freeze_fraction", 0.5, "-", "steady-air CUSUM: the learners freeze while a motor's "
       "steady-air CUSUM is above this fraction of its limit (1: only once it fires; below, the online trim "
       "stops taking in a slow drift, which the low drift then adds up)", min=0.0, max=1.0),
    _f("direction_test.step_limit", 0.0, "-", "step test (isolator/step_test.py): declare when the fast mean "
       "of a motor's whitened residual along its signature exceeds its slow mean by this many noise standard "
       "deviations (an abrupt change; 0: off; needs direction_test.drift > 0)", min=0.0),
    _f("direction_test.step_fast_s", 0.05, "s", "step test: time constant of the fast mean; at least 5 IMU "
       "samples", min=0.0, min_open=True),
    _f("direction_test.step_slow_s", 1.0, "s", "step test: time constant of the slow mean (longer than "
       "step_fast_s)", min=0.0, min_open=True),
    _f("direction_test.step_freeze_fraction", 1.0, "-", "step test: the learners freeze while the change is "
       "above this fraction of step_limit (1: only once it fires)", min=0.0, max=1.0),
]

LAG_CALIBRATION = [
    _b("lag_calibration.online", False, "online rotor-lag calibration (isolator/lag_calibration.py): learn each "
       "motor's lag error (rotor slower or faster than airframe.rotor_tau_s, command latency) from fault-free "
       "flight and take its moment off the residual (off: the paper)"),
    _f("lag_calibration.prior_sd_s", 0.01, "s", "lag calibration: prior 1-sigma of each motor's lag error",
       min=0.0, min_open=True),
    _f("lag_calibration.noise_n_m", 0.2, "N m", "lag calibration: what the regression takes the rest of the "
       "residual to be, per sample and axis (several times its rms: the samples are correlated)", min=0.0,
       min_open=True),
    _f("lag_calibration.freeze_fraction", 0.5, "-", "lag calibration: learns only while the statistic is below "
       "this fraction of the threshold (and nothing is suspected)", min=0.0, max=1.0),
    _b("lag_calibration.widen", False, "lag calibration: the whitened test adds the lag moment's posterior "
       "1-sigma to each axis' noise (needs whitened_test.sigmas > 0, full_covariance false)"),
]

STATISTIC_FILTER = [
    _f("statistic_filter.time_constant_s", 0.0, "s", "the detector's own low-pass of the residual vector before "
       "its norm (isolator/residual.py make_statistic_filter; 0: off, the paper's raw residual)", min=0.0),
]

#: the estimators' parameters
ESTIMATOR_SCHEMA = Schema([*AIRFRAME, *EDGE, *WIND_EKF, *DOB, *DETECTOR, *ISOLATION, *CALIBRATION, *TRIM, *AIRBORNE,
                           *BASELINE, *ONLINE_TRIM, *NOISE_THRESHOLD, *NORMALISED_THRESHOLD,
                           *WHITENED_TEST, *DIRECTION_TEST, *LAG_CALIBRATION, *STATISTIC_FILTER],
                          foreign_sections=FOREIGN_SECTIONS)

#: why a parameter stays read-only on a running node, by section ("": the edge options);
#: the refusal of ``ros2 param set`` gives it (:func:`read_only_reason`)
READ_ONLY_REASONS = {
    "airframe": "the mixer and the airframe model are built at start-up",
    "fdi": "the estimators' discretisation and the rate checks are fixed at start-up",
    "wind_ekf": "the wind EKF is built at start-up",
    "dob": "the observer's Q-filter is built at start-up",
    "detector": "the detector's mode, schedule and guards are built at start-up",
    "isolation": "the isolation and severity stages are built at start-up",
    "calibration": "the online C_moment RLS is built at start-up",
    "trim": "the trim is built into the isolator stage at start-up",
    "airborne": "the airborne gate is built at start-up",
    "baseline": "the baseline's reference window is an offline setting",
    "online_trim": "the online trim is built at start-up",
    "noise_threshold": "the noise-scaled threshold is built at start-up",
    "normalised_threshold": "the normalised threshold is built at start-up",
    "whitened_test": "the whitened test is built at start-up",
    "direction_test": "the direction test is built at start-up",
    "lag_calibration": "the rotor-lag calibration is built at start-up",
    "statistic_filter": "the detector's low-pass is built at start-up",
    "input_qos": "the subscriptions are created with their QoS at start-up",
    "thrust_curve": "the thrust curve of the motor commands is built at start-up",
    "input_limits": "the input plausibility limits are built at start-up",
    "": "the input front end (pairing, stamps, frames) is built at start-up",
}


def read_only_reason(name: str) -> str:
    """Why ``name`` cannot be set on a running node (``"<name> is read-only: <why>"``)."""
    p = ESTIMATOR_SCHEMA[name] if name in ESTIMATOR_SCHEMA else None
    section = p.section if p is not None else name.split(".", 1)[0] if "." in name else ""
    why = READ_ONLY_REASONS.get(section, "it is read at start-up")
    return f"{name} is read-only: {why}; live-settable: {', '.join(LIVE_PARAMETERS)}"


#: the parameters settable on a running node (``ros2 param set``), from their ``live`` flag
LIVE_PARAMETERS = tuple(p.name for p in ESTIMATOR_SCHEMA if p.live)

#: the sections each estimator node (and pifdi-fdi, which runs the three) declares besides its
#: edge options: all of them, since each node builds the whole FdiConfig, whose checks and
#: stages read across sections (ros/parameters.py MODEL_SECTIONS)
_MODEL_SECTIONS = ("airframe", "fdi", "wind_ekf", "dob", "detector", "isolation", "calibration", "trim",
                   "airborne", "baseline", "online_trim", "noise_threshold", "normalised_threshold",
                   "whitened_test", "direction_test", "lag_calibration", "statistic_filter")
NODE_SECTIONS = {node: _MODEL_SECTIONS for node in ("wind_ekf", "dob", "fault_isolator", "fdi")}


def section_values(values: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """``{short_name: value}`` of the parameters ``prefix.*`` (the prefix removed)."""
    pre = prefix + "."
    return {k[len(pre):]: v for k, v in values.items() if k.startswith(pre)}


@dataclass(frozen=True)
class Section:
    """One config section, read-only: ``cfg.detector.threshold_n_m``. Arrays are tuples."""

    _name: str
    _values: dict = field(default_factory=dict)

    def __getattr__(self, key):
        try:
            return self._values[key]
        except KeyError:
            raise AttributeError(f"{self._name} has no parameter {key!r}") from None

    def as_dict(self) -> dict[str, Any]:
        return dict(self._values)


def make_section(schema: Schema, values: Mapping[str, Any], prefix: str) -> Section:
    """A :class:`Section` of every ``prefix.*`` parameter: the value given, else the default."""
    vals = {}
    for p in schema:
        if p.section == prefix:
            v = values.get(p.name, p.default)
            p.check(v)
            if p.type == "double_array":
                v = tuple(float(x) for x in v)
            elif p.type == "double":
                v = float(v)
            vals[p.name[len(prefix) + 1:]] = v
    return Section(prefix, vals)
