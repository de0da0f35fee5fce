r"""Wind-velocity EKF of eq. (1), built on filterpy, with a batched twin for Monte Carlo.

State (NED; horizontal as in the paper, or 3-D with ``body_3d``) and process::

    x = [v_w,x, v_w,y (, v_w,z)]^T               wind velocity [m/s]
    x_k = x_{k-1} + w_k,  w_k ~ N(0, Q),  Q = dt diag(q_c, q_c (, q_c,z))   (random walk)

Measurement: eq. (1), ``a = a_thrust + (C_drag/m)(v_w - v)``, in one of two forms
(``measurement`` parameter; the first two assume v_w,z = 0 as the paper does):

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

``body_3d`` (beyond the paper, robust preset): all three IMU axes and a 3-D wind. The
paper's v_w,z = 0 is wrong in turbulence (the Dryden w component is about 1.3 m/s rms at
13 m/s mean wind), and at a tilt theta it leaks into the body x/y estimate as about
tan(theta) v_w,z. The z axis needs the thrust: ``T`` from the command through the nominal
rotor lag, so a thrust loss looks like an updraft along z_b. The vertical channel has
its own, lower bandwidth (``vertical_bandwidth_rad_s``) and can be frozen per vehicle
(its accelerometer row ignored, no process noise) while a fault is declared::

    z = f_b                                        accelerometer x, y, z [m/s^2]
    h(x) = (C_drag/m) R_nb^T (x - v_n) + [0, 0, -T/m]
    H = (C_drag/m) R_nb^T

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

from ._checks import batch_array, positive_dt

BACKENDS = ("filterpy", "vectorized")


def _lazy_logpdf(*args, **kwargs):
    """filterpy.stats.logpdf, imported on its first call (see :func:`_filterpy_ekf_class`)."""
    import filterpy.stats
    return filterpy.stats.logpdf(*args, **kwargs)


def _filterpy_ekf_class():
    """filterpy's ExtendedKalmanFilter, imported without scipy.stats.

    filterpy's package init imports all of filterpy, and each filter of ``filterpy.kalman`` binds
    ``logpdf`` from ``filterpy.stats``, which imports scipy.stats: 0.5-1 s of a node's
    start-up (the wind EKF node was the last of the graph to be ready), for a function that
    only the filters' ``log_likelihood`` properties call, which pifdi never reads. So while
    filterpy.kalman is imported, ``filterpy.stats`` is a module holding only a ``logpdf``
    that imports the real one when first called; the placeholder is then taken out again,
    so a later ``import filterpy.stats`` anywhere in the process gets the real module. When
    filterpy.stats (or filterpy.kalman) is already imported this is a plain import. Only
    the processes that build a filterpy EKF import filterpy at all (the DOB and isolator
    nodes, the simulator and the Monte Carlo's vectorized backend do not).
    """
    import sys
    if "filterpy.kalman" in sys.modules or "filterpy.stats" in sys.modules:
        from filterpy.kalman import ExtendedKalmanFilter
        return ExtendedKalmanFilter
    import types
    placeholder = types.ModuleType("filterpy.stats", "placeholder while filterpy.kalman is imported")
    placeholder.logpdf = _lazy_logpdf
    sys.modules["filterpy.stats"] = placeholder
    try:
        from filterpy.kalman import ExtendedKalmanFilter    # (filterpy's own init imports all of it)
    finally:
        if sys.modules.get("filterpy.stats") is placeholder:
            del sys.modules["filterpy.stats"]
        fp = sys.modules.get("filterpy")
        if fp is not None and getattr(fp, "stats", None) is placeholder:
            del fp.stats
    return ExtendedKalmanFilter
MEASUREMENTS = ("body_xy", "ned_command", "body_3d")
FROZEN_NOISE_M_S2 = 1.0e6      # accelerometer std given to a frozen row: the update ignores it [m/s^2]


def process_noise_for_bandwidth(bandwidth_rad_s: float, dt_s: float, accel_noise_m_s2: float,
                                h_gain: float) -> float:
    """Random-walk intensity q_c [(m/s)^2/s] that gives the requested EKF bandwidth."""
    g = 1.0 - np.exp(-bandwidth_rad_s * dt_s)
    q = g * g * accel_noise_m_s2 ** 2 / ((1.0 - g) * h_gain ** 2)
    return q / dt_s


class WindEKF:
    """Batched wind EKF. ``x`` (B, n) estimate [m/s], ``P`` (B, n, n) covariance [(m/s)^2].

    Parameters: ``c_drag_n_s_m`` and ``mass_kg`` (eq. 1); ``dt_nominal_s`` used to
    derive the process noise; ``bandwidth_rad_s``; ``accel_noise_m_s2`` (sigma_a);
    ``initial_std_m_s`` (P_0 = sigma_0^2 I); ``backend`` 'filterpy' or 'vectorized';
    ``dim`` n = 2 (horizontal, the paper) or 3 (with ``vertical_bandwidth_rad_s`` for z).
    """

    def __init__(self, batch_size: int, *, c_drag_n_s_m: float, mass_kg: float, dt_nominal_s: float,
                 bandwidth_rad_s: float = 15.0, accel_noise_m_s2: float = 0.05,
                 initial_std_m_s: float = 5.0, backend: str = "filterpy", dim: int = 2,
                 vertical_bandwidth_rad_s: float = 5.0):
        if backend not in BACKENDS:
            raise ValueError(f"unknown EKF backend {backend!r}; known: {list(BACKENDS)}")
        for name, val in (("c_drag_n_s_m", c_drag_n_s_m), ("mass_kg", mass_kg), ("dt_nominal_s", dt_nominal_s),
                          ("bandwidth_rad_s", bandwidth_rad_s), ("accel_noise_m_s2", accel_noise_m_s2),
                          ("initial_std_m_s", initial_std_m_s),
                          ("vertical_bandwidth_rad_s", vertical_bandwidth_rad_s)):
            if not np.isfinite(val) or val <= 0:
                raise ValueError(f"wind EKF: {name} must be finite and > 0, got {val}")
        if dim not in (2, 3):
            raise ValueError(f"wind EKF: dim must be 2 or 3, got {dim}")
        self.batch_size = int(batch_size)
        self.dim = int(dim)
        self.backend = backend
        self.H_gain = c_drag_n_s_m / mass_kg               # C_drag/m [1/s]
        self.mass_kg = mass_kg
        self.q_c = process_noise_for_bandwidth(bandwidth_rad_s, dt_nominal_s, accel_noise_m_s2, self.H_gain)
        self.q_c_vertical = process_noise_for_bandwidth(vertical_bandwidth_rad_s, dt_nominal_s, accel_noise_m_s2,
                                                        self.H_gain)
        self.q_diag = np.array([self.q_c, self.q_c, self.q_c_vertical][:self.dim])
        self.R = np.eye(self.dim) * accel_noise_m_s2 ** 2
        self.initial_std_m_s = initial_std_m_s
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        B, n = self.batch_size, self.dim
        P0 = np.eye(n) * self.initial_std_m_s ** 2
        if self.backend == "filterpy":
            # imported here, and without scipy.stats (_filterpy_ekf_class)
            ExtendedKalmanFilter = _filterpy_ekf_class()
            self._kf = []
            for _ in range(B):
                kf = ExtendedKalmanFilter(dim_x=n, dim_z=n)
                kf.x = np.zeros((n, 1))
                kf.P = P0.copy()
                kf.F = np.eye(n)
                kf.R = self.R.copy()
                self._kf.append(kf)
        else:
            self._x = np.zeros((B, n))
            if n == 2:   # component-major (2, 2, B): see _step_2d
                self._Pt = np.broadcast_to(P0[:, :, None], (n, n, B)).copy()
            else:
                self._P = np.broadcast_to(P0, (B, n, n)).copy()
        self._Q2: dict[float, np.ndarray] = {}

    def set_state(self, x_n_m_s: np.ndarray) -> None:
        """Overwrite the estimate (B, n) [m/s], e.g. from the first measurement."""
        n = self.dim
        x = batch_array(x_n_m_s, "x_n_m_s", self.batch_size, (n,))
        if self.backend == "filterpy":
            for i, kf in enumerate(self._kf):
                kf.x = x[i].reshape(n, 1).copy()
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
        if self.dim == 2:
            return np.ascontiguousarray(np.moveaxis(self._Pt, 2, 0))
        return self._P

    # ------------------------------------------------------------------ step
    def step(self, dt_s: float, z: np.ndarray, h_offset: np.ndarray, H: np.ndarray,
             freeze_vertical: np.ndarray | None = None) -> np.ndarray:
        """Predict over ``dt_s`` and update with one linear-in-state measurement.

        ``z`` (B, n) measurement [m/s^2]; the model is ``h(x) = h_offset + H x`` with
        ``h_offset`` (B, n) [m/s^2] and Jacobian ``H`` (B, n, n) [1/s]. With n = 3,
        ``freeze_vertical`` (B,) bool holds v_w,z of the flagged vehicles: no process noise
        on z and the accelerometer z row ignored, so v_w,z moves only through its
        correlation with the horizontal channels. Returns x (B, n) [m/s].
        """
        dt = positive_dt(dt_s)
        B, n = self.batch_size, self.dim
        z = batch_array(z, "z", B, (n,))
        off = batch_array(h_offset, "h_offset", B, (n,))
        H = batch_array(H, "H", B, (n, n))
        if n == 3:
            return self._step_3d(dt, z, off, H, freeze_vertical)
        Q = np.eye(2) * (self.q_c * dt)
        if self.backend == "filterpy":
            for i, kf in enumerate(self._kf):
                kf.Q = Q
                kf.predict()
                Hi, oi = H[i], off[i].reshape(2, 1)
                kf.update(z[i].reshape(2, 1), lambda x, Hi=Hi: Hi, lambda x, Hi=Hi, oi=oi: oi + Hi @ x)
            return self.x
        # vectorised twin of filterpy's predict() + update() (Joseph form)
        self._x = self._step_2d(dt, z.T, off.T, np.transpose(H, (1, 2, 0))).T.copy()
        return self._x

    def step_2d_t(self, dt_s: float, z_t, off_t, H_t) -> np.ndarray:
        """:meth:`step` of the 2-D vectorised filter on component-major inputs (``z_t``,
        ``off_t`` (2, B), ``H_t`` (2, 2, B)), which the caller has checked; returns the
        estimate as (2, B) (``x`` holds it as (B, 2))."""
        xn = self._step_2d(positive_dt(dt_s), z_t, off_t, H_t)
        self._x = xn.T.copy()
        return xn

    def _step_2d(self, dt: float, z_t, off_t, H_t) -> np.ndarray:
        """The 2-D vectorised step on component-major arrays: ``z_t``, ``off_t`` (2, B),
        ``H_t`` (2, 2, B) [i, j, b] = H_b[i, j]; returns the new estimate (2, B).

        The 2x2 products are written element by element, each entry the same sum of two
        products as filterpy's matrix expressions, as broadcasts over (2, 2, B) arrays
        whose inner loop runs over the batch (a few calls for each matrix product).
        """
        r = self.R[0, 0]
        q = self._Q2.get(dt)
        if q is None:
            q = self._Q2[dt] = (np.eye(2) * (self.q_c * dt))[:, :, None]
        P = self._Pt + q                                           # predict: P + Q

        def mul(X, Y):       # [i, j] = X[i, 0] Y[0, j] + X[i, 1] Y[1, j]  (X Y)
            return X[:, None, 0] * Y[None, 0, :] + X[:, None, 1] * Y[None, 1, :]

        def mul_t(X, Y):     # [i, j] = X[i, 0] Y[j, 0] + X[i, 1] Y[j, 1]  (X Y^T)
            return X[:, None, 0] * Y[None, :, 0] + X[:, None, 1] * Y[None, :, 1]

        A = mul_t(P, H_t)                                          # P H^T
        S = mul(H_t, A)                                            # H P H^T + R
        S[0, 0] += r
        S[1, 1] += r
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        Si = np.empty_like(S)
        Si[0, 0], Si[1, 1] = S[1, 1], S[0, 0]
        np.negative(S[0, 1], out=Si[0, 1])
        np.negative(S[1, 0], out=Si[1, 0])
        Si /= det
        K = mul(A, Si)                                             # P H^T S^-1
        x = self._x.T
        y = z_t - ((off_t + H_t[:, 0] * x[0]) + H_t[:, 1] * x[1])
        xn = (x + K[:, 0] * y[0]) + K[:, 1] * y[1]
        # Joseph form: (I - K H) P (I - K H)^T + K R K^T
        M = mul(K, H_t)
        M[0, 0] = 1.0 - M[0, 0]
        M[1, 1] = 1.0 - M[1, 1]
        np.negative(M[0, 1], out=M[0, 1])
        np.negative(M[1, 0], out=M[1, 0])
        self._Pt = mul_t(mul(M, P), M) + r * mul_t(K, K)
        return xn

    def _step_3d(self, dt, z, off, H, freeze_vertical):
        """3-D step: filterpy per vehicle, or the same equations on stacked (B, 3, 3) arrays."""
        B = self.batch_size
        frozen = np.zeros(B, dtype=bool) if freeze_vertical is None else np.asarray(freeze_vertical, bool).reshape(B)
        q = np.broadcast_to(self.q_diag * dt, (B, 3)).copy()
        q[frozen, 2] = 0.0
        r = np.broadcast_to(np.diag(self.R), (B, 3)).copy()
        r[frozen, 2] = FROZEN_NOISE_M_S2 ** 2
        if self.backend == "filterpy":
            for i, kf in enumerate(self._kf):
                kf.Q = np.diag(q[i])
                kf.R = np.diag(r[i])
                kf.predict()
                Hi, oi = H[i], off[i].reshape(3, 1)
                kf.update(z[i].reshape(3, 1), lambda x, Hi=Hi: Hi, lambda x, Hi=Hi, oi=oi: oi + Hi @ x)
            return self.x
        eye = np.eye(3)
        P = self._P + q[:, :, None] * eye
        R = r[:, :, None] * eye
        HT = np.swapaxes(H, 1, 2)
        PHT = P @ HT
        S = H @ PHT + R
        K = PHT @ np.linalg.inv(S)
        y = z - (off + (H @ self._x[:, :, None])[:, :, 0])
        self._x = self._x + (K @ y[:, :, None])[:, :, 0]
        M = eye - K @ H
        self._P = M @ P @ np.swapaxes(M, 1, 2) + K @ R @ np.swapaxes(K, 1, 2)
        return self._x
