"""Batched closed-loop simulation: plant + wind + faults + sensors + controller.

:class:`Simulation` advances B trials together one IMU period at a time. Each call of
:meth:`Simulation.step` returns what the sensors and the controller produced at the
current sample (the estimator inputs) together with the truth, then integrates the
plant over one IMU period (``sim.rate_hz / sensors.imu_rate_hz`` RK4 sub-steps).
The simulator node publishes these samples; :func:`run_in_process` feeds them straight
into :class:`pifdi_estimators.pipeline.FdiPipeline`.

The imperfections of a real vehicle (docs/realistic.md) are three components, each None
when off in every trial of the batch: the plant's per-trial physics
(:class:`~pifdi_sim.plant.variation.TruthVariation`), the IMU errors
(:class:`~pifdi_sim.plant.sensor_errors.SensorErrors`) and the command path to the rotors
(:class:`~pifdi_sim.plant.actuators.Actuators`). Trials may carry their own values
(``TrialSpec.overrides``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from pifdi_estimators.airframe import Airframe, build_airframe
from pifdi_estimators.fault_kind import FaultKind
from pifdi_estimators.frames import quat_to_euler, quat_to_rotmat, rotmat_to_euler, rotmat_to_quat
from pifdi_estimators.schema import make_section
from pifdi_estimators.pipeline import FdiConfig, FdiPipeline, FdiSample
from pifdi_estimators.wind_moment import wind_moment

from .actuators import Actuators
from .control import ControllerGains, FlightController, allocate_yaw_last
from .dynamics import MultirotorPlant
from .faults import FaultSet
from .noise import TrialNoise
from ..experiments.scenario import Scenario, TrialSpec
from .sensor_errors import SensorErrors
from .sensors import SensorConfig, Sensors
from .truth import truth_airframe
from .variation import TrialValues, TruthVariation
from ..schema import SIM_SCHEMA
from .wind.dryden import DrydenTurbulence
from .wind.field import WindField
from .wind.gust import DiscreteGust, gust_direction_ned


@dataclass
class SimSample:
    """One IMU-rate sample, arrays (B, ...). Sensor fields are what the estimators get."""

    t_s: float
    fdi: FdiSample                       # measured inputs + commanded thrusts
    wrench_cmd: np.ndarray               # (B,4) [T N, tau N m] of the clipped commands
    p_n_m: np.ndarray                    # truth position NED [m]
    v_n_m_s: np.ndarray                  # truth velocity NED [m/s]
    q_nb: np.ndarray                     # truth attitude
    omega_b_rad_s: np.ndarray            # truth body rates [rad/s]
    euler_des_rad: np.ndarray            # controller's desired roll/pitch/yaw [rad]
    wind_n_m_s: np.ndarray               # truth wind NED [m/s]
    wind_moment_n_m: np.ndarray          # truth wind moment FRD [N m]
    fault_moment_n_m: np.ndarray         # truth moment change caused by the fault [N m]
    fault_active: np.ndarray             # (B,) bool
    f_n: np.ndarray                      # produced thrust before faults [N]


def check_estimator_rate(params: Mapping[str, Any]) -> None:
    """A simulated run's estimators take the simulated IMU's rate as their nominal one
    (``fdi.rate_hz``: the rate their time constants are checked against and the stamps are
    expected at); ParameterError naming both when they differ, as they do when only one is set."""
    from pifdi_estimators.params import ParameterError
    imu = float(params.get("sensors.imu_rate_hz", 500.0))
    fdi = float(params.get("fdi.rate_hz", 500.0))
    if abs(fdi - imu) > 1e-9 * imu:
        raise ParameterError("fdi.rate_hz", f"{fdi:g} Hz, but the simulated IMU runs at sensors.imu_rate_hz "
                             f"{imu:g} Hz: set both (--set sensors.imu_rate_hz={fdi!r} --set fdi.rate_hz={fdi!r}, "
                             f"and sim.rate_hz a multiple of it)")


class Simulation:
    """B trials of one airframe. ``params``: merged params (airframe + sim); see config/."""

    def __init__(self, params: Mapping[str, Any], trials: Sequence[TrialSpec]):
        self.params = params
        self.trials = list(trials)
        B = self.B = len(self.trials)
        if B < 1:
            raise ValueError("a simulation needs at least one trial")
        self.af_truth: Airframe = truth_airframe(params)
        self.af_nominal: Airframe = build_airframe(params)
        self.sensor_cfg = SensorConfig.from_params(params)
        check_estimator_rate(params)
        sim_rate = make_section(SIM_SCHEMA, params, "sim").rate_hz
        ratio = sim_rate / self.sensor_cfg.imu_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            from pifdi_estimators.params import ParameterError
            raise ParameterError("sim.rate_hz", f"must be an integer multiple of sensors.imu_rate_hz "
                                 f"({self.sensor_cfg.imu_rate_hz} Hz), got {sim_rate} Hz")
        self.substeps = int(round(ratio))
        self.dt_sim_s = 1.0 / sim_rate
        self.dt_imu_s = 1.0 / self.sensor_cfg.imu_rate_hz
        seeds = [t.seed for t in self.trials]
        self.values = TrialValues(params, self.trials, self.af_truth.n_motors)
        self.variation = TruthVariation.build(self.values, self.af_nominal, params)
        self.plant = MultirotorPlant(self.af_truth, B, self.variation)
        self.controller = FlightController(self.af_nominal, ControllerGains.from_params(params), B)
        self.sensors = Sensors(self.sensor_cfg.per_trial(self.values), B, TrialNoise(seeds, "sensors"))
        self.sensor_errors = SensorErrors.build(self.values, self.af_truth.k_thrust_n_s2, self.dt_imu_s,
                                                lambda: TrialNoise(seeds, "imperfections"))
        self.faults = FaultSet.build([t.fault for t in self.trials], self.af_truth.n_motors)
        self.wind = self._build_wind(seeds)
        self.p_ref_n_m = np.stack([[0.0, 0.0, -t.altitude_m] for t in self.trials])
        self.yaw_ref_rad = np.zeros(B)
        self.k = 0
        self._trim()
        self.actuators = Actuators.build(self.values, self.af_nominal.f_max_n, self.dt_sim_s, self.substeps,
                                         self.plant.state.f_n.copy())

    @property
    def t_s(self) -> float:
        return self.k * self.dt_imu_s

    # ------------------------------------------------------------ set-up
    def _build_wind(self, seeds) -> WindField:
        tr = self.trials
        speed = np.array([t.mean_speed_m_s for t in tr])
        direc = np.array([t.mean_dir_rad for t in tr])
        turb = None
        if any(t.turbulence for t in tr):
            variants = {t.dryden_variant for t in tr}
            if len(variants) != 1:
                raise ValueError("all trials of a batch must use the same Dryden variant")
            w20 = np.array([t.w20_m_s if t.turbulence else 0.0 for t in tr])
            turb = DrydenTurbulence(self.B, self.dt_sim_s, np.maximum(speed, 1.0),
                                    np.array([t.altitude_m for t in tr]), w20, mean_dir_rad=direc,
                                    variant=variants.pop(), seed=0)
            turb._rng = TrialNoise(seeds, "turbulence")   # per-trial streams
            turb.reset()
        n_gusts = max((len(t.gusts) for t in tr), default=0)
        gusts = []
        for j in range(n_gusts):
            def col(attr, default):
                return np.array([getattr(t.gusts[j], attr) if j < len(t.gusts) else default for t in tr])
            direction = gust_direction_ned(col("azimuth_rad", 0.0), col("elevation_rad", 0.0))
            gusts.append(DiscreteGust(col("t_start_s", 0.0), col("duration_s", 1.0), col("magnitude_m_s", 0.0),
                                      direction.reshape(self.B, 3), batch_size=self.B))
        return WindField(self.B, speed, direc, 0.0, turb, gusts)

    def _truth_wind_moment(self, v_rel_n_m_s, R) -> np.ndarray:
        """The truth plant's wind moment (B, 3) [N m], with the trials' own C_moment if they have one."""
        af = self.af_truth
        if self.variation is None:
            return wind_moment(af.wind_moment_law, af.c_moment_n_s, v_rel_n_m_s, R)
        c = self.variation.c_moment_n_s
        return v_rel_n_m_s * c if af.wind_moment_law == "paper_eq2" else wind_moment(af.wind_moment_law, c.T,
                                                                                   v_rel_n_m_s, R)

    def _trim_wrench(self, v_w):
        """Attitude R (B, 3, 3), drag (B, 3) [N], mass [kg] (scalar or (B, 1)) and the wrench
        (B, 4) [N, N m] the rotors must make to hover in the mean wind ``v_w`` (B, 3) [m/s]."""
        af, B, var = self.af_truth, self.B, self.variation
        m = af.mass_kg if var is None else var.mass_kg[:, None]
        F_drag = (af.c_drag_n_s_m if var is None else var.c_drag_n_s_m[:, None]) * v_w
        F_thrust = -(m * np.array([0, 0, af.gravity_m_s2]) + F_drag)
        zb = -F_thrust / np.linalg.norm(F_thrust, axis=1, keepdims=True)
        xc = np.tile([1.0, 0.0, 0.0], (B, 1))
        yb = np.cross(zb, xc)
        yb /= np.linalg.norm(yb, axis=1, keepdims=True)
        xb = np.cross(yb, zb)
        R = np.stack([xb, yb, zb], axis=2)
        tau_w = self._truth_wind_moment(v_w, R)
        T = np.linalg.norm(F_thrust, axis=1)[:, None]
        if var is not None and var.cog_offset_m is not None:    # and the thrust's moment about the CoG
            c = var.cog_offset_m
            tau_w = tau_w + T * np.stack([c[:, 1], -c[:, 0], np.zeros(B)], axis=1)
        return R, F_drag, m, np.concatenate([T, -tau_w], axis=1)

    def _trim(self) -> None:
        """Start each trial in equilibrium with its mean wind (attitude, thrust, integrators)."""
        af = self.af_truth
        v_w = self.wind.mean_ned_m_s
        R, F_drag, m, wrench = self._trim_wrench(v_w)
        st = self.plant.hover_state(self.p_ref_n_m)
        st.q_nb[:] = rotmat_to_quat(R)
        st.f_n[:] = allocate_yaw_last(af, wrench)
        self.plant.state = st
        k = self.controller.k
        self.controller.i_pos = -F_drag / m / np.maximum(k.ki_pos, 1e-9)
        tau_w_nom = wind_moment(af.wind_moment_law, af.c_moment_n_s, v_w, R)
        self.controller.i_att = tau_w_nom / np.maximum(k.ki_att, 1e-9)
        # the commands that make these thrusts (per-motor thrust coefficients: f / k)
        ks = self.values.column("truth.thrust_scale")
        f_cmd0 = st.f_n / ks if np.any(ks != 1.0) else st.f_n
        if self.controller.dob is not None:   # the DOB carries the steady wind moment instead
            self.controller.i_att[:] = 0.0
            self.controller.f_model = f_cmd0.copy()
            self.controller.f_cmd_prev = f_cmd0.copy()
        self.f_cmd = f_cmd0.copy()

    # ------------------------------------------------------------ stepping
    def step(self, truth: bool = True) -> SimSample:
        """Sense and control at the current sample, then integrate one IMU period.

        With ``truth=False`` the truth fields of the sample are left as None (the Monte
        Carlo engine needs only the estimator inputs; this saves work on its hot path).
        """
        t = self.t_s
        st = self.plant.state
        wind = self.wind.step_components(t).total
        scale, bias = self.faults.apply_or_none(t, self.af_truth.n_motors)
        f_b = self.plant.specific_force_b(st, wind, scale, bias)
        omega = st.omega_b_rad_s
        if self.sensor_errors is not None:
            omega, f_b = self.sensor_errors.apply(omega, f_b, st.f_n)
        meas = self.sensors.measure(omega, f_b, st.v_n_m_s, st.q_nb)
        f_cmd, _ = self.controller.update(self.dt_imu_s, self.p_ref_n_m, self.yaw_ref_rad,
                                          st.p_n_m + 0.0, meas["v_n_m_s"], meas["q_nb"], meas["omega_b_rad_s"])
        self.f_cmd = f_cmd
        af = self.af_truth
        fdi = FdiSample(t, meas["omega_b_rad_s"], meas["f_b_m_s2"], meas["q_nb"], meas["v_n_m_s"], f_cmd)
        if truth:
            R = quat_to_rotmat(st.q_nb)
            w_mom = self._truth_wind_moment(wind - st.v_n_m_s, R)
            f_eff = self.plant.effective_thrust(st.f_n, scale, bias)
            sample = SimSample(
                t_s=t, fdi=fdi, wrench_cmd=f_cmd @ self.af_nominal.allocation.T,
                p_n_m=st.p_n_m.copy(), v_n_m_s=st.v_n_m_s.copy(), q_nb=st.q_nb.copy(),
                omega_b_rad_s=st.omega_b_rad_s.copy(),
                euler_des_rad=rotmat_to_euler(self.controller.R_des),
                wind_n_m_s=wind.copy(), wind_moment_n_m=w_mom, fault_moment_n_m=(f_eff - st.f_n) @ af.mixer.T,
                fault_active=self.faults.active(t), f_n=st.f_n.copy())
        else:
            sample = SimSample(t, fdi, *([None] * 11))
        # integrate: the first sub-step uses the wind just drawn, later ones draw their own
        act = self.actuators
        if act is not None:
            act.push(f_cmd)
        for j in range(self.substeps):
            if j > 0:
                wind = self.wind.step(t + j * self.dt_sim_s)
                scale, bias = self.faults.apply_or_none(t + j * self.dt_sim_s, af.n_motors)
            self.plant.step(self.dt_sim_s, f_cmd if act is None else act.command(j), wind, scale, bias)
        self.k += 1
        return sample


    def apply_fault_report(self, fault_kind: np.ndarray, motor_idx: np.ndarray) -> np.ndarray:
        """Closing the loop: with ``controller.reconfigure_on_failure``, the trials whose FDI
        reports a complete failure (``FaultKind.COMPLETE``, 0-based ``motor_idx``) drop that motor
        from the controller's allocation. Returns (B,) bool: newly reconfigured."""
        if not self.controller.k.reconfigure_on_failure:
            return np.zeros(self.B, dtype=bool)
        kind = np.asarray(fault_kind).reshape(self.B)
        idx = np.asarray(motor_idx, dtype=int).reshape(self.B)
        failed = np.zeros((self.B, self.af_nominal.n_motors), dtype=bool)
        rows = np.nonzero(kind == FaultKind.COMPLETE)[0]
        failed[rows, idx[rows]] = True
        before = self.controller.failed
        new = failed.any(axis=1) if before is None else (failed & ~before).any(axis=1)
        if new.any():
            self.controller.set_failed_motors(failed)
        return new


def merged_params(extra_files: Sequence[str] = (), overrides: Mapping[str, Any] | None = None,
                  node_name: str | None = None) -> dict[str, Any]:
    """The schema's defaults + extra params files + overrides, names and values checked
    (:func:`pifdi_sim.parameters.run_params`)."""
    from ..parameters import run_params
    return run_params(extra_files, overrides, node_name)


RECORD_FIELDS = ("t_s", "p_n_m", "v_n_m_s", "euler_rad", "euler_des_rad", "omega_b_rad_s", "wind_n_m_s",
                 "wind_moment_n_m", "fault_moment_n_m", "fault_active", "wind_est_n_m_s", "d_wind_n_m",
                 "d_total_n_m", "d_fault_n_m", "residual_norm_n_m", "scores", "motor_idx", "severity_n",
                 "severity_fraction", "detected", "baseline_residual_n_m", "f_cmd_n")


def run_in_process(params: Mapping[str, Any], scenario: Scenario, seeds=None, *, threshold_n_m=None,
                   progress=None) -> dict[str, Any]:
    """Run B = len(seeds) trials of ``scenario`` through plant and FDI pipeline in one process.

    Returns a dict of stacked records (time first: arrays (K, B, ...)) and the detector
    results: ``detection_time_s`` (B,), ``detected_motor`` (B,) 1-based (0 = none),
    ``baseline_detection_time_s`` (B,).
    """
    trials = scenario.trials(seeds)
    sim = Simulation(params, trials)
    cfg = FdiConfig.from_params(params)
    fdi = FdiPipeline(sim.af_nominal, cfg, sim.B, threshold_n_m)
    n_steps = int(round(scenario.duration_s / sim.dt_imu_s)) + 1
    rec: dict[str, list] = {k: [] for k in RECORD_FIELDS}
    for k in range(n_steps):
        s = sim.step()
        out = fdi.step(s.fdi)
        iso = out["iso"]
        sim.apply_fault_report(iso.fault_kind, iso.motor_idx)      # closes the loop if configured
        for name, val in (("t_s", s.t_s), ("p_n_m", s.p_n_m), ("v_n_m_s", s.v_n_m_s),
                          ("euler_rad", quat_to_euler(s.q_nb)), ("euler_des_rad", s.euler_des_rad),
                          ("omega_b_rad_s", s.omega_b_rad_s), ("wind_n_m_s", s.wind_n_m_s),
                          ("wind_moment_n_m", s.wind_moment_n_m), ("fault_moment_n_m", s.fault_moment_n_m),
                          ("fault_active", s.fault_active), ("wind_est_n_m_s", out["wind_n_m_s"]),
                          ("d_wind_n_m", out["d_wind_n_m"]), ("d_total_n_m", out["d_total_n_m"]),
                          ("d_fault_n_m", iso.d_fault_n_m), ("residual_norm_n_m", iso.residual_norm_n_m),
                          ("scores", iso.scores), ("motor_idx", iso.motor_idx), ("severity_n", iso.severity_n),
                          ("severity_fraction", iso.severity_fraction), ("detected", iso.detected),
                          ("baseline_residual_n_m", out["baseline_residual_n_m"]), ("f_cmd_n", s.fdi.f_cmd_n)):
            rec[name].append(val)
        if progress is not None and k % 500 == 0:
            progress(k, n_steps)
    data = {k: np.asarray(v) for k, v in rec.items()}
    data["detection_time_s"] = fdi.isolator.detector.detection_time_s.copy()
    data["detected_motor"] = np.where(fdi.isolator.detector.detected, fdi.isolator.latched_motor + 1, 0)
    data["baseline_detection_time_s"] = fdi.baseline.detector.detection_time_s.copy()
    data["threshold_n_m"] = np.asarray(fdi.isolator.threshold_n_m)
    data["seeds"] = np.array([t.seed for t in trials])
    data["fault_t_start_s"] = sim.faults.t_start_s.copy()
    data["fault_motor"] = sim.faults.motor.copy()
    data["fault_fraction"] = sim.faults.fraction.copy()
    return data
