r"""6-DOF multirotor rigid-body dynamics with rotor lag, integrated by fixed-step RK4.

State (batched, leading axis B), world NED, body FRD, SI units::

    p_n_m (B,3)      position NED [m]
    v_n_m_s (B,3)    velocity NED [m/s]
    q_nb (B,4)       attitude quaternion body->NED, scalar first
    omega_b_rad_s (B,3)  body rates FRD [rad/s]
    f_n (B,N)        thrust produced by each rotor before faults [N]

Equations::

    f_eff   = max(0, s * f + b)            fault: loss s = 1 - fraction, bias b [N]
    m v_dot = m g e_z + R(q) [0, 0, -sum f_eff] + C_drag (v_wind - v)            (eq. 1)
    J omega_dot = M f_eff + d_wind(v_wind - v, R) - omega x J omega              (eq. 2, 5)
    q_dot   = 1/2 q (x) [0, omega]
    f_dot   = (f_cmd - f) / tau_m           first-order rotor lag

Commands, wind velocity and fault are held constant over one step (zero-order hold).
The quaternion is renormalised after each step.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pifdi_estimators.airframe import Airframe
from pifdi_estimators.frames import cross, quat_mul, quat_normalize, quat_to_rotmat
from pifdi_estimators.wind_moment import wind_moment


class PlantState:
    """Named views into the packed state array ``x`` (B, 13 + N)."""

    __slots__ = ("x",)

    def __init__(self, x: np.ndarray):
        self.x = x

    p_n_m = property(lambda self: self.x[:, 0:3])
    v_n_m_s = property(lambda self: self.x[:, 3:6])
    q_nb = property(lambda self: self.x[:, 6:10])
    omega_b_rad_s = property(lambda self: self.x[:, 10:13])
    f_n = property(lambda self: self.x[:, 13:])

    def copy(self) -> "PlantState":
        return PlantState(self.x.copy())


class MultirotorPlant:
    """Truth plant. Build it from the *truth* airframe (``build_airframe(p, truth=True)``)."""

    def __init__(self, airframe: Airframe, batch_size: int = 1):
        self.af = airframe
        self.B = int(batch_size)
        self.J = airframe.inertia_kg_m2
        self.J_inv = np.linalg.inv(self.J)
        self.g = np.array([0.0, 0.0, airframe.gravity_m_s2])
        self.state = self.hover_state()
        # constants of the hot path
        from pifdi_estimators.frames import _KC, _KQ, _KR
        self._KR = _KR
        self._KZ = _KR.reshape(16, 3, 3)[:, :, 2].copy()
        self._KQW = 0.5 * _KQ.reshape(4, 4, 4)[:, 1:, :].reshape(12, 4)
        self._KC = _KC
        self._thrust_moment = np.vstack([np.ones(airframe.n_motors), airframe.mixer]).T   # (N, 4)
        self._m_inv_neg = -1.0 / airframe.mass_kg
        self._cd_over_m = airframe.c_drag_n_s_m / airframe.mass_kg
        self._inv_tau = 1.0 / airframe.rotor_tau_s

    def hover_state(self, p_n_m=None) -> PlantState:
        B, N = self.B, self.af.n_motors
        x = np.zeros((B, 13 + N))
        if p_n_m is not None:
            x[:, 0:3] = np.asarray(p_n_m, float).reshape(B, 3)
        x[:, 6] = 1.0
        x[:, 13:] = self.af.hover_thrust_n
        return PlantState(x)

    # ------------------------------------------------------------------ model
    @staticmethod
    def effective_thrust(f_n, loss_scale, bias_n):
        """Thrust after faults; ``loss_scale=None`` means no fault active in the batch."""
        if loss_scale is None:
            return f_n
        return np.maximum(0.0, f_n * loss_scale + bias_n)

    def derivatives(self, x: np.ndarray, f_cmd_n, v_wind_n_m_s, loss_scale, bias_n) -> np.ndarray:
        """dx/dt (B, 13 + N) of the packed state (the equations of the module docstring).

        Written with precomputed bilinear tensors (see ``frames``) so a small batch costs
        a few dozen numpy calls: this function is the simulator's hot path.
        """
        af = self.af
        v, q, w, f = x[:, 3:6], x[:, 6:10], x[:, 10:13], x[:, 13:]
        f_eff = f if loss_scale is None else np.maximum(0.0, f * loss_scale + bias_n)
        v_rel = v_wind_n_m_s - v
        qq = (q[:, :, None] * q[:, None, :]).reshape(-1, 16)
        dx = np.empty_like(x)
        dx[:, 0:3] = v
        tq = f_eff @ self._thrust_moment                      # (B, 4): [T, tau_x, tau_y, tau_z]
        if af.wind_moment_law == "paper_eq2":
            z_b = qq @ self._KZ                                  # third column of R(q)
            tau_w = v_rel * af.c_moment_n_s
        else:
            R = (qq @ self._KR).reshape(-1, 3, 3)
            z_b = R[:, :, 2]
            tau_w = wind_moment(af.wind_moment_law, af.c_moment_n_s, v_rel, R)
        dx[:, 3:6] = z_b * (tq[:, 0:1] * self._m_inv_neg) + v_rel * self._cd_over_m + self.g
        Jw = w @ self.J.T
        gyro = ((w[:, :, None] * Jw[:, None, :]).reshape(-1, 9)) @ self._KC
        dx[:, 10:13] = (tq[:, 1:4] + tau_w - gyro) @ self.J_inv.T
        dx[:, 6:10] = ((q[:, :, None] * w[:, None, :]).reshape(-1, 12)) @ self._KQW
        dx[:, 13:] = (f_cmd_n - f) * self._inv_tau
        return dx

    def step(self, dt_s: float, f_cmd_n, v_wind_n_m_s, loss_scale=1.0, bias_n=0.0) -> PlantState:
        """Advance the state by ``dt_s`` with RK4; inputs held over the step."""
        x0 = self.state.x
        h = dt_s
        k1 = self.derivatives(x0, f_cmd_n, v_wind_n_m_s, loss_scale, bias_n)
        k2 = self.derivatives(x0 + (h / 2) * k1, f_cmd_n, v_wind_n_m_s, loss_scale, bias_n)
        k3 = self.derivatives(x0 + (h / 2) * k2, f_cmd_n, v_wind_n_m_s, loss_scale, bias_n)
        k4 = self.derivatives(x0 + h * k3, f_cmd_n, v_wind_n_m_s, loss_scale, bias_n)
        x1 = x0 + (h / 6) * (k1 + 2 * (k2 + k3) + k4)
        x1[:, 6:10] /= np.linalg.norm(x1[:, 6:10], axis=1, keepdims=True)
        self.state = PlantState(x1)
        return self.state

    def specific_force_b(self, s: PlantState, v_wind_n_m_s, loss_scale=1.0, bias_n=0.0) -> np.ndarray:
        """What an ideal accelerometer measures: (thrust + drag)/m in body FRD [m/s^2]."""
        af = self.af
        f_eff = self.effective_thrust(s.f_n, loss_scale, bias_n)
        R = quat_to_rotmat(s.q_nb)
        drag_n = af.c_drag_n_s_m * (v_wind_n_m_s - s.v_n_m_s)
        f_b = np.einsum("bji,bj->bi", R, drag_n) / af.mass_kg
        f_b[:, 2] -= f_eff.sum(axis=1) / af.mass_kg
        return f_b
