r"""Wind-velocity EKF of eq. (1), built on filterpy, with a batched twin for Monte Carlo.

State (NED, horizontal) and process::

    x = [v_w,x, v_w,y]^T                         wind velocity [m/s]
    x_k = x_{k-1} + w_k,  w_k ~ N(0, Q),  Q = q_c dt I      (random walk)

Measurement: eq. (1), ``a = a_thrust + (C_drag/m)(v_w - v)``, in one of two forms
(``measurement`` parameter; both assume v_w,z = 0 as the paper does):

``body_xy`` (default): the IMU's own a_x, a_y (body FRD). Thrust acts along -z_b only,
so ``a_thrust`` has no body x/y component and the wind estimate does not depend on
the thrust model -- a thrust fault does not leak into the wind estimate::

    z = f_b,xy                                     accelerometer x, y [m/s^2]
    h(x) = (C_drag/m) [R_nb^T ([x; 0] - v_n)]_xy
    H = (C_drag/m) (R_nb^T)[0:2, 0:2]              (depends on the attitude: an EKF)

``ned_command`` (eq. 1 with the thrust taken from the command): NED horizontal
acceleration with ``a_thrust = R_nb [0, 0, -T/m]`` and T the commanded thrust through
the nominal rotor lag. A thrust loss then looks like wind (about 1 m/s of wind
error for a 20 % loss at 25 deg of tilt)::

    z = (R_nb f_b)_xy,   h(x) = a_thrust,xy + (C_drag/m)(x - v_xy),   H = (C_drag/m) I

Noise ``R = sigma_a^2 I``.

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
MEASUREMENTS = ("body_xy", "ned_command")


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
    def step(self, dt_s: float, z: np.ndarray, h_offset: np.ndarray, H: np.ndarray) -> np.ndarray:
        """Predict over ``dt_s`` and update with one linear-in-state measurement.

        ``z`` (B, 2) measurement [m/s^2]; the model is ``h(x) = h_offset + H x`` with
        ``h_offset`` (B, 2) [m/s^2] and Jacobian ``H`` (B, 2, 2) [1/s]. Returns x (B, 2) [m/s].
        """
        dt = positive_dt(dt_s)
        B = self.batch_size
        z = batch_array(z, "z", B, (2,))
        off = batch_array(h_offset, "h_offset", B, (2,))
        H = batch_array(H, "H", B, (2, 2))
        Q = np.eye(2) * (self.q_c * dt)
        if self.backend == "filterpy":
            for i, kf in enumerate(self._kf):
                kf.Q = Q
                kf.predict()
                Hi, oi = H[i], off[i].reshape(2, 1)
                kf.update(z[i].reshape(2, 1), lambda x, Hi=Hi: Hi, lambda x, Hi=Hi, oi=oi: oi + Hi @ x)
            return self.x
        # vectorised twin of filterpy's predict() + update() (Joseph form), with the 2x2
        # products written out element by element (much cheaper than stacked matmuls)
        P = self._P + Q
        h00, h01, h10, h11 = H[:, 0, 0], H[:, 0, 1], H[:, 1, 0], H[:, 1, 1]
        p00, p01, p10, p11 = P[:, 0, 0], P[:, 0, 1], P[:, 1, 0], P[:, 1, 1]
        # PHT = P H^T
        a00 = p00 * h00 + p01 * h01
        a01 = p00 * h10 + p01 * h11
        a10 = p10 * h00 + p11 * h01
        a11 = p10 * h10 + p11 * h11
        r = self.R[0, 0]
        # S = H PHT + R, and its inverse
        s00 = h00 * a00 + h01 * a10 + r
        s01 = h00 * a01 + h01 * a11
        s10 = h10 * a00 + h11 * a10
        s11 = h10 * a01 + h11 * a11 + r
        det = s00 * s11 - s01 * s10
        i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
        # K = PHT S^-1
        k00 = a00 * i00 + a01 * i10
        k01 = a00 * i01 + a01 * i11
        k10 = a10 * i00 + a11 * i10
        k11 = a10 * i01 + a11 * i11
        x0, x1 = self._x[:, 0], self._x[:, 1]
        y0 = z[:, 0] - (off[:, 0] + h00 * x0 + h01 * x1)
        y1 = z[:, 1] - (off[:, 1] + h10 * x0 + h11 * x1)
        xn = np.empty_like(self._x)
        xn[:, 0] = x0 + k00 * y0 + k01 * y1
        xn[:, 1] = x1 + k10 * y0 + k11 * y1
        self._x = xn
        # Joseph form: (I - K H) P (I - K H)^T + K R K^T
        m00 = 1.0 - (k00 * h00 + k01 * h10)
        m01 = -(k00 * h01 + k01 * h11)
        m10 = -(k10 * h00 + k11 * h10)
        m11 = 1.0 - (k10 * h01 + k11 * h11)
        b00 = m00 * p00 + m01 * p10
        b01 = m00 * p01 + m01 * p11
        b10 = m10 * p00 + m11 * p10
        b11 = m10 * p01 + m11 * p11
        Pn = np.empty_like(P)
        Pn[:, 0, 0] = b00 * m00 + b01 * m01 + r * (k00 * k00 + k01 * k01)
        Pn[:, 0, 1] = b00 * m10 + b01 * m11 + r * (k00 * k10 + k01 * k11)
        Pn[:, 1, 0] = b10 * m00 + b11 * m01 + r * (k10 * k00 + k11 * k01)
        Pn[:, 1, 1] = b10 * m10 + b11 * m11 + r * (k10 * k10 + k11 * k11)
        self._P = Pn
        return self._x
