r"""IMU errors beyond white noise and a constant bias: scale factor, misalignment, bias random
walk, and a vibration line at the rotor speed (per trial).

Applied to the truth before :class:`~pifdi_sim.plant.sensors.Sensors` adds the constant
bias and the white noise, per IMU sample k (body FRD)::

    omega_m = diag(1 + s_g) R(m_g)^T omega + w_g,k
    f_m     = diag(1 + s_a) R(m_a)^T f     + w_a,k + a_vib,k
    w_k+1   = w_k + sigma_w sqrt(dt) n_k,      w_0 = 0          (random walk, each axis)
    a_vib,k = [A_x cos phi_k, A_y sin phi_k, A_z sin phi_k],   phi_k+1 = phi_k + Omega_k dt

``s`` = ``sensors.*_scale_error``, ``m`` = ``sensors.*_misalignment_rad`` (the rotation
vector of the sensor triad against the body; ``R`` by Rodrigues' formula), ``sigma_w`` =
``sensors.*_bias_walk_*``, ``A`` = ``sensors.accel_vibration_m_s2`` and ``Omega`` the mean
rotor speed, ``mean_i sqrt(f_i / k_thrust)`` [rad/s], of the truth rotors (about 570 rad/s,
91 Hz, in hover: below the 250 Hz Nyquist frequency of the 500 Hz IMU). The walk's normal
numbers come from each trial's own ``imperfections`` stream (:mod:`~pifdi_sim.plant.noise`),
so the sensor and turbulence noise draws are those of the same trial without them. The
attitude output is not rotated (the autopilot's estimate is trimmed level).

:meth:`SensorErrors.build` returns None when every trial has none of these: the simulation
then passes the truth to the sensors as before.
"""
from __future__ import annotations

import numpy as np

from .variation import TrialValues


def rotation_matrices(rotvec: np.ndarray) -> np.ndarray:
    """(B, 3, 3) rotation matrices of (B, 3) rotation vectors [rad] (exactly I for a zero vector)."""
    rv = np.asarray(rotvec, dtype=float)
    th = np.linalg.norm(rv, axis=1)
    k = rv / np.where(th > 0, th, 1.0)[:, None]
    K = np.zeros((rv.shape[0], 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(th)[:, None, None], (1.0 - np.cos(th))[:, None, None]
    return np.eye(3)[None] + s * K + c * (K @ K)


def _sensor_matrix(scale: np.ndarray, rotvec: np.ndarray):
    """diag(1 + s) R(m)^T (B, 3, 3), or None when every trial has s = 0 and m = 0."""
    if not (np.any(scale != 0.0) or np.any(rotvec != 0.0)):
        return None
    return (1.0 + scale)[:, :, None] * np.swapaxes(rotation_matrices(rotvec), 1, 2)


class SensorErrors:
    """Batched IMU errors (module docstring); each part None when off in every trial."""

    def __init__(self, B: int, gyro_matrix, accel_matrix, gyro_walk, accel_walk, vibration, k_thrust: float,
                 dt_s: float, noise):
        self.Mg, self.Ma = gyro_matrix, accel_matrix
        self.sg = None if gyro_walk is None else gyro_walk * np.sqrt(dt_s)      # (B, 1) per sample
        self.sa = None if accel_walk is None else accel_walk * np.sqrt(dt_s)
        self.vib, self.k_thrust, self.dt = vibration, float(k_thrust), float(dt_s)
        self.noise = noise
        self.w_g, self.w_a = np.zeros((B, 3)), np.zeros((B, 3))                 # bias walks
        self.phi = np.zeros(B)                                                  # vibration phase [rad]

    @classmethod
    def build(cls, values: TrialValues, k_thrust: float, dt_s: float, noise_factory) -> "SensorErrors | None":
        """None when no trial has any of these errors; ``noise_factory()`` gives the walk's stream."""
        col = values.column
        Mg = _sensor_matrix(col("sensors.gyro_scale_error"), col("sensors.gyro_misalignment_rad"))
        Ma = _sensor_matrix(col("sensors.accel_scale_error"), col("sensors.accel_misalignment_rad"))
        wg, wa = col("sensors.gyro_bias_walk_rad_s_sqrt_s"), col("sensors.accel_bias_walk_m_s2_sqrt_s")
        wg, wa = (wg if np.any(wg > 0) else None), (wa if np.any(wa > 0) else None)
        vib = col("sensors.accel_vibration_m_s2")
        vib = vib if np.any(vib > 0) else None
        if Mg is None and Ma is None and wg is None and wa is None and vib is None:
            return None
        noise = noise_factory() if (wg is not None or wa is not None) else None
        return cls(values.B, Mg, Ma, wg, wa, vib, k_thrust, dt_s, noise)

    def apply(self, omega_b_rad_s: np.ndarray, f_b_m_s2: np.ndarray, f_rotor_n: np.ndarray):
        """(gyro, accelerometer) inputs of the sensors for this sample, from the truth rates
        [rad/s], specific force [m/s^2] and rotor thrusts (B, N) [N]; advances the walks and
        the vibration phase by one IMU period."""
        w, f = omega_b_rad_s, f_b_m_s2
        if self.Mg is not None:
            w = np.einsum("bij,bj->bi", self.Mg, w)
        if self.Ma is not None:
            f = np.einsum("bij,bj->bi", self.Ma, f)
        if self.noise is not None:
            n = self.noise.standard_normal((self.w_g.shape[0], 6))
            w, f = w + self.w_g, f + self.w_a
            if self.sg is not None:
                self.w_g = self.w_g + self.sg * n[:, 0:3]
            if self.sa is not None:
                self.w_a = self.w_a + self.sa * n[:, 3:6]
        if self.vib is not None:
            A, ph = self.vib, self.phi
            f = f + np.stack([A[:, 0] * np.cos(ph), A[:, 1] * np.sin(ph), A[:, 2] * np.sin(ph)], axis=1)
            omega_rotor = np.sqrt(np.maximum(f_rotor_n, 0.0) / self.k_thrust).mean(axis=1)
            self.phi = np.mod(ph + omega_rotor * self.dt, 2.0 * np.pi)
        return w, f
