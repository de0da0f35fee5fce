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
        self.last_wind_moment_n_m = np.zeros((self.B, 3))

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
        return np.maximum(0.0, f_n * loss_scale + bias_n)

    def derivatives(self, x: np.ndarray, f_cmd_n, v_wind_n_m_s, loss_scale, bias_n) -> np.ndarray:
        """dx/dt (B, 13 + N) of the packed state."""
        af = self.af
        v, q, w, f = x[:, 3:6], x[:, 6:10], x[:, 10:13], x[:, 13:]
        f_eff = np.maximum(0.0, f * loss_scale + bias_n)
        R = quat_to_rotmat(q)
        v_rel = v_wind_n_m_s - v
        dx = np.empty_like(x)
        dx[:, 0:3] = v
        dx[:, 3:6] = (R[:, :, 2] * (-f_eff.sum(axis=1, keepdims=True)) + af.c_drag_n_s_m * v_rel) / af.mass_kg + self.g
        tau_w = wind_moment(af.wind_moment_law, af.c_moment_n_s, v_rel, R)
        tau = f_eff @ af.mixer.T + tau_w - cross(w, w @ self.J.T)
        dx[:, 10:13] = tau @ self.J_inv.T
        dx[:, 6] = 0.0
        dx[:, 7:10] = w
        dx[:, 6:10] = 0.5 * quat_mul(q, dx[:, 6:10])
        dx[:, 13:] = (f_cmd_n - f) / af.rotor_tau_s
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
