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


class MomentTrimRLS:
    r"""Per-axis RLS of C_moment *and* a trim, batched (``calibration.learn_trim``).

    A real vehicle's fault-free DOB output is the wind moment with its own (unknown)
    coefficient plus a slowly changing offset (centre of gravity, rotor spread, what an IMU
    bias makes of the wind). One per-axis regression with two unknowns separates them, where
    :class:`MomentCoefficientRLS` alone would read the offset as a coefficient error, and an
    offset learnt alone would follow the gusts' moment. Per axis a, with
    ``h = [phi_a, 1]`` and ``theta_a = [C_a, b_a]``::

        e     = y - h^T theta
        k     = P h / (lambda + h^T P h)
        theta <- theta + k e
        P     <- (P - k h^T P) / lambda

    ``P_0 = diag(p0, p0_trim)``: the trim starts unknown (p0_trim large) and converges in
    the first samples, the coefficient from the nominal one. Attributes as
    :class:`MomentCoefficientRLS` (``C``, ``P`` of the coefficient, ``std``, ``updates``,
    :meth:`convergence`) plus ``trim_n_m`` (B, 3) [N m]; ``theta`` (B, 3, 2), ``P2`` (B, 3, 2, 2).
    """

    def __init__(self, batch_size: int, c_nominal_n_s, *, forgetting: float = 0.999, p0: float = 1e-2,
                 p0_trim: float = 1.0):
        if not 0.9 < forgetting <= 1.0:
            raise ValueError(f"RLS forgetting factor must be in (0.9, 1], got {forgetting}")
        self.B, self.lam, self.p0, self.p0_trim = int(batch_size), float(forgetting), float(p0), float(p0_trim)
        self.c_nominal = np.broadcast_to(np.asarray(c_nominal_n_s, dtype=float), (self.B, 3)).copy()
        self.reset()

    def reset(self) -> None:
        self.theta = np.zeros((self.B, 3, 2))
        self.theta[..., 0] = self.c_nominal
        self.P2 = np.zeros((self.B, 3, 2, 2))
        self.P2[..., 0, 0], self.P2[..., 1, 1] = self.p0, self.p0_trim
        self.innov_var = np.full((self.B, 3), 1e-4)
        self.updates = np.zeros(self.B, dtype=int)

    @property
    def C(self) -> np.ndarray:
        """The coefficients (B, 3) [N s]."""
        return self.theta[..., 0]

    @property
    def trim_n_m(self) -> np.ndarray:
        """The learnt trim (B, 3) body FRD [N m]."""
        return self.theta[..., 1]

    @property
    def P(self) -> np.ndarray:
        """The coefficients' variance (B, 3) (the (0, 0) element of each axis' P)."""
        return self.P2[..., 0, 0]

    def predict(self, phi: np.ndarray) -> np.ndarray:
        """C (.) phi + trim (B, 3) [N m] for the regressor phi (B, 3) [m/s]."""
        return self.theta[..., 0] * phi + self.theta[..., 1]

    def update(self, phi: np.ndarray, y: np.ndarray, enabled: np.ndarray) -> None:
        """One sample: regressor (B,3) [m/s], DOB output (B,3) [N m], enabled (B,) bool."""
        h = np.stack([phi, np.ones_like(phi)], axis=-1)                      # (B,3,2)
        e = y - np.einsum("bai,bai->ba", h, self.theta)
        Ph = np.einsum("baij,baj->bai", self.P2, h)
        k = Ph / (self.lam + np.einsum("bai,bai->ba", h, Ph))[..., None]
        P_new = (self.P2 - k[..., :, None] * Ph[..., None, :]) / self.lam   # P h h^T P is symmetric: (P h)(P h)^T
        en = np.asarray(enabled, dtype=bool)[:, None]
        self.theta = np.where(en[..., None], self.theta + k * e[..., None], self.theta)
        self.P2 = np.where(en[..., None, None], P_new, self.P2)
        self.innov_var = np.where(en, 0.999 * self.innov_var + 0.001 * e * e, self.innov_var)
        self.updates += np.asarray(enabled, dtype=bool)

    std = MomentCoefficientRLS.std
    convergence = MomentCoefficientRLS.convergence
    min_updates = MomentCoefficientRLS.min_updates
