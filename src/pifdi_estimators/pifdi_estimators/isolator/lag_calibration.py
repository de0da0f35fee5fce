r"""Online rotor-lag calibration (``lag_calibration.online``): each motor's lag error, learnt.

The DOB (eq. 3) and the mixer's torque ``u_m`` use one nominal rotor time constant tau_m
(:class:`~pifdi_estimators.rotor.RotorLag`). A real rotor is slower or faster than that, and the
command reaches it some milliseconds late. To first order both are a delay ``delta_i`` [s] of
motor i's thrust behind the model's::

    f_true,i(t) ~= f_model,i(t - delta_i) ~= f_model,i - delta_i f_dot_model,i

so the DOB output carries, beside the wind and the fault, the moment
``-sum_i delta_i M[:, i] f_dot_model,i`` seen through its own Q-filter (``dob.tau_s``). In a
gust the controller moves the thrusts fast and this moment is what a lag error leaves in the
residual. Per vehicle, body FRD, with ``M`` the mixer (3, N) [m]::

    q_i      = Q[f_dot_model,i]                         the rate through the DOB's low-pass [N/s]
    H        = -M diag(q)                               (3, N) [N m / s]
    d_fault <- d_fault - H theta                        theta = delta (N,) [s]

``theta`` is a Kalman (recursive least-squares, no forgetting: a vehicle's lags are
constant) estimate with prior ``N(0, p0 I)``, ``p0 = lag_calibration.prior_sd_s ^ 2``, and
measurement noise ``R = lag_calibration.noise_n_m ^ 2`` per axis, updated axis by axis
where quiet (not suspected, the statistic below ``freeze_fraction`` x threshold or not armed,
airborne)::

    for each axis a, h = H[a, :]:
        k      = P h / (R + h^T P h)
        theta <- theta + k e_a           e_a = the residual of axis a less h^T (theta - theta_predicted)
        P     <- P - k h^T P

Its 1-sigma moment uncertainty at this sample, ``s_a = sqrt(h_a^T P h_a)`` [N m]
(:meth:`OnlineLagCalibration.sd_n_m`), is what the whitened test adds to each axis' noise with
``lag_calibration.widen`` (:mod:`.whitened`): wide before the lags are learnt, narrow after.

The first-order form holds for a lag error small against the time the thrusts take to move;
``theta`` is clipped to ``[-prior, +prior] x clip_sigmas`` so a regression on a poor stretch of
data cannot run away. Off (the default) it is absent (:class:`NoLagCalibration`: the residual
as it comes).
"""
from __future__ import annotations

import numpy as np

CLIP_SIGMAS = 4.0       # theta stays within this many prior standard deviations


class OnlineLagCalibration:
    """The learner of the module docstring, batch B, N motors. State: ``theta`` (B, N) [s],
    ``P`` (B, N, N) [s²], ``q`` (B, N) [N/s] the low-passed thrust rate, ``H`` (B, 3, N)."""

    def __init__(self, section, mixer, dob_tau_s: float, batch_size: int):
        self.M = np.asarray(mixer, dtype=float)                      # (3, N) [m]
        self.B, self.N = int(batch_size), self.M.shape[1]
        self.prior_sd_s = float(section.prior_sd_s)
        self.R = float(section.noise_n_m) ** 2
        self.freeze_fraction = float(section.freeze_fraction)
        self.tau_q = float(dob_tau_s)
        self.theta = np.zeros((self.B, self.N))
        self.P = np.broadcast_to(np.eye(self.N) * self.prior_sd_s ** 2, (self.B, self.N, self.N)).copy()
        self._limit = CLIP_SIGMAS * self.prior_sd_s
        self.q = np.zeros((self.B, self.N))
        self.H = np.zeros((self.B, 3, self.N))
        self._x_prev = None              # the last rate (B, N) [N/s] (the Q-filter's trapezoid)
        self._f_prev = None              # the last modelled thrusts (B, N) [N]
        self._alpha: dict[float, float] = {}
        self.learning = np.zeros(self.B, dtype=bool)

    def remove(self, dt_s: float, d_n_m, f_model_n) -> np.ndarray:
        """d (B,3) [N m] less the lag moment H theta, with H from this sample's modelled
        thrusts f_model (B, N) [N] (the isolator's rotor-lag model)."""
        if f_model_n is None:
            raise ValueError("lag_calibration.online needs the motor commands (f_cmd_n) in the isolator")
        f = np.asarray(f_model_n, dtype=float)
        x = np.zeros_like(f) if self._f_prev is None or dt_s <= 0 else (f - self._f_prev) / dt_s
        self._f_prev = f.copy()
        if self._x_prev is None:
            self.q = x.copy()
        else:
            a = self._alpha.get(dt_s)
            if a is None:
                a = self._alpha[dt_s] = float(np.exp(-dt_s / self.tau_q))
            self.q = a * self.q + (1.0 - a) * 0.5 * (x + self._x_prev)
        self._x_prev = x
        self.H = -self.M[None, :, :] * self.q[:, None, :]
        self._theta_pred = self.theta.copy()
        return d_n_m - np.einsum("ban,bn->ba", self.H, self.theta)

    def learn(self, d_fault_n_m, frozen, stat_n_m, threshold_n_m, armed, airborne=True) -> None:
        """Axis-by-axis updates on this sample's residual (B,3) [N m] (already net of the
        lag moment at the predicted theta), where quiet (module docstring)."""
        quiet = ((~np.asarray(frozen, dtype=bool)) & ((stat_n_m < self.freeze_fraction * threshold_n_m) | (not armed))
                 & airborne)
        self.learning = quiet
        if not quiet.any():
            return
        q = quiet[:, None]
        theta, P = self.theta, self.P
        for a in range(3):
            h = self.H[:, a, :]                                          # (B, N)
            Ph = np.einsum("bij,bj->bi", P, h)
            s = self.R + np.sum(h * Ph, axis=1)
            k = Ph / s[:, None]
            e = d_fault_n_m[:, a] - np.sum(h * (theta - self._theta_pred), axis=1)
            theta = np.where(q, theta + k * e[:, None], theta)
            P = np.where(q[:, :, None], P - k[:, :, None] * Ph[:, None, :], P)
        self.theta = np.clip(theta, -self._limit, self._limit)
        self.P = P

    def sd_n_m(self) -> np.ndarray:
        """s_a = sqrt(h_a^T P h_a) (B, 3) [N m]: the lag moment's 1-sigma uncertainty now."""
        PH = np.einsum("bij,baj->bai", self.P, self.H)
        return np.sqrt(np.maximum(np.sum(self.H * PH, axis=2), 0.0))


class NoLagCalibration:
    """``lag_calibration.online`` false: the residual as it comes, nothing learnt."""

    def remove(self, dt_s, d_n_m, f_model_n):
        return d_n_m

    def learn(self, d_fault_n_m, frozen, stat_n_m, threshold_n_m, armed, airborne=True) -> None:
        """Nothing to learn."""


def make_lag_calibration(section, mixer, dob_tau_s: float, batch_size: int):
    """The lag calibration of the ``lag_calibration`` section (a null object when off)."""
    if not section.online:
        return NoLagCalibration()
    return OnlineLagCalibration(section, mixer, dob_tau_s, batch_size)
