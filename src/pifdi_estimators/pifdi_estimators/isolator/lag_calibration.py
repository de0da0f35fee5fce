r"""Online rotor-lag calibration (``lag_calibration.online``): each motor's time constant, learnt.

The DOB (eq. 3) and the mixer's torque ``u_m`` use one nominal rotor time constant
``tau_m = airframe.rotor_tau_s`` (:class:`~pifdi_estimators.rotor.RotorLag`). A real rotor is
slower or faster than that, and the command reaches it some milliseconds late (a delay acts
like extra lag). In a gust the controller moves the thrusts fast and the moment a lag error
leaves, ``M (f_true - f_model)``, is in the residual beside the wind and the fault. Each
motor's time constant is learnt as ``tau_i = tau_m + theta_i``: per vehicle, body FRD, with
``M`` the mixer (3, N) [m], ``u`` the commands held over each sample (as RotorLag)::

    a_i     = exp(-dt / tau_i)
    f_hat_i <- a_i f_hat_i + (1 - a_i) u_i                 the thrusts of the learnt lags [N]
    s_i     <- a_i s_i - (1 - a_i) f_hat_dot_i             their sensitivity d f_hat_i / d tau_i [N/s]
                                                           (tau s_dot + s = -f_dot, held over the sample)
    c        = Q[M (f_hat - f_model)]                      the lag moment, through the DOB's Q-filter [N m]
    H        = Q[M diag(s)]                                its Jacobian in theta (3, N) [N m/s]
    d_fault <- d_fault - c

(``Q`` the DOB's low-pass, ``dob.tau_s``, discretised as the DOB does it.) The model is exact
for first-order rotors, not a small-lag expansion: a rotor of 0.06 s against the model's 0.02 s
is followed. ``theta`` is an extended Kalman (recursive least-squares, no forgetting: a
vehicle's lags are constant) estimate with prior ``N(0, p0 I)``, ``p0 =
lag_calibration.prior_sd_s ^ 2``, and measurement noise ``R = lag_calibration.noise_n_m ^ 2``
per axis, updated axis by axis where quiet (not suspected, the statistic below
``freeze_fraction`` x threshold or not armed, airborne)::

    for each axis a, h = H[a, :]:
        k      = P h / (R + h^T P h)
        theta <- theta + k e_a           e_a = the residual of axis a less h^T (theta - theta at c)
        P     <- P - k h^T P

``R`` stands for everything in the residual the lags do not explain (noise, what is left of
the wind moment), per sample: the residual's samples are correlated over the DOB's and the
gusts' time constants, so it is several times the residual's rms. ``theta`` stays within
``[(0.2 - 1) tau_m, 4 prior_sd_s]`` (the learnt time constant above a fifth of the model's).
Its 1-sigma moment uncertainty at this sample, ``s_a = sqrt(h_a^T P h_a)`` [N m]
(:meth:`OnlineLagCalibration.sd_n_m`), is what the whitened test adds to each axis' noise with
``lag_calibration.widen`` (:mod:`.whitened`). Off (the default) it is absent
(:class:`NoLagCalibration`: the residual as it comes).
"""
from __future__ import annotations

import numpy as np

from .noise_threshold import quiet_mask

CLIP_SIGMAS = 4.0       # theta stays below this many prior standard deviations ...
MIN_TAU_FRACTION = 0.2  # ... and the learnt time constant above this fraction of the model's


class OnlineLagCalibration:
    """The learner of the module docstring, batch B, N motors. State: ``theta`` (B, N) [s] the
    lag errors, ``P`` (B, N, N) [s²]; ``f_hat`` (B, N) [N] the thrusts of the learnt lags, ``s``
    (B, N) [N/s] their sensitivity; ``c`` (B, 3) [N m] and ``H`` (B, 3, N) [N m/s] through the
    DOB's Q-filter."""

    online = True

    def __init__(self, section, mixer, rotor_tau_s: float, dob_tau_s: float, batch_size: int):
        self.M = np.asarray(mixer, dtype=float)                      # (3, N) [m]
        self.B, self.N = int(batch_size), self.M.shape[1]
        self.tau_m = float(rotor_tau_s)
        self.prior_sd_s = float(section.prior_sd_s)
        self.R = float(section.noise_n_m) ** 2
        self.freeze_fraction = float(section.freeze_fraction)
        self.tau_q = float(dob_tau_s)
        self.theta = np.zeros((self.B, self.N))
        self.P = np.broadcast_to(np.eye(self.N) * self.prior_sd_s ** 2, (self.B, self.N, self.N)).copy()
        self._lo = (MIN_TAU_FRACTION - 1.0) * self.tau_m              # theta's range [s]
        self._hi = CLIP_SIGMAS * self.prior_sd_s
        self.f_hat = self.s = self._u_prev = None
        self.c = np.zeros((self.B, 3))
        self.H = np.zeros((self.B, 3, self.N))
        self._x_prev = None              # the Q-filter's last inputs (moment difference, sensitivities)
        self._alpha_q: dict[float, float] = {}
        self.learning = np.zeros(self.B, dtype=bool)

    def remove(self, dt_s: float, d_n_m, f_model_n, f_cmd_n) -> np.ndarray:
        """d (B,3) [N m] less the lag moment c, from this sample's modelled thrusts f_model
        (B, N) [N] (the isolator's rotor-lag model) and the commands f_cmd (B, N) [N] issued at it."""
        if f_model_n is None:
            raise ValueError("lag_calibration.online needs the motor commands (f_cmd_n) in the isolator")
        u = np.asarray(f_cmd_n, dtype=float)
        if self.f_hat is None:                                          # steady state, as RotorLag starts
            self.f_hat, self.s = np.array(f_model_n, dtype=float), np.zeros_like(u)
        else:
            tau = self.tau_m + self.theta
            a = np.exp(-dt_s / tau)
            rate = (self._u_prev - self.f_hat) / tau                     # f_hat's rate over the sample [N/s]
            self.f_hat = a * self.f_hat + (1.0 - a) * self._u_prev
            self.s = a * self.s - (1.0 - a) * rate
        self._u_prev = u.copy()
        x_c = (self.f_hat - f_model_n) @ self.M.T                        # (B,3) [N m]
        x_h = self.M[None, :, :] * self.s[:, None, :]                    # (B,3,N) [N m/s]
        if self._x_prev is None:
            self.c, self.H = x_c, x_h
        else:
            aq = self._alpha_q.get(dt_s)
            if aq is None:
                aq = self._alpha_q[dt_s] = float(np.exp(-dt_s / self.tau_q))
            self.c = aq * self.c + (1.0 - aq) * 0.5 * (x_c + self._x_prev[0])
            self.H = aq * self.H + (1.0 - aq) * 0.5 * (x_h + self._x_prev[1])
        self._x_prev = (x_c, x_h)
        return d_n_m - self.c

    def learn(self, d_fault_n_m, frozen, stat_n_m, threshold_n_m, armed, airborne=True) -> None:
        """Axis-by-axis updates of theta on this sample's residual (B,3) [N m] (already net of
        the lag moment c), where quiet (module docstring)."""
        quiet = quiet_mask(frozen, stat_n_m, threshold_n_m, self.freeze_fraction, armed) & airborne
        self.learning = quiet
        if not quiet.any():
            return
        q = quiet[:, None]
        theta0 = self.theta
        theta, P = theta0, self.P
        for a in range(3):
            h = self.H[:, a, :]                                          # (B, N)
            Ph = np.einsum("bij,bj->bi", P, h)
            s = self.R + np.sum(h * Ph, axis=1)
            k = Ph / s[:, None]
            e = d_fault_n_m[:, a] - np.sum(h * (theta - theta0), axis=1)
            theta = np.where(q, theta + k * e[:, None], theta)
            P = np.where(q[:, :, None], P - k[:, :, None] * Ph[:, None, :], P)
        self.theta = np.clip(theta, self._lo, self._hi)
        self.P = P

    def summary(self, row: int = 0) -> dict:
        """What /diagnostics reports of vehicle ``row``: ``tau_s`` (N,) the learnt time constants,
        ``sd_s`` (N,) their 1-sigma, ``learnt`` (N,) bool (1-sigma below half the prior),
        ``at_limit`` (N,) bool (theta clipped at its range), ``learning`` (at the last sample)."""
        sd = np.sqrt(np.maximum(np.diagonal(self.P[row]), 0.0))
        th = self.theta[row]
        return {"tau_s": self.tau_m + th, "sd_s": sd, "learnt": sd < 0.5 * self.prior_sd_s,
                "at_limit": (th <= self._lo + 1e-12) | (th >= self._hi - 1e-12), "learning": bool(self.learning[row])}

    def sd_n_m(self) -> np.ndarray:
        """s_a = sqrt(h_a^T P h_a) (B, 3) [N m]: the lag moment's 1-sigma uncertainty now."""
        PH = np.einsum("bij,baj->bai", self.P, self.H)
        return np.sqrt(np.maximum(np.sum(self.H * PH, axis=2), 0.0))


class NoLagCalibration:
    """``lag_calibration.online`` false: the residual as it comes, nothing learnt."""

    online = False

    def remove(self, dt_s, d_n_m, f_model_n, f_cmd_n):
        return d_n_m

    def learn(self, d_fault_n_m, frozen, stat_n_m, threshold_n_m, armed, airborne=True) -> None:
        """Nothing to learn."""


def make_lag_calibration(section, mixer, rotor_tau_s: float, dob_tau_s: float, batch_size: int):
    """The lag calibration of the ``lag_calibration`` section (a null object when off)."""
    if not section.online:
        return NoLagCalibration()
    return OnlineLagCalibration(section, mixer, rotor_tau_s, dob_tau_s, batch_size)
