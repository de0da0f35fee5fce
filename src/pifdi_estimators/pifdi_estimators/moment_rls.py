r"""Online calibration of the wind-moment coefficients (recursive least squares).

Both wind-moment laws of eq. (2) have the form ``d_wind = C (.) phi`` with a per-axis
regressor ``phi`` (the air-relative wind components the law uses). In fault-free flight
the DOB sees ``d_total ~= C_true (.) phi``, so each axis is a scalar regression
``y = d_total,a``, ``h = phi_a``, estimated by RLS with forgetting factor lambda::

    k = P h / (lambda + h P h)
    C <- C + k (y - h C)
    P <- (P - k h P) / lambda

(time constant ``dt / (1 - lambda)``). The update is frozen while a fault is suspected
(the residual above ``freeze_fraction`` x threshold) and after a detection, so a fault is
not absorbed into the coefficients. ``std`` (sqrt P scaled by the innovation variance) is
the convergence figure reported on /diagnostics: an axis is *excited* once its P has
fallen below its initial value p0 (the data have told it something; with no regressor P
only grows, P <- P / lambda), and *converged* when, excited, its ``std`` is below a
fraction of its nominal coefficient after at least one forgetting time constant of
updates, 1 / (1 - lambda) samples (1000 without forgetting) (:meth:`convergence`).
"""
from __future__ import annotations

import numpy as np


class MomentCoefficientRLS:
    """Per-axis RLS of C_moment, batched: ``C`` (B, 3) [N s], ``P`` (B, 3)."""

    def __init__(self, batch_size: int, c_nominal_n_s, *, forgetting: float = 0.999, p0: float = 1e-2):
        if not 0.9 < forgetting <= 1.0:
            raise ValueError(f"RLS forgetting factor must be in (0.9, 1], got {forgetting}")
        self.B, self.lam, self.p0 = int(batch_size), float(forgetting), float(p0)
        self.c_nominal = np.broadcast_to(np.asarray(c_nominal_n_s, dtype=float), (self.B, 3)).copy()
        self.reset()

    def reset(self) -> None:
        self.C = self.c_nominal.copy()
        self.P = np.full((self.B, 3), self.p0)
        self.innov_var = np.full((self.B, 3), 1e-4)
        self.updates = np.zeros(self.B, dtype=int)

    def update(self, phi: np.ndarray, y: np.ndarray, enabled: np.ndarray) -> None:
        """One sample: regressor (B,3) [m/s], DOB output (B,3) [N m], enabled (B,) bool."""
        e = y - self.C * phi
        k = self.P * phi / (self.lam + phi * self.P * phi)
        en = enabled[:, None]
        self.C = np.where(en, self.C + k * e, self.C)
        self.P = np.where(en, (self.P - k * phi * self.P) / self.lam, self.P)
        self.innov_var = np.where(en, 0.999 * self.innov_var + 0.001 * e * e, self.innov_var)
        self.updates += enabled

    @property
    def std(self) -> np.ndarray:
        """Approximate 1-sigma uncertainty of C (B, 3) [N s]."""
        return np.sqrt(self.P * self.innov_var)

    def convergence(self, std_fraction: float) -> tuple[np.ndarray, np.ndarray]:
        """Per axis (B, 3) bool: (excited: P < p0, converged: excited, std < std_fraction x
        |C_nominal| and at least ``min_updates`` samples learnt)."""
        excited = self.P < self.p0
        enough = (self.updates >= self.min_updates)[:, None]
        return excited, excited & enough & (self.std < std_fraction * np.abs(self.c_nominal))

    @property
    def min_updates(self) -> int:
        """One forgetting time constant of samples, 1 / (1 - lambda); 1000 without forgetting."""
        return int(round(1.0 / (1.0 - self.lam))) if self.lam < 1.0 else 1000
