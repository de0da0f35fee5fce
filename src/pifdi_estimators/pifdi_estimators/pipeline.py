"""The PI-FDI chain as three stages, each wrapped by one ROS 2 node, and their composition.

One IMU sample flows through::

    WindStage      IMU + velocity + command wrench -> wind EKF (eq. 1) -> d_wind (eq. 2)
    DobStage       gyro + command wrench           -> DOB (eq. 3)      -> d_total
    IsolatorStage  d_total, d_wind (+ motor cmds)  -> d_fault (eq. 4), scores (eq. 6),
                                                      severity (eq. 7), detection
                   (its components in :mod:`.isolator`; re-exported here)
    StandardDobDetector  the Table 2 baseline: the same detector on the raw DOB output

:class:`FdiPipeline` chains the stages in-process (Case 1, Monte Carlo, bag analysis);
the nodes call the very same stage classes, one per process. Every array has a leading
batch axis B. Body frame FRD, world NED, SI units.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import batch_array
from .airframe import Airframe
from .config import FdiConfig
from .detection import ThresholdDetector
from .dob import DisturbanceObserver
from .fault_kind import FaultKind
from .frames import quat_to_rotmat
from .isolation import _row_norm
from .isolator.clock import SampleClock as _Clock
from .isolator.complete_failure import COMPLETE_IDLE_FRACTION
from .isolator.saturation import COMPLETE_SIGNATURE_FRACTION, COMPLETE_SIGNATURE_SCORE, SATURATION_LEAD_S
from .isolator.stage import IsolatorOutput, IsolatorStage
from .rotor import RotorLag
from .wind_ekf import WindEKF
from .wind_moment import wind_moment

__all__ = ["WindStage", "DobStage", "IsolatorStage", "IsolatorOutput", "StandardDobDetector", "FdiSample",
           "FdiPipeline", "FdiConfig", "FaultKind", "lost_thrust", "SATURATION_LEAD_S",
           "COMPLETE_SIGNATURE_SCORE", "COMPLETE_SIGNATURE_FRACTION", "COMPLETE_IDLE_FRACTION"]

class WindStage:
    """Wind EKF (eq. 1) + wind moment (eq. 2). Outputs NED wind [m/s] and d_wind [N m].

    With ``wind_ekf.measurement: body_3d`` the wind is 3-D (see :mod:`.wind_ekf`) and the
    wind moment uses the full air-relative velocity. Once a fault is declared, the thrust
    the faulty motor lost must not be taken for an updraft: with ``lost_thrust_n`` (the
    isolator's signed severity [N], NaN where unknown) the z measurement uses the thrust
    model minus that loss and the vertical channel keeps tracking the turbulence;
    otherwise ``fault_declared`` freezes the vertical channel of those vehicles.
    """

    def __init__(self, airframe: Airframe, cfg: FdiConfig, batch_size: int = 1):
        self.af, self.cfg, self.B = airframe, cfg, int(batch_size)
        self.three_d = cfg.wind_ekf.measurement == "body_3d"
        self.ekf = WindEKF(self.B, c_drag_n_s_m=airframe.c_drag_n_s_m, mass_kg=airframe.mass_kg,
                           dt_nominal_s=1.0 / cfg.fdi.rate_hz, bandwidth_rad_s=cfg.wind_ekf.bandwidth_rad_s,
                           accel_noise_m_s2=cfg.wind_ekf.accel_noise_m_s2,
                           initial_std_m_s=cfg.wind_ekf.initial_std_m_s, backend=cfg.wind_ekf.backend,
                           dim=3 if self.three_d else 2,
                           vertical_bandwidth_rad_s=cfg.wind_ekf.vertical_bandwidth_rad_s)
        self.reset()

    def reset(self) -> None:
        self.clock = _Clock(1.0 / self.cfg.fdi.rate_hz)
        self.lag = RotorLag(self.B, 4, self.af.rotor_tau_s)
        self.ekf.reset()
        self._initialised = False
        self._H_t = np.empty((2, 2, self.B))
        self._deficit_inputs = None
        self._thrust_deficit_n = None

    def step(self, t_s: float, f_b_m_s2, q_nb, v_n_m_s, wrench_cmd,
             fault_declared=None, lost_thrust_n=None) -> tuple[np.ndarray, np.ndarray]:
        """IMU specific force (B,3) FRD [m/s^2], attitude quaternion (B,4) body->NED,
        velocity (B,3) NED [m/s], command wrench [T N, tau N m] (B,4); ``fault_declared``
        (B,) bool and ``lost_thrust_n`` (B,) [N] (used by ``body_3d`` only).
        Returns (wind_n_m_s (B,3) NED, z = 0 unless ``body_3d``; d_wind_n_m (B,3) FRD)."""
        B = self.B
        f_b = batch_array(f_b_m_s2, "f_b_m_s2", B, (3,))
        q = batch_array(q_nb, "q_nb", B, (4,))
        v = batch_array(v_n_m_s, "v_n_m_s", B, (3,))
        dt = self.clock.tick(t_s)
        wrench = self.lag.step(dt, wrench_cmd)
        R = quat_to_rotmat(q)
        k = self.ekf.H_gain
        if self.three_d:
            # z = f_b = k R^T (w - v) + [0, 0, -T/m], T the modelled thrust
            RT = np.swapaxes(R, 1, 2)
            z = f_b
            H = k * RT
            off = -k * (RT @ v[:, :, None])[:, :, 0]
            off[:, 2] -= wrench[:, 0] / self.af.mass_kg
            freeze = None if fault_declared is None else np.asarray(fault_declared, bool).reshape(B).copy()
            if lost_thrust_n is not None:
                lost = np.asarray(lost_thrust_n, dtype=float).reshape(B)
                known = np.isfinite(lost)
                off[:, 2] += np.where(known, lost, 0.0) / self.af.mass_kg     # T_true = T_model - lost
                if freeze is not None:
                    freeze &= ~known
        elif self.cfg.wind_ekf.measurement == "body_xy":
            # z = f_b,xy = k [R^T (w - v)]_xy with w = [x, 0]: thrust-free
            RT = np.swapaxes(R, 1, 2)
            z = f_b[:, :2]
            off = -k * (RT[:, :2, :] @ v[:, :, None])[:, :, 0]
            if self.ekf.backend == "vectorized" and self._initialised:
                # the batched filter works on component-major arrays: H_t[i, j] = k R[:, j, i]
                H_t = np.multiply(k, np.transpose(R[:, :2, :2], (2, 1, 0)), out=self._H_t)
                wind = np.zeros((B, 3))
                wind[:, :2] = self.ekf.step_2d_t(dt, z.T, off.T, H_t).T
                return self._finish(wind, v, f_b, R, wrench)
            H = k * RT[:, :2, :2]
        else:
            z = (R @ f_b[:, :, None])[:, :2, 0]
            a_thrust = R[:, :2, 2] * (-wrench[:, 0:1] / self.af.mass_kg)
            H = np.broadcast_to(k * np.eye(2), (B, 2, 2))
            off = a_thrust - k * v[:, :2]
        if not self._initialised:
            # invert the measurement on the first sample so the filter starts near the truth
            self.ekf.set_state(np.linalg.solve(H, (z - off)[:, :, None])[:, :, 0])
            self._initialised = True
        if self.three_d:
            wind = self.ekf.step(dt, z, off, H, freeze_vertical=freeze).copy()
        else:
            x = self.ekf.step(dt, z, off, H)
            wind = np.concatenate([x, np.zeros((B, 1))], axis=1)
        return self._finish(wind, v, f_b, R, wrench)

    def _finish(self, wind, v, f_b, R, wrench):
        v_rel = wind - v
        self.airspeed_m_s = np.sqrt(v_rel[:, 0] ** 2 + v_rel[:, 1] ** 2)   # estimated horizontal airspeed
        self._deficit_inputs = (wrench, f_b[:, 2].copy(), R, v_rel)
        self._thrust_deficit_n = None
        d_wind = wind_moment(self.af.wind_moment_law, self.af.c_moment_n_s, v_rel, R)
        return wind, d_wind

    @property
    def thrust_deficit_n(self) -> np.ndarray:
        """Thrust deficit (B,) [N] at the last step (computed when first asked for)."""
        if self._thrust_deficit_n is None and self._deficit_inputs is not None:
            wrench, f_bz, R, v_rel = self._deficit_inputs
            # modelled thrust minus the thrust the accelerometer's z axis shows,
            # f_b,z = -T/m + k [R^T v_rel]_z  ->  T_meas = -m (f_b,z - k [R^T v_rel]_z); > 0 for a loss
            drag_z = self.ekf.H_gain * np.einsum("bj,bj->b", R[:, :, 2], v_rel)
            self._thrust_deficit_n = wrench[:, 0] + self.af.mass_kg * (f_bz - drag_z)
        return self._thrust_deficit_n


class DobStage:
    """Disturbance observer (eq. 3) with u_m from the lagged command wrench."""

    def __init__(self, airframe: Airframe, cfg: FdiConfig, batch_size: int = 1):
        self.af, self.cfg, self.B = airframe, cfg, int(batch_size)
        self.reset()

    def reset(self) -> None:
        self.clock = _Clock(1.0 / self.cfg.fdi.rate_hz)
        self.lag = RotorLag(self.B, 4, self.af.rotor_tau_s)
        self.dob = DisturbanceObserver(self.B, self.af.inertia_kg_m2, self.cfg.dob.tau_s)

    def step(self, t_s: float, omega_b_rad_s, wrench_cmd) -> np.ndarray:
        """Gyro (B,3) FRD [rad/s] and command wrench (B,4) -> d_total (B,3) FRD [N m]."""
        dt = self.clock.tick(t_s)
        wrench = self.lag.step(dt, wrench_cmd)
        return self.dob.step(dt, omega_b_rad_s, wrench[:, 1:4])


class StandardDobDetector:
    """Table 2's "standard DOB": the same detector on the raw DOB output.

    The raw output is referenced to its mean over ``baseline_window_s`` (a trim taken in
    calm flight), since the steady wind moment alone (about 1 N m at 10 m/s) would
    otherwise trip any useful threshold at once; what remains is the disturbance
    *change*, wind and fault lumped together.
    """

    def __init__(self, cfg: FdiConfig, batch_size: int = 1, threshold_n_m=None):
        self.cfg, self.B = cfg, int(batch_size)
        self.t0, self.t1 = cfg.baseline.reference_window_s
        thr = cfg.detector.threshold_n_m if threshold_n_m is None else threshold_n_m
        self.detector = ThresholdDetector(self.B, thr, cfg.detector.debounce_samples)
        self._sum = np.zeros((self.B, 3))
        self._n = 0
        self._start: float | None = None
        self.reference = None
        self.residual_norm_n_m = None

    def step(self, t_s: float, d_total_n_m) -> tuple[np.ndarray, np.ndarray]:
        """Returns (residual (B,3) [N m] relative to the trim, newly declared (B,))."""
        d = batch_array(d_total_n_m, "d_total_n_m", self.B, (3,))
        if self._start is None:
            self._start = float(t_s)
        rel_t = float(t_s) - self._start
        if self.reference is None:
            if rel_t >= self.t0:
                self._sum += d
                self._n += 1
            if rel_t >= self.t1 and self._n:
                self.reference = self._sum / self._n
            self.residual_norm_n_m = np.zeros(self.B)
            return np.zeros_like(d), np.zeros(self.B, dtype=bool)
        r = d - self.reference
        self.residual_norm_n_m = _row_norm(r)          # ||r|| (B,) of this sample
        return r, self.detector.step(float(t_s), self.residual_norm_n_m)


@dataclass
class FdiSample:
    """One IMU-rate sample of estimator inputs (arrays (B, ...), FRD/NED, SI units)."""

    t_s: float
    omega_b_rad_s: np.ndarray
    f_b_m_s2: np.ndarray
    q_nb: np.ndarray
    v_n_m_s: np.ndarray
    f_cmd_n: np.ndarray          # commanded, clipped per-motor thrusts issued at t_s


class FdiPipeline:
    """The three stages plus the baseline, chained in one process."""

    def __init__(self, airframe: Airframe, cfg: FdiConfig, batch_size: int = 1, threshold_n_m=None):
        self.af, self.cfg, self.B = airframe, cfg, int(batch_size)
        self.wind = WindStage(airframe, cfg, batch_size)
        self.dob = DobStage(airframe, cfg, batch_size)
        self.isolator = IsolatorStage(airframe, cfg, batch_size, threshold_n_m)
        self.baseline = StandardDobDetector(cfg, batch_size, threshold_n_m)
        self._lost_thrust_n = None

    def step(self, s: FdiSample) -> dict[str, Any]:
        f_cmd = batch_array(s.f_cmd_n, "f_cmd_n", self.B, (self.af.n_motors,))
        wrench_cmd = f_cmd @ self.af.allocation.T
        # the wind stage sees the fault status of the previous sample, as the node does
        wind, d_wind = self.wind.step(s.t_s, s.f_b_m_s2, s.q_nb, s.v_n_m_s, wrench_cmd,
                                      fault_declared=self.isolator.detector.detected,
                                      lost_thrust_n=self._lost_thrust_n)
        d_total = self.dob.step(s.t_s, s.omega_b_rad_s, wrench_cmd)
        iso = self.isolator.step(s.t_s, d_total, d_wind, f_cmd, airspeed_m_s=self.wind.airspeed_m_s,
                                 thrust_deficit_n=self.wind.thrust_deficit_n if self.cfg.isolation.sign_test else None)
        if self.wind.three_d:    # (the other wind measurements do not use it)
            self._lost_thrust_n = lost_thrust(iso)
        base_r, base_new = self.baseline.step(s.t_s, d_total)
        return {"wind_n_m_s": wind, "d_wind_n_m": d_wind, "d_total_n_m": d_total, "iso": iso,
                "baseline_residual_n_m": base_r, "baseline_new": base_new}


def lost_thrust(iso: IsolatorOutput) -> np.ndarray:
    """The thrust [N] the isolator says is lost now (B,): its signed severity for a declared
    loss or gain, NaN where nothing is declared or the motor failed completely (then the
    wind stage freezes its vertical channel instead: the motor may be dropped from the
    allocation, so the command no longer includes it)."""
    kind = iso.fault_kind
    return np.where(iso.detected & ((kind == FaultKind.LOSS) | (kind == FaultKind.GAIN)), iso.severity_n, np.nan)
