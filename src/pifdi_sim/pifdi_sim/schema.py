"""The simulator's parameters, declared once, and the project's whole schema.

Sections ``truth.*`` (the truth plant, deliberately apart from the nominal
``airframe.*`` model the estimators use), ``sim.*``, ``sensors.*`` and ``controller.*``
(file ``sim``), and the node-specific parameters of the simulator and the bag player.
:data:`PROJECT_SCHEMA` is the estimators' schema plus these: the in-process commands
validate against it, and ``pifdi-params`` generates config/*.yaml and
docs/parameters.md from it.
"""
from __future__ import annotations

from pifdi_estimators.schema import ESTIMATOR_SCHEMA, Param, Schema

FAILURE_STRATEGIES = ("yaw_last", "weathervane", "drift")
PACINGS = ("lockstep", "realtime")


def _f(name, default, unit, description, **kw) -> Param:
    return Param(name, "double", float(default), unit, description, **{"file": "sim", **kw})


def _v(name, default, unit, description, **kw) -> Param:
    return Param(name, "double_array", tuple(float(x) for x in default), unit, description,
                 **{"file": "sim", "length": 3, **kw})


def _a(name, default, unit, description, **kw) -> Param:
    return Param(name, "double_array", tuple(float(x) for x in default), unit, description,
                 **{"file": "sim", **kw})


def _s(name, default, description, choices=None, **kw) -> Param:
    return Param(name, "string", default, "", description, choices=tuple(choices) if choices else None,
                 **{"file": "sim", **kw})


def _b(name, default, description, **kw) -> Param:
    return Param(name, "bool", bool(default), "", description, **{"file": "sim", **kw})


TRUTH = [
    _f("truth.inertia_scale", 1.1, "-", "J_true = inertia_scale J_n (paper: 10 % model mismatch)",
       min=0.0, min_open=True),
    _f("truth.c_moment_scale", 1.0, "-", "C_moment,true = c_moment_scale C_moment,nominal", min=0.0),
    _s("truth.wind_moment_law", "paper_eq2", "wind-moment law of the truth plant: paper_eq2 or flapping",
       ("paper_eq2", "flapping")),
    _f("truth.rotor_time_constant_s", 0.02, "s", "true rotor lag time constant", min=0.0, min_open=True),
    # the imperfections of a real vehicle (docs/realistic.md); each is off at its default
    _f("truth.mass_scale", 1.0, "-", "m_true = mass_scale m (the motors' maximum thrust stays that of the nominal "
       "vehicle)", min=0.0, min_open=True),
    _f("truth.c_drag_scale", 1.0, "-", "C_drag,true = c_drag_scale C_drag,nominal", min=0.0),
    _a("truth.thrust_scale", (1.0,), "-", "per-motor thrust coefficient against nominal: the thrust a command "
       "makes, one value for every motor or one per motor", min=0.0, min_open=True),
    _a("truth.rotor_time_constant_scale", (1.0,), "-", "per-motor factor on truth.rotor_time_constant_s, one "
       "value for every motor or one per motor", min=0.0, min_open=True),
    _v("truth.cog_offset_m", (0.0, 0.0), "m", "centre of gravity x, y (body FRD) from the rotors' centre: the "
       "thrust makes a moment T (c_y, -c_x, 0) about it", length=2),
    _f("truth.motor_latency_s", 0.0, "s", "motor-command latency: the rotors follow the command issued this long "
       "before (rounded to the integration step)", min=0.0, max=0.1),
    _f("truth.throttle_resolution", 0.0, "-", "PWM quantisation: step of the motor command in throttle "
       "u = sqrt(f / f_max) (0 = none; 0.001 = 1 us of a 1000-2000 us PWM)", min=0.0, max=0.1),
]

SIM = [
    _f("sim.rate_hz", 1000.0, "Hz", "RK4 integration rate; an integer multiple of sensors.imu_rate_hz",
       min=0.0, min_open=True),
]

SENSORS = [
    _f("sensors.imu_rate_hz", 500.0, "Hz", "IMU / estimator sample rate", min=0.0, min_open=True),
    _f("sensors.gyro_noise_rad_s", 0.003, "rad/s", "gyro white noise, std per sample", min=0.0),
    _v("sensors.gyro_bias_rad_s", (0.0, 0.0, 0.0), "rad/s", "constant gyro bias, body FRD"),
    _f("sensors.accel_noise_m_s2", 0.05, "m/s^2", "accelerometer white noise, std per sample", min=0.0),
    _v("sensors.accel_bias_m_s2", (0.0, 0.0, 0.0), "m/s^2", "constant accelerometer bias, body FRD"),
    _f("sensors.velocity_noise_m_s", 0.02, "m/s", "velocity (NED) white noise, std per sample", min=0.0),
    _f("sensors.attitude_noise_rad", 0.001, "rad", "attitude white noise, std per axis per sample", min=0.0),
    _f("sensors.accel_bias_walk_m_s2_sqrt_s", 0.0, "m/s^2/sqrt(s)", "accelerometer bias random walk, each axis "
       "(added to sensors.accel_bias_m_s2)", min=0.0),
    _f("sensors.gyro_bias_walk_rad_s_sqrt_s", 0.0, "rad/s/sqrt(s)", "gyro bias random walk, each axis (added to "
       "sensors.gyro_bias_rad_s)", min=0.0),
    _v("sensors.accel_scale_error", (0.0, 0.0, 0.0), "-", "accelerometer scale-factor error per axis (0.01 = "
       "+1 %)", min=-0.5, max=0.5),
    _v("sensors.gyro_scale_error", (0.0, 0.0, 0.0), "-", "gyro scale-factor error per axis (0.01 = +1 %)",
       min=-0.5, max=0.5),
    _v("sensors.accel_misalignment_rad", (0.0, 0.0, 0.0), "rad", "rotation vector of the accelerometer triad "
       "against body FRD (the attitude output is not rotated)", min=-0.2, max=0.2),
    _v("sensors.gyro_misalignment_rad", (0.0, 0.0, 0.0), "rad", "rotation vector of the gyro triad against body "
       "FRD", min=-0.2, max=0.2),
    _v("sensors.accel_vibration_m_s2", (0.0, 0.0, 0.0), "m/s^2", "amplitude per body axis of a vibration line "
       "at the mean rotor speed on the accelerometer: x cos(phi), y sin(phi), z sin(phi)", min=0.0),
]

CONTROLLER = [
    _v("controller.kp_pos", (1.5, 1.5, 4.0), "1/s^2", "position gain N, E, D", min=0.0),
    _v("controller.kd_pos", (2.2, 2.2, 4.0), "1/s", "velocity gain N, E, D", min=0.0),
    _v("controller.ki_pos", (0.4, 0.4, 1.0), "1/s^3", "position integral gain N, E, D", min=0.0),
    _v("controller.kr_att", (4.0, 4.0, 3.0), "N m/rad", "attitude gain roll, pitch, yaw", min=0.0),
    _v("controller.kw_att", (0.5, 0.5, 0.6), "N m s/rad", "body-rate damping roll, pitch, yaw", min=0.0),
    _v("controller.ki_att", (8.0, 8.0, 4.0), "N m/(rad s)", "attitude integral gain roll, pitch, yaw", min=0.0),
    _f("controller.tilt_max_deg", 40.0, "deg", "tilt limit of the position loop", min=1.0, max=80.0),
    _f("controller.att_integral_limit_n_m", 2.0, "N m", "anti-windup: limit of the attitude integral torque", min=0.0),
    _f("controller.accel_filter_tau_s", 0.05, "s", "low-pass on the position loop's acceleration demand (keeps "
       "sensor noise out of the attitude setpoint)", min=0.0),
    _b("controller.dob_feedforward", True, "subtract the controller's own DOB estimate from the torque command "
       "(DOB-based control)"),
    _f("controller.dob_tau_s", 0.02, "s", "Q-filter time constant of the controller's DOB", min=0.0, min_open=True),
    _b("controller.reconfigure_on_failure", False, "on a complete failure reported by the FDI, drop that motor from "
       "the allocation"),
    _s("controller.failure_strategy", "drift", "after that reconfiguration: drift (altitude first: level, drift "
       "with the wind so the airspeed and wind moment decay, the thrust holds the vertical force; heading as "
       "weathervane), weathervane (hold the position, turn so the wind moment is one the remaining motors balance "
       "with yaw held; needs the flapping law to have an effect) or yaw_last (hold the position, yaw takes what is "
       "left)", FAILURE_STRATEGIES),
    _f("controller.failure_trim_margin_n_m", 0.4, "N m", "margin, in every direction, of the torque the remaining "
       "motors trim at with yaw balanced", min=0.0),
    _f("controller.failure_wind_tau_s", 0.5, "s", "low-pass time constant of the wind-moment estimate (controller "
       "DOB) the failure strategy uses", min=0.0, min_open=True),
    _f("controller.failure_yaw_rate_max_rad_s", 1.5, "rad/s", "yaw-rate limit of the heading loop after a failure",
       min=0.0, min_open=True),
]

#: the simulator's shared parameters (config/sim.yaml)
SIM_SCHEMA = Schema([*TRUTH, *SIM, *SENSORS, *CONTROLLER])

#: the whole project's shared parameters (config/airframe.yaml, fdi.yaml, sim.yaml)
PROJECT_SCHEMA = ESTIMATOR_SCHEMA + SIM_SCHEMA


def _n(name, type_, default, unit, description, **kw) -> Param:
    return Param(name, type_, default, unit, description, **{"file": "node", **kw})


#: node-specific parameters of pifdi_sim's nodes (given with -p or in the node's own section)
NODE_SCHEMAS = {
    "simulator": Schema([
        _n("scenario", "string", "case1", "", "scenario name in config/scenarios or the path of a scenario YAML"),
        _n("seed", "int", -1, "-", "trial seed; -1 = the scenario's own seed", min=-1),
        _n("duration_s", "double", -1.0, "s", "stop after this much simulated time; <= 0 = the scenario's"),
        _n("pacing", "string", "lockstep", "", "lockstep (wait for each sample's fault_status) or realtime",
           choices=PACINGS),
        _n("realtime_factor", "double", 1.0, "-", "realtime pacing: simulated seconds per wall second",
           min=0.0, min_open=True),
        _n("lockstep_timeout_s", "double", 10.0, "s", "lockstep: give up (exit 1) when fault_status of a sample "
           "does not arrive within this", min=0.0, min_open=True),
        _n("lockstep_window", "int", 1, "-", "lockstep: samples in flight; sample k waits for the fault_status of "
           "sample k - N (1: of the last one). More is faster and gives the estimators the same messages in the "
           "same order, but a node that takes fault_status back (this node with "
           "controller.reconfigure_on_failure, the wind EKF with wind_ekf.measurement body_3d) then sees it up to "
           "N - 1 samples later: keep 1 there (pifdi-orchestrator --lockstep-window auto does)", min=1, max=50),
        _n("start_settle_s", "double", 0.5, "s", "after ~/start and once its writers have matched, wait this "
           "long before the first message, for the estimators' own links to match (pifdi-orchestrator and "
           "pifdi-replay check every link on /diagnostics before ~/start and set 0)", min=0.0),
        _n("autostart", "bool", False, "", "start at once instead of waiting for ~/start"),
        _n("precompute", "bool", False, "", "simulate the whole trial and serialize its messages before starting "
           "(the plant does not depend on the estimators), so publication is not limited by the plant's or the "
           "message conversion's cost"),
        _n("publish_truth", "bool", True, "", "publish the truth topics and attitude_setpoint (evaluation only); "
           "false = only what an autopilot gives the estimators, as in deployment"),
        _n("clock_rate_hz", "double", 0.0, "Hz", "publish /clock at most this often in simulated time; 0 = every "
           "IMU sample", min=0.0),
        _n("status_publisher", "string", "fault_isolator", "", "the only node whose fault_status may reconfigure "
           "the allocation (relative names are in the simulator's namespace); with any other writer on the topic "
           "every reconfiguration is refused (WARN, counted on /diagnostics)"),
        _n("status_window_s", "double", 1.0, "s", "a fault_status is taken only when stamped no later than the "
           "newest sample published and at most this much before it; others are dropped (WARN, counted)",
           min=0.0, min_open=True),
    ]),
    "bag_player": Schema([
        _n("bag", "string", "", "", "rosbag2 bag directory (or file) to play (required)"),
        _n("topics", "string_array", ("/imu", "/odom", "/cmd_wrench", "/motor_commands"), "",
           "bag topics to publish (names in the bag)"),
        _n("topic_map", "string_array", ("",), "", "renames, FROM:=TO (bag name := published name)"),
        _n("qos", "string", "reliable", "", "QoS of the published topics", choices=("reliable", "best_effort")),
        _n("pacing", "string", "lockstep", "", "lockstep (wait for each sample's fault_status) or realtime",
           choices=PACINGS),
        _n("rate", "double", 1.0, "-", "realtime pacing: bag seconds per wall second", min=0.0, min_open=True),
        _n("lockstep_topic", "string", "/imu", "", "lockstep: the (published) topic whose stamps are waited for on "
           "fault_status"),
        _n("lockstep_timeout_s", "double", 2.0, "s", "lockstep: move on when fault_status of a sample does not come "
           "within this", min=0.0, min_open=True),
        _n("lockstep_window", "int", 1, "-", "lockstep: samples of lockstep_topic in flight; the next one waits for "
           "the fault_status of the one this many back (1: of the last one). More is faster and plays the same "
           "messages in the same order, but a node that takes fault_status back (the wind EKF with "
           "wind_ekf.measurement body_3d) then sees it later: keep 1 there", min=1, max=50),
        _n("start_settle_s", "double", 0.5, "s", "after ~/start and once its writers have matched, wait this "
           "long before the first message, for the estimators' own links to match (pifdi-orchestrator and "
           "pifdi-replay check every link on /diagnostics before ~/start and set 0)", min=0.0),
        _n("autostart", "bool", False, "", "start at once instead of waiting for ~/start"),
    ]),
}
