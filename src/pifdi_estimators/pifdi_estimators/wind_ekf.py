r"""Wind-velocity EKF of eq. (1), built on filterpy, with a batched twin for Monte Carlo.

State and model (NED, horizontal)::

    x = [v_w,x, v_w,y]^T                         wind velocity [m/s]
    x_k = x_{k-1} + w_k,  w_k ~ N(0, Q),  Q = q_c dt I      (random walk)
    z_k = a_xy = (R_nb f_b)_xy                    measured horizontal acceleration [m/s^2]
    h(x) = a_thrust,xy + (C_drag / m) (x - v_xy)  eq. (1), a_thrust = R_nb [0, 0, -T/m]
    H = dh/dx = (C_drag / m) I
    R = sigma_a^2 I

The update is filterpy's ``ExtendedKalmanFilter.update`` (Joseph form). The vectorised
backend repeats the same equations on a (B, 2) state so that hundreds of trials step
together; a test shows both agree to 1e-9.

Tuning. ``q_c`` is derived from the requested closed-loop bandwidth ``omega_b``
[rad/s]: at steady state the filter is ``x_k = (1 - g) x_{k-1} + ...`` with
``g = K H``. Choosing ``g = 1 - exp(-omega_b dt)`` and solving the steady-state Riccati
equation of this scalar random walk gives ``q = g^2 sigma_a^2 / ((1 - g) H^2)`` per step,
so ``q_c = q / dt``. A bandwidth of 10-20 rad/s tracks gusts and Dryden turbulence (whose
break frequencies are below 2 rad/s at low altitude) with little lag.
"""
from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ._checks import batch_array, positive_dt

BACKENDS = ("filterpy", "vectorized")


def process_noise_for_bandwidth(bandwidth_rad_s: float, dt_s: float, accel_noise_m_s2: float,
                                h_gain: float) -> float:
    """Random-walk intensity q_c [(m/s)^2/s] that gives the requested EKF bandwidth."""
    g = 1.0 - np.exp(-bandwidth_rad_s * dt_s)
    q = g * g * accel_noise_m_s2 ** 2 / ((1.0 - g) * h_gain ** 2)
    return q / dt_s


class WindEKF:
    """Batched wind EKF. ``x`` (B, 2) estimate [m/s], ``P`` (B, 2, 2) covariance [(m/s)^2].

    Parameters: ``c_drag_n_s_m`` and ``mass_kg`` (eq. 1); ``dt_nominal_s`` used to
    derive the process noise; ``bandwidth_rad_s``; ``accel_noise_m_s2`` (sigma_a);
    ``initial_std_m_s`` (P_0 = sigma_0^2 I); ``backend`` 'filterpy' or 'vectorized'.
    """

    def __init__(self, batch_size: int, *, c_drag_n_s_m: float, mass_kg: float, dt_nominal_s: float,
                 bandwidth_rad_s: float = 15.0, accel_noise_m_s2: float = 0.05,
                 initial_std_m_s: float = 5.0, backend: str = "filterpy"):
        if backend not in BACKENDS:
            raise ValueError(f"unknown EKF backend {backend!r}; known: {list(BACKENDS)}")
        for name, val in (("c_drag_n_s_m", c_drag_n_s_m), ("mass_kg", mass_kg), ("dt_nominal_s", dt_nominal_s),
                          ("bandwidth_rad_s", bandwidth_rad_s), ("accel_noise_m_s2", accel_noise_m_s2),
                          ("initial_std_m_s", initial_std_m_s)):
            if not np.isfinite(val) or val <= 0:
                raise ValueError(f"wind EKF: {name} must be finite and > 0, got {val}")
        self.batch_size = int(batch_size)
        self.backend = backend
        self.H_gain = c_drag_n_s_m / mass_kg               # C_drag/m [1/s]
        self.mass_kg = mass_kg
        self.q_c = process_noise_for_bandwidth(bandwidth_rad_s, dt_nominal_s, accel_noise_m_s2, self.H_gain)
        self.R = np.eye(2) * accel_noise_m_s2 ** 2
        self.H = np.eye(2) * self.H_gain
        self.initial_std_m_s = initial_std_m_s
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        B = self.batch_size
        P0 = np.eye(2) * self.initial_std_m_s ** 2
        if self.backend == "filterpy":
            self._kf = []
            for _ in range(B):
                kf = ExtendedKalmanFilter(dim_x=2, dim_z=2)
                kf.x = np.zeros((2, 1))
                kf.P = P0.copy()
                kf.F = np.eye(2)
                kf.R = self.R.copy()
                self._kf.append(kf)
        else:
            self._x = np.zeros((B, 2))
            self._P = np.broadcast_to(P0, (B, 2, 2)).copy()

    def set_state(self, x_n_m_s: np.ndarray) -> None:
        """Overwrite the estimate (B, 2) [m/s], e.g. from the first measurement."""
        x = batch_array(x_n_m_s, "x_n_m_s", self.batch_size, (2,))
        if self.backend == "filterpy":
            for i, kf in enumerate(self._kf):
                kf.x = x[i].reshape(2, 1).copy()
        else:
            self._x = x.copy()

    @property
    def x(self) -> np.ndarray:
        if self.backend == "filterpy":
            return np.stack([kf.x[:, 0] for kf in self._kf])
        return self._x

    @property
    def P(self) -> np.ndarray:
        if self.backend == "filterpy":
            return np.stack([kf.P for kf in self._kf])
        return self._P

    # ------------------------------------------------------------------ step
    def step(self, dt_s: float, a_xy_meas: np.ndarray, a_thrust_xy: np.ndarray, v_xy: np.ndarray) -> np.ndarray:
        """Predict over ``dt_s`` and update with one sample; return x (B, 2) [m/s].

        ``a_xy_meas`` (B, 2) measured horizontal acceleration NED [m/s^2];
        ``a_thrust_xy`` (B, 2) thrust acceleration NED [m/s^2]; ``v_xy`` (B, 2) ground
        velocity NED [m/s].
        """
        dt = positive_dt(dt_s)
        B = self.batch_size
        z = batch_array(a_xy_meas, "a_xy_meas", B, (2,))
        a_t = batch_array(a_thrust_xy, "a_thrust_xy", B, (2,))
        v = batch_array(v_xy, "v_xy", B, (2,))
        Q = np.eye(2) * (self.q_c * dt)
        k = self.H_gain
        if self.backend == "filterpy":
            H = self.H
            for i, kf in enumerate(self._kf):
                kf.Q = Q
                kf.predict()
                hx_off = (a_t[i] - k * v[i]).reshape(2, 1)
                kf.update(z[i].reshape(2, 1), lambda x: H, lambda x, off=hx_off: off + k * x)
            return self.x
        # vectorised twin of filterpy's predict() + update() (Joseph form)
        P = self._P + Q
        hx = a_t + k * (self._x - v)
        S = k * k * P + self.R                         # H P H^T + R with H = k I
        SI = np.linalg.inv(S)
        K = k * np.einsum("bij,bjk->bik", P, SI)       # P H^T S^-1
        y = z - hx
        self._x = self._x + np.einsum("bij,bj->bi", K, y)
        I_KH = np.eye(2) - k * K
        self._P = (np.einsum("bij,bjk,blk->bil", I_KH, P, I_KH)
                   + np.einsum("bij,jk,blk->bil", K, self.R, K))
        return self._x
