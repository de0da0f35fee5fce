r"""Disturbance observer of eq. (3) on the rotational dynamics.

Nominal model ``J_n omega_dot + omega x J_n omega = u_m + d``, so the lumped disturbance
(wind moment + fault moment + model error) is estimated through a low-pass Q(s)::

    d_total = Q(s) [ J_n s omega + omega x J_n omega - u_m ],    Q(s) = 1 / (tau_q s + 1)

The gyro is never differentiated raw: with ``p = J_n omega``, ``Q(s) s p = (p - Q(s) p)/tau_q``,
so only low-passed signals appear::

    d_total = (p - LPF[p]) / tau_q  -  LPF[u_m - omega x J_n omega]

Each LPF is discretised per sample as ``y_k = alpha y_{k-1} + (1 - alpha)(x_k + x_{k-1})/2``
with ``alpha = exp(-dt/tau_q)``; averaging the input makes the discrete lag equal to
tau_q to O(dt^2), so a step disturbance is recovered as ``1 - exp(-t/tau_q)``.
``u_m`` is the torque that the commanded, clipped motor thrusts produce through the
nominal rotor lag (:class:`pifdi_estimators.rotor.RotorLag`), in body FRD [N m].
"""
from __future__ import annotations

import numpy as np

from ._checks import batch_array, positive_dt
from .frames import cross


class DisturbanceObserver:
    """Batched DOB. ``d_total`` (B, 3) body FRD [N m] after each :meth:`step`."""

    def __init__(self, batch_size: int, inertia_kg_m2: np.ndarray, tau_s: float = 0.02):
        if not np.isfinite(tau_s) or tau_s <= 0:
            raise ValueError(f"DOB: Q-filter time constant must be > 0 s, got {tau_s}")
        J = np.asarray(inertia_kg_m2, dtype=float)
        if J.shape != (3, 3):
            raise ValueError(f"DOB: inertia must be 3x3, got {J.shape}")
        self.batch_size, self.J_n, self.tau_s = int(batch_size), J, float(tau_s)
        d = np.diag(J)
        # diagonal J_n: "w @ J_n.T" is one product per axis (the other terms are exact zeros)
        self._J_diag = d.copy() if np.array_equal(J, np.diag(d)) else None
        self._alpha: dict[float, float] = {}
        self.reset()

    def reset(self) -> None:
        self._yp = self._yu = self._p_prev = self._u_prev = None
        self.d_total = np.zeros((self.batch_size, 3))

    def step(self, dt_s: float, omega_b_rad_s: np.ndarray, u_m_n_m: np.ndarray) -> np.ndarray:
        """One sample: gyro rate (B, 3) [rad/s] and modelled control torque (B, 3) [N m]."""
        B = self.batch_size
        w = batch_array(omega_b_rad_s, "omega_b_rad_s", B, (3,))
        u = batch_array(u_m_n_m, "u_m_n_m", B, (3,))
        p = w * self._J_diag if self._J_diag is not None else w @ self.J_n.T
        u_eff = u - cross(w, p)
        if self._yp is None:  # start in steady state: d = -(u - w x Jw)
            self._yp, self._yu = p.copy(), u_eff.copy()
        else:
            alpha = self._alpha.get(dt_s)
            if alpha is None:
                alpha = self._alpha[dt_s] = np.exp(-positive_dt(dt_s) / self.tau_s)
            self._yp = alpha * self._yp + (1 - alpha) * 0.5 * (p + self._p_prev)
            self._yu = alpha * self._yu + (1 - alpha) * 0.5 * (u_eff + self._u_prev)
        self._p_prev, self._u_prev = p, u_eff
        self.d_total = (p - self._yp) / self.tau_s - self._yu
        return self.d_total
