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

With a :class:`~pifdi_sim.plant.variation.TruthVariation` (per-trial imperfections) m,
C_drag, C_moment and tau_m are per trial (tau_m per motor), and a centre of gravity at
c = (c_x, c_y) from the rotors' centre adds the thrust's moment about it::

    tau += T (c_y, -c_x, 0),   T = sum f_eff

(the drag's moment about the displaced centre, -c x F_drag, mostly yaw, is left out: it
has the form of the wind moment, whose error C_moment's covers). Without one, every
constant is the airframe's scalar, as before.
"""
from __future__ import annotations

import numpy as np

from pifdi_estimators.airframe import Airframe
from pifdi_estimators.frames import quat_to_rotmat
from pifdi_estimators.wind_moment import wind_moment

_c = np.ascontiguousarray      # a BLAS operand in C order: the generic path's call, same numbers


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
    """Truth plant. Build it from the *truth* airframe (``pifdi_sim.plant.truth.truth_airframe(p)``)."""

    def __init__(self, airframe: Airframe, batch_size: int = 1, variation=None):
        self.af = airframe
        self.B = int(batch_size)
        self.J = airframe.inertia_kg_m2
        self.J_inv = np.linalg.inv(self.J)
        self.g = np.array([0.0, 0.0, airframe.gravity_m_s2])
        self.state = self.hover_state()
        # constants of the hot path
        from pifdi_estimators.frames import CROSS_TENSOR, QUAT_MUL_TENSOR, ROTMAT_TENSOR
        self._KR = ROTMAT_TENSOR
        self._KZ = ROTMAT_TENSOR.reshape(16, 3, 3)[:, :, 2].copy()
        self._KQW = 0.5 * QUAT_MUL_TENSOR.reshape(4, 4, 4)[:, 1:, :].reshape(12, 4)
        self._KC = CROSS_TENSOR
        self._thrust_moment = np.vstack([np.ones(airframe.n_motors), airframe.mixer]).T   # (N, 4)
        self._m_inv_neg = -1.0 / airframe.mass_kg
        self._cd_over_m = airframe.c_drag_n_s_m / airframe.mass_kg
        self._inv_tau = 1.0 / airframe.rotor_tau_s
        # component-major fast path of step() (see _derivatives_t): diagonal J and J^-1 make
        # "w @ J.T" one product per component, so they are applied as such (exact: the other
        # terms of the matmul are exact zeros)
        self._J_diag = self._diagonal(self.J)
        self._J_inv_diag = self._diagonal(self.J_inv)
        self._c_moment_col = np.asarray(airframe.c_moment_n_s, dtype=float).reshape(3, 1)
        self._g_col = self.g.reshape(3, 1)
        self._qq = self._qw = None                               # outer-product buffers (4, 4|3, B)
        self._fault_rows = None                                  # (scale, bias, their (N, B) copies)
        self._ROLL1, self._ROLL2 = np.array([1, 2, 0]), np.array([2, 0, 1])
        self._W_ROLL1, self._W_ROLL2 = 10 + self._ROLL1, 10 + self._ROLL2     # rows of omega in x.T
        if self._J_diag is not None:
            self._J_roll1, self._J_roll2 = self._J_diag[self._ROLL1], self._J_diag[self._ROLL2]
        # the same constants for derivatives() (batch-major) and specific_force_b()
        self._b_m_inv_neg, self._b_cd_over_m, self._b_inv_tau = self._m_inv_neg, self._cd_over_m, self._inv_tau
        self._b_c_moment = airframe.c_moment_n_s
        self._sf_mass, self._sf_c_drag = airframe.mass_kg, airframe.c_drag_n_s_m
        self._cog = self._cog_t = None                           # (B, 2), (2, B) centre of gravity x, y [m]
        if variation is not None:
            self._vary(variation)

    def _vary(self, var) -> None:
        """Per-trial constants from a TruthVariation, in both layouts (module docstring)."""
        m = np.asarray(var.mass_kg, dtype=float)
        self._m_inv_neg = -1.0 / m                               # (B,): a row of the (k, B) layout
        self._cd_over_m = var.c_drag_n_s_m / m
        self._c_moment_col = np.ascontiguousarray(var.c_moment_n_s.T)          # (3, B)
        self._inv_tau = np.ascontiguousarray((1.0 / var.rotor_tau_s).T)        # (N, B)
        self._b_m_inv_neg, self._b_cd_over_m = self._m_inv_neg[:, None], self._cd_over_m[:, None]
        self._b_inv_tau = 1.0 / var.rotor_tau_s
        self._b_c_moment = var.c_moment_n_s
        self._sf_mass, self._sf_c_drag = m[:, None], var.c_drag_n_s_m[:, None]
        if var.cog_offset_m is not None:
            self._cog = np.asarray(var.cog_offset_m, dtype=float)
            self._cog_t = np.ascontiguousarray(self._cog.T)

    @staticmethod
    def _rows(a, shape) -> np.ndarray:
        """An input of shape (B, n) (or broadcastable to it) as a contiguous (n, B) array."""
        if type(a) is not np.ndarray or a.shape != shape or a.dtype != np.float64:
            a = np.broadcast_to(np.asarray(a, dtype=float), shape)
        return a.T.copy()

    @staticmethod
    def _diagonal(M: np.ndarray):
        """(3, 1) diagonal of M if its off-diagonal entries are exactly zero, else None."""
        d = np.diag(M)
        return d.reshape(3, 1).copy() if np.array_equal(M, np.diag(d)) else None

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
        if self._cog is not None:                             # the thrust's moment about the centre of gravity
            tq[:, 1] += tq[:, 0] * self._cog[:, 1]
            tq[:, 2] -= tq[:, 0] * self._cog[:, 0]
        c = self._b_c_moment
        if af.wind_moment_law == "paper_eq2":
            z_b = qq @ self._KZ                                  # third column of R(q)
            tau_w = v_rel * c
        else:
            R = (qq @ self._KR).reshape(-1, 3, 3)
            z_b = R[:, :, 2]
            # wind_moment reads C per axis as c[0], c[1], c[2]: per trial, those are (B,) columns
            tau_w = wind_moment(af.wind_moment_law, c if c.ndim == 1 else c.T, v_rel, R)
        dx[:, 3:6] = z_b * (tq[:, 0:1] * self._b_m_inv_neg) + v_rel * self._b_cd_over_m + self.g
        Jw = w @ self.J.T
        gyro = ((w[:, :, None] * Jw[:, None, :]).reshape(-1, 9)) @ self._KC
        dx[:, 10:13] = (tq[:, 1:4] + tau_w - gyro) @ self.J_inv.T
        dx[:, 6:10] = ((q[:, :, None] * w[:, None, :]).reshape(-1, 12)) @ self._KQW
        dx[:, 13:] = (f_cmd_n - f) * self._b_inv_tau
        return dx

    def _derivatives_t(self, y: np.ndarray, f_cmd_t, wind_t, scale_t, bias_t) -> np.ndarray:
        """:meth:`derivatives` on the component-major state ``y`` = x.T (13 + N, B).

        The same arithmetic as :meth:`derivatives`, value for value: every elementwise
        operation is the same, and each contraction with a coefficient matrix is the same
        (B, K) @ (K, n) BLAS product, its left operand copied to C order first (``_c``): a
        Fortran-order operand makes a transposed BLAS call, which some kernels (OpenBLAS's
        AVX-512 small-matrix kernels) sum in another order, so the last bit differed
        (checked bit for bit in test_dynamics). Rows of ``y`` are contiguous (B,)
        vectors, so the outer products cost one call each instead of a broadcast with an
        inner loop of length 3 or 4. Paper eq. 2 wind-moment law only.
        """
        v, q, w, f = y[3:6], y[6:10], y[10:13], y[13:]
        B = y.shape[1]
        if self._qq is None or self._qq.shape[2] != B:
            self._qq, self._qw = np.empty((4, 4, B)), np.empty((4, 3, B))
        f_eff = f if scale_t is None else np.maximum(0.0, f * scale_t + bias_t)
        v_rel = wind_t - v
        dx = np.empty_like(y)
        dx[0:3] = v
        tq = (_c(f_eff.T) @ self._thrust_moment).T.copy()            # (4, B): [T, tau_x, tau_y, tau_z]
        if self._cog_t is not None:                                  # the thrust's moment about the centre of gravity
            tq[1] += tq[0] * self._cog_t[1]
            tq[2] -= tq[0] * self._cog_t[0]
        np.multiply(q[:, None, :], q[None, :, :], out=self._qq)
        z_b = (_c(self._qq.reshape(16, B).T) @ self._KZ).T.copy()    # third column of R(q)
        tq[0] *= self._m_inv_neg
        z_b *= tq[0]
        z_b += v_rel * self._cd_over_m
        np.add(z_b, self._g_col, out=dx[3:6])
        # omega x J omega, row c: w[c+1] Jw[c+2] - w[c+2] Jw[c+1] (indices mod 3); two non-zero
        # terms per component, so any summation order of the matmul gives these numbers
        w1, w2 = y[self._W_ROLL1], y[self._W_ROLL2]
        if self._J_diag is not None:                             # Jw = w * diag(J), rolled
            gyro = w1 * (w2 * self._J_roll2)
            gyro -= w2 * (w1 * self._J_roll1)
        else:
            Jw = (_c(w.T) @ self.J.T).T.copy()
            gyro = w1 * Jw[self._ROLL2]
            gyro -= w2 * Jw[self._ROLL1]
        m = tq[1:4]
        m += v_rel * self._c_moment_col                          # + tau_w
        m -= gyro
        if self._J_inv_diag is not None:
            np.multiply(m, self._J_inv_diag, out=dx[10:13])
        else:
            dx[10:13] = (_c(m.T) @ self.J_inv.T).T
        np.multiply(q[:, None, :], w[None, :, :], out=self._qw)
        dx[6:10] = (_c(self._qw.reshape(12, B).T) @ self._KQW).T
        np.subtract(f_cmd_t, f, out=dx[13:])
        dx[13:] *= self._inv_tau
        return dx

    def _step_t(self, h: float, f_cmd_n, v_wind_n_m_s, loss_scale, bias_n) -> PlantState:
        """RK4 step on the component-major state (same numbers as the generic path)."""
        B, N = self.B, self.af.n_motors
        x0 = self.state.x.T.copy()
        f_cmd_t = self._rows(f_cmd_n, (B, N))
        wind_t = self._rows(v_wind_n_m_s, (B, 3))
        if loss_scale is None:
            scale_t = bias_t = None
        else:
            c = self._fault_rows
            if (c is not None and c[0] is loss_scale and c[1] is bias_n and isinstance(loss_scale, np.ndarray)
                    and isinstance(bias_n, np.ndarray) and not loss_scale.flags.writeable
                    and not bias_n.flags.writeable):
                scale_t, bias_t = c[2], c[3]      # FaultSet hands out the same read-only arrays
            else:
                scale_t, bias_t = self._rows(loss_scale, (B, N)), self._rows(bias_n, (B, N))
                self._fault_rows = (loss_scale, bias_n, scale_t, bias_t)
        d = self._derivatives_t
        k1 = d(x0, f_cmd_t, wind_t, scale_t, bias_t)
        k2 = d(x0 + (h / 2) * k1, f_cmd_t, wind_t, scale_t, bias_t)
        k3 = d(x0 + (h / 2) * k2, f_cmd_t, wind_t, scale_t, bias_t)
        k4 = d(x0 + h * k3, f_cmd_t, wind_t, scale_t, bias_t)
        x1 = x0 + (h / 6) * (k1 + 2 * (k2 + k3) + k4)
        q = x1[6:10]
        # np.linalg.norm(q, axis=1) of the (B, 4) layout sums the squares in this order
        sq = q * q
        q /= np.sqrt(((sq[0] + sq[1]) + sq[2]) + sq[3])
        self.state = PlantState(np.ascontiguousarray(x1.T))
        return self.state

    def step(self, dt_s: float, f_cmd_n, v_wind_n_m_s, loss_scale=1.0, bias_n=0.0) -> PlantState:
        """Advance the state by ``dt_s`` with RK4; inputs held over the step."""
        if self.af.wind_moment_law == "paper_eq2":
            return self._step_t(dt_s, f_cmd_n, v_wind_n_m_s, loss_scale, bias_n)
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
        f_eff = self.effective_thrust(s.f_n, loss_scale, bias_n)
        R = quat_to_rotmat(s.q_nb)
        m = self._sf_mass                                        # scalar, or (B, 1) per trial
        drag_n = self._sf_c_drag * (v_wind_n_m_s - s.v_n_m_s)
        f_b = np.einsum("bji,bj->bi", R, drag_n) / m
        f_b[:, 2:3] -= f_eff.sum(axis=1, keepdims=True) / m
        return f_b
