r"""The whitened test (``whitened_test.sigmas`` > 0): each axis of the residual in units of its own noise.

The detector's statistic ``||W r||`` adds roll, pitch and yaw with fixed weights; a vehicle
whose noise is in one axis (yaw through a drag error, roll through vibration) has its
threshold set by that axis and loses sensitivity in the others. Per vehicle, body FRD, with
``r = d_fault`` (after the online trim), the threshold ``thr`` (B,) [N m] in force and the
weights ``w_a`` of ``detector.axis_weights``::

    v_a     <- alpha v_a + (1 - alpha) r_a^2           where quiet (as noise_threshold)
    sigma_a  = max(sqrt(v_a), thr / (k w_a))            the floor: the calibrated threshold
    z        = sqrt(sum_a r_a^2 / sigma_a^2)            ~ chi(3) for Gaussian noise [-]
    stat'    = z thr / k                                what the detector compares with thr [N m]

``k = whitened_test.sigmas``, ``alpha`` from ``whitened_test.time_constant_s`` (a
growing-window mean at the start), quiet = not detected and ``stat' < freeze_fraction thr``
(or not armed). ``stat' > thr`` is ``z > k``, a chi-square test of the whitened residual;
with every axis at its floor ``stat' = ||W r||`` (the test of today). Everything downstream
(debounce, CUSUM on stat / thr, the freezes, the saturation guard) sees ``stat'``. An axis
of weight 0 is left out. Off (``sigmas`` 0, the default) it is absent (None: the statistic
as it comes).
"""
from __future__ import annotations

import numpy as np

from .noise_threshold import quiet_weights


class WhitenedTest:
    """The statistic of the module docstring, batch B. State: ``v`` (B,3) [N² m²] the
    per-axis mean square, ``n`` (B,) samples learnt; ``sigma`` (B,3) [N m] of the last
    :meth:`statistic` (the direction test's noise)."""

    def __init__(self, whitened_test, axis_weights, batch_size: int):
        self.k = float(whitened_test.sigmas)
        self.tau_s = float(whitened_test.time_constant_s)
        self.freeze_fraction = float(whitened_test.freeze_fraction)
        self.set_weights(axis_weights)
        self.B = int(batch_size)
        self.v = np.zeros((self.B, 3))
        self.n = np.zeros(self.B)
        self._alpha: dict[float, float] = {}

    def set_weights(self, axis_weights) -> None:
        """The detector's axis weights w_a (3,) [-] of the floor (a live ``detector.axis_weights``)."""
        w = np.asarray(axis_weights, dtype=float)
        self._inv_w = np.where(w > 0, 1.0 / np.where(w > 0, w, 1.0), np.inf)   # 1 / w_a (inf: left out)

    def statistic(self, d_fault_n_m, threshold_n_m) -> np.ndarray:
        """stat' (B,) [N m] of the residual (B,3) [N m] against the threshold (B,) [N m]."""
        thr = np.asarray(threshold_n_m, dtype=float)
        self.sigma = sigma = np.maximum(np.sqrt(self.v), (thr / self.k)[:, None] * self._inv_w)
        z = np.sqrt(np.sum((d_fault_n_m / sigma) ** 2, axis=1))
        return z * thr / self.k

    def learn(self, dt_s: float, d_fault_n_m, stat_n_m, detected, threshold_n_m, armed) -> None:
        """One update of v on the residual (B,3) [N m] where quiet (module docstring)."""
        quiet, alpha = self._quiet_alpha(dt_s, stat_n_m, detected, threshold_n_m, armed)
        r = np.asarray(d_fault_n_m, dtype=float)
        self.v = np.where(quiet[:, None], alpha[:, None] * self.v + (1.0 - alpha[:, None]) * r * r, self.v)

    def learning_statistic(self, stat_n_m) -> np.ndarray:
        """The statistic (B,) [N m] whose freeze levels gate this test's own learning (its mean
        square, and the regressor mean of the model-aware test): the detector's statistic itself."""
        return stat_n_m

    def _quiet_alpha(self, dt_s, stat_n_m, detected, threshold_n_m, armed):
        """(quiet (B,) bool, alpha (B,)) of this sample, gated on :meth:`learning_statistic` of the
        detector's statistic ``stat_n_m``; counts the quiet samples."""
        return quiet_weights(self, dt_s, self.learning_statistic(stat_n_m), detected, threshold_n_m, armed)


class FullCovarianceTest(WhitenedTest):
    r"""``whitened_test.full_covariance``: the residual whitened by its online 3x3 mean square
    M (correlated axes: a gust on a drag error moves roll and pitch together), with the same
    floor. In the floor's units u = r k w / thr (u_a = 0 on an axis of weight 0)::

        M   <- alpha M + (1 - alpha) r r^T                 where quiet
        M_u  = M (.) s s^T,  s = k w / thr                  (u's mean square)
        M_u  = V diag(lambda) V^T,   z^2 = sum_j (V^T u)_j^2 / max(lambda_j, 1)

    so an eigen-direction below the floor keeps it (z = ||u||, stat' = ||W r||, at the floor)."""

    def __init__(self, whitened_test, axis_weights, batch_size: int):
        super().__init__(whitened_test, axis_weights, batch_size)
        self.M = np.zeros((self.B, 3, 3))

    def set_weights(self, axis_weights) -> None:
        super().set_weights(axis_weights)
        self._w = np.asarray(axis_weights, dtype=float)

    def statistic(self, d_fault_n_m, threshold_n_m) -> np.ndarray:
        thr = np.asarray(threshold_n_m, dtype=float)
        sc = (self.k / thr)[:, None] * self._w                       # (B,3) [1/(N m)]
        u = d_fault_n_m * sc
        lam, V = np.linalg.eigh(self.M * sc[:, :, None] * sc[:, None, :])
        proj = np.einsum("bji,bj->bi", V, u)                         # V^T u
        z = np.sqrt(np.sum(proj * proj / np.maximum(lam, 1.0), axis=1))
        return z * thr / self.k

    def learn(self, dt_s: float, d_fault_n_m, stat_n_m, detected, threshold_n_m, armed) -> None:
        quiet, alpha = self._quiet_alpha(dt_s, stat_n_m, detected, threshold_n_m, armed)
        r = np.asarray(d_fault_n_m, dtype=float)
        a = alpha[:, None, None]
        self.M = np.where(quiet[:, None, None], a * self.M + (1.0 - a) * r[:, :, None] * r[:, None, :], self.M)


class ModelAwareWhitenedTest(WhitenedTest):
    r"""``whitened_test.wind_moment_uncertainty`` > 0: the per-axis noise includes the wind-moment
    law's own uncertainty. The online RLS (``calibration.online``) knows how much it has learnt
    of each axis' coefficient. With ``u`` the law's relative 1-sigma error before anything is
    learnt and ``s_a`` the posterior standard deviation of the wind moment at this sample's
    regressor (``OnlineWindMoment.coefficient_sd_n_s``, prior u |C_nom,a|, the RLS's information
    and innovation variance, times the regressor's departure from its mean)::

        sigma_a = sqrt(max(v_a, floor_a^2) + s_a^2)

    A strong gust in a weak mean wind, before the coefficient is learnt (with
    ``calibration.min_airspeed_m_s`` nothing is learnt below that airspeed), widens the test by
    the moment the law may get wrong, instead of declaring it; once learnt the term is a small
    fraction of the noise. ``v_a`` still learns the residual only where quiet.

    With ``rotor_lag_uncertainty_s`` u_tau [s] the rotor model's lag is taken as uncertain by
    that much: a rotor slower or faster than the model leaves about u_tau times the modelled
    moment's rate, so ``s_lag = u_tau (M f_dot_model)_a`` [N m] is added the same way
    (``f_dot_model`` the rotor-lag model's thrust rate, :attr:`RotorLag.rate`).

    With ``lag_calibration.widen`` the learnt lags' posterior moment sd, ``sqrt(h_a^T P h_a)``
    (:meth:`~.lag_calibration.OnlineLagCalibration.sd_n_m`), is added the same way: the learnt
    counterpart of ``rotor_lag_uncertainty_s``, which narrows as the lags are learnt."""

    def __init__(self, whitened_test, axis_weights, batch_size: int, moment, lag=None, mixer=None,
                 lag_calibration=None):
        super().__init__(whitened_test, axis_weights, batch_size)
        self._var_noise = self._var = np.ones((self.B, 3))    # the last statistic's variances [N² m²]
        self.moment = moment
        self.u = float(whitened_test.wind_moment_uncertainty)
        self.phi_bar = None
        self.lag_u_s = float(whitened_test.rotor_lag_uncertainty_s)
        self.lag, self.M_t = lag, None if mixer is None else np.asarray(mixer, dtype=float).T
        # the model terms that are on, chosen here: the per-sample path tests no flag
        self._terms = (([self._wind_term] if self.u > 0 else []) + ([self._lag_term] if self.lag_u_s > 0 else [])
                       + ([lag_calibration.sd_n_m] if lag_calibration is not None else []))
        self._learners = [self._learn_phi_bar] if self.u > 0 else []

    def _wind_term(self) -> np.ndarray:
        """s_a (B,3) [N m] of the wind-moment law: sd_C |phi - phi_bar|."""
        phi = self.moment.phi
        if self.phi_bar is None:
            self.phi_bar = phi.copy()
        return self.moment.coefficient_sd_n_s(self.u) * np.abs(phi - self.phi_bar)

    def _lag_term(self) -> np.ndarray:
        """s_lag (B,3) [N m] = u_tau (M f_dot_model)_a (0 before the lag model's first step)."""
        rate = self.lag.rate
        return 0.0 if rate is None else self.lag_u_s * (rate @ self.M_t)

    def _learn_phi_bar(self, q, a) -> None:
        self.phi_bar = np.where(q, a * self.phi_bar + (1.0 - a) * self.moment.phi, self.phi_bar)

    def learn(self, dt_s: float, d_fault_n_m, stat_n_m, detected, threshold_n_m, armed) -> None:
        quiet, alpha = self._quiet_alpha(dt_s, stat_n_m, detected, threshold_n_m, armed)
        r = np.asarray(d_fault_n_m, dtype=float)
        a = alpha[:, None]
        q = quiet[:, None]
        self.v = np.where(q, a * self.v + (1.0 - a) * r * r, self.v)
        for learn in self._learners:
            learn(q, a)

    def statistic(self, d_fault_n_m, threshold_n_m) -> np.ndarray:
        thr = np.asarray(threshold_n_m, dtype=float)
        floor = (thr / self.k)[:, None] * self._inv_w
        var_noise = var = np.maximum(self.v, floor * floor)
        self._noise_only(d_fault_n_m, var, thr)
        for term in self._terms:
            s = term()
            var = var + s * s
        self._var_noise, self._var = var_noise, var
        self.sigma = sigma = np.sqrt(var)
        z = np.sqrt(np.sum((d_fault_n_m / sigma) ** 2, axis=1))
        return z * thr / self.k

    @property
    def noise_share(self) -> np.ndarray:
        """(B,) [-]: min over the axes of the noise's part of sigma_a^2 at the last statistic (1
        before it); computed on demand, for the steady-air direction test."""
        return np.min(self._var_noise / self._var, axis=1)

    def _noise_only(self, d_fault_n_m, var_noise, thr) -> None:
        """(:class:`NoiseGatedWhitenedTest` keeps the statistic over the noise alone.)"""


class NoiseGatedWhitenedTest(ModelAwareWhitenedTest):
    r"""``whitened_test.learn_on_noise_only``: the model-aware test whose own learners are
    gated by the residual over its noise alone. The widening makes the test blind to a step
    while a gust departs from the mean regressor; learning on the widened statistic then takes
    the step for noise (``v_a``) and for the regressor's mean (``phi_bar``, which narrows the
    widening back), and a 33 % loss under a 3.8 m/s gust in a calm wind faded from 0.21 to
    0.01 N m within 2.5 s, never declared. Here those two learn on::

        stat_noise = (thr / k) sqrt(sum_a r_a^2 / max(v_a, floor_a^2))

    (:meth:`learning_statistic`), the statistic with the model terms left out: a sample the
    noise cannot explain is not noise. The detector, and the online trim, still see the
    widened statistic (gating the trim too cost false alarms with drag and C_moment errors,
    docs/realistic.md)."""

    def _noise_only(self, d_fault_n_m, var_noise, thr) -> None:
        self.noise_stat_n_m = np.sqrt(np.sum(d_fault_n_m * d_fault_n_m / var_noise, axis=1)) * thr / self.k

    def learning_statistic(self, stat_n_m) -> np.ndarray:
        """stat_noise (B,) [N m] of the last :meth:`statistic` (class docstring)."""
        return self.noise_stat_n_m


def make_whitened_test(whitened_test, axis_weights, batch_size: int, moment=None, lag=None,
                       mixer=None, lag_calibration=None) -> WhitenedTest | None:
    """The whitened test of the ``whitened_test`` section, or None when ``sigmas`` is 0;
    ``moment`` the stage's wind-moment correction (the RLS, for ``wind_moment_uncertainty``),
    ``lag`` its rotor-lag model and ``mixer`` (3, N) [m] (for ``rotor_lag_uncertainty_s``),
    ``lag_calibration`` the online lag learner whose uncertainty widens the test (or None)."""
    if whitened_test.sigmas <= 0:
        return None
    if (whitened_test.wind_moment_uncertainty > 0 or whitened_test.rotor_lag_uncertainty_s > 0
            or lag_calibration is not None):
        test = NoiseGatedWhitenedTest if whitened_test.learn_on_noise_only else ModelAwareWhitenedTest
        return test(whitened_test, axis_weights, batch_size, moment, lag, mixer, lag_calibration)
    test = FullCovarianceTest if whitened_test.full_covariance else WhitenedTest
    return test(whitened_test, axis_weights, batch_size)
