r"""The noise-scaled threshold (``noise_threshold.sigmas`` > 0): the threshold raised to k times the statistic's rms.

The residual floor of a real vehicle differs from one vehicle (or flight) to the next: IMU
noise, vibration, a controller that rings. A threshold calibrated on the worst of many
vehicles is far above the floor of most. Per vehicle, with the detector statistic
``stat = ||W d_fault||`` [N m] and the threshold ``thr`` of :mod:`.threshold`::

    thr'    = max(thr, k sigma)                      k = noise_threshold.sigmas [-]
    quiet   = not detected and (stat < freeze_fraction thr' or not armed)
    alpha_k = min(exp(-dt_k / tau), 1 - 1 / n_k)      tau = noise_threshold.time_constant_s [s]
    s2     <- alpha_k s2 + (1 - alpha_k) stat^2       where quiet; frozen elsewhere
    sigma   = sqrt(s2)

(``n_k`` the samples learnt so far: a growing-window mean at the start; ``freeze_fraction``
is the online trim's freeze level ``noise_threshold.freeze_fraction``). The detector compares
``stat`` with ``thr'``; ``thr`` is the floor, so a quiet vehicle keeps the calibrated
threshold and a noisy one gets k times its own rms. Learning stops while the statistic is
near the threshold and after a detection, so a fault does not raise its own threshold.
Off (``sigmas`` 0, the default) it is absent (:class:`NoNoiseThreshold`): ``thr`` as it comes.
"""
from __future__ import annotations

import numpy as np


class NoiseThreshold:
    """The threshold of the module docstring from the ``noise_threshold`` section, batch B.
    State: ``s2`` (B,) [N² m²] the mean square statistic, ``n`` (B,) samples learnt."""

    def __init__(self, noise_threshold, batch_size: int):
        self.k = float(noise_threshold.sigmas)
        self.tau_s = float(noise_threshold.time_constant_s)
        self.freeze_fraction = float(noise_threshold.freeze_fraction)
        self.B = int(batch_size)
        self.s2 = np.zeros(self.B)
        self.n = np.zeros(self.B)
        self._alpha: dict[float, float] = {}

    def at(self, threshold_n_m) -> np.ndarray:
        """thr' = max(thr, k sigma) (B,) [N m] for the threshold ``thr`` (B,) [N m] in force."""
        return np.maximum(threshold_n_m, self.k * np.sqrt(self.s2))

    def learn(self, dt_s: float, stat_n_m, detected, threshold_n_m, armed) -> None:
        """One update of s2 on the statistic (B,) [N m] where quiet (module docstring); the
        threshold ``threshold_n_m`` (B,) [N m] is thr' of this sample."""
        quiet, alpha, s = self._weights(dt_s, stat_n_m, detected, threshold_n_m, armed)
        self.s2 = np.where(quiet, alpha * self.s2 + (1.0 - alpha) * s * s, self.s2)

    def _weights(self, dt_s, stat_n_m, detected, threshold_n_m, armed):
        """(quiet (B,) bool, alpha (B,), stat (B,) [N m]) of this sample; counts the quiet samples."""
        quiet, alpha = quiet_weights(self, dt_s, stat_n_m, detected, threshold_n_m, armed)
        return quiet, alpha, np.asarray(stat_n_m, dtype=float)


def quiet_mask(frozen, stat_n_m, threshold_n_m, freeze_fraction: float, armed: bool) -> np.ndarray:
    """(B,) bool: may a learner learn from this sample? Not ``frozen`` (detected, or suspected
    by the direction test) and, once armed, the statistic below ``freeze_fraction`` x the
    threshold (before arming every unfrozen sample counts)::

        quiet = not frozen and (stat < freeze_fraction thr or not armed)
    """
    quiet = ~np.asarray(frozen, dtype=bool)
    if armed:
        quiet = quiet & (np.asarray(stat_n_m) < freeze_fraction * np.asarray(threshold_n_m))
    return quiet


def quiet_weights(learner, dt_s, stat_n_m, detected, threshold_n_m, armed):
    """The learning weights of an online mean square of this module's kind (``learner`` has
    ``freeze_fraction``, ``tau_s``, ``n`` (B,) and an ``_alpha`` cache): (quiet (B,) bool,
    alpha (B,)) of this sample, ``learner.n`` counting its quiet samples::

        quiet   = not detected and (stat < freeze_fraction thr or not armed)
        alpha_k = min(exp(-dt_k / tau), 1 - 1 / n_k)
    """
    quiet = quiet_mask(detected, stat_n_m, threshold_n_m, learner.freeze_fraction, armed)
    a = learner._alpha.get(dt_s)
    if a is None:
        a = learner._alpha[dt_s] = float(np.exp(-dt_s / learner.tau_s)) if dt_s > 0 else 1.0
    learner.n = np.where(quiet, learner.n + 1.0, learner.n)
    return quiet, np.minimum(a, 1.0 - 1.0 / np.maximum(learner.n, 1.0))


class NormalisedThreshold(NoiseThreshold):
    """The threshold ``normalised_threshold`` section: thr' = max(thr, mu + k sd), with mu and
    sd the statistic's online mean and standard deviation (module docstring of
    :func:`make_normalised_threshold`). State: ``s1`` (B,) [N m] the mean, ``s2`` (B,)
    [N² m²] the mean square, ``n`` (B,) samples learnt."""

    def __init__(self, normalised_threshold, batch_size: int):
        super().__init__(normalised_threshold, batch_size)
        self.s1 = np.zeros(self.B)

    def at(self, threshold_n_m) -> np.ndarray:
        """thr' = max(thr, mu + k sd) (B,) [N m] for the threshold ``thr`` (B,) [N m] in force."""
        sd = np.sqrt(np.maximum(self.s2 - self.s1 * self.s1, 0.0))
        return np.maximum(threshold_n_m, self.s1 + self.k * sd)

    def learn(self, dt_s: float, stat_n_m, detected, threshold_n_m, armed) -> None:
        """One update of the mean and the mean square where quiet (as :class:`NoiseThreshold`)."""
        quiet, alpha, s = self._weights(dt_s, stat_n_m, detected, threshold_n_m, armed)
        self.s1 = np.where(quiet, alpha * self.s1 + (1.0 - alpha) * s, self.s1)
        self.s2 = np.where(quiet, alpha * self.s2 + (1.0 - alpha) * s * s, self.s2)


class NoNoiseThreshold:
    """``noise_threshold.sigmas`` 0: the threshold unchanged."""

    def at(self, threshold_n_m):
        """thr (B,) [N m], unchanged."""
        return threshold_n_m

    def learn(self, dt_s, stat_n_m, detected, threshold_n_m, armed) -> None:
        """Nothing to learn."""


def make_noise_threshold(noise_threshold, batch_size: int) -> NoiseThreshold | NoNoiseThreshold:
    """The noise-scaled threshold of the ``noise_threshold`` section: absent
    (:class:`NoNoiseThreshold`) when ``sigmas`` is 0."""
    if noise_threshold.sigmas <= 0:
        return NoNoiseThreshold()
    return NoiseThreshold(noise_threshold, batch_size)


def make_normalised_threshold(normalised_threshold, batch_size: int) -> NormalisedThreshold | NoNoiseThreshold:
    r"""The threshold of the ``normalised_threshold`` section (``sigmas`` > 0), else absent.

    ``k x rms`` counts the statistic's mean as noise: the norm of a zero-mean residual has a
    mean of its own (about 0.9 of its rms for three equal Gaussian axes), and a residual
    whose norm sits steadily at a level (what the trim left) gets a threshold k times that
    level. This one centres the statistic on its own mean::

        thr'  = max(thr, mu + k sd)                        k = normalised_threshold.sigmas [-]
        mu   <- alpha mu + (1 - alpha) stat                 where quiet, as NoiseThreshold
        s2   <- alpha s2 + (1 - alpha) stat^2               sd = sqrt(max(s2 - mu^2, 0))

    (time constant ``normalised_threshold.time_constant_s``, frozen above
    ``normalised_threshold.freeze_fraction`` thr' and after a detection). For three equal
    Gaussian axes of std s, mu = 1.60 s and sd = 0.67 s: ``k x rms`` of noise_threshold with
    k = 5 (8.7 s) is mu + 10.5 sd. Off (``sigmas`` 0, the default) it is absent."""
    if normalised_threshold.sigmas <= 0:
        return NoNoiseThreshold()
    return NormalisedThreshold(normalised_threshold, batch_size)
