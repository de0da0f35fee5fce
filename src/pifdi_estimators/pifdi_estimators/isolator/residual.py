r"""The fault residual of eq. 4 less the trim, its optional online wind-moment calibration, its low-pass.

Eq. 4, body FRD [N m]::

    d_fault = d_total - d_wind

with ``d_total`` the DOB output (eq. 3) and ``d_wind`` the wind moment (eq. 2). A real
vehicle has a trim, a constant moment of fault-free flight (centre-of-gravity offset, rotor
spread) that no wind explains; ``trim.moment_n_m`` (body FRD [N m]) is taken off the DOB
output first (:class:`ConstantTrim`)::

    d_total <- d_total - trim                 (so d_fault = d_total - d_wind - trim)

and everything downstream (the norm, eq. 6, eq. 7, the detector, the online C_moment's
regression below) sees the trimmed moment. A zero trim is absent (:class:`NoTrim`: the DOB
output as it comes). Both
wind-moment laws have the form ``d_wind = C (.) phi``, a per-axis regressor ``phi`` [m/s]
times ``C_moment`` [N s]. With ``calibration.online`` (:class:`OnlineWindMoment`) the
nominal coefficients are replaced by an RLS estimate learnt in fault-free flight
(:class:`~pifdi_estimators.moment_rls.MomentCoefficientRLS`)::

    phi_a = d_wind,a / C_nominal,a        (0 on an axis with C_nominal,a = 0)
    d_wind <- C_rls (.) phi

and with ``calibration.learn_trim`` the RLS has two unknowns per axis, the coefficient and a
trim b (:class:`~pifdi_estimators.moment_rls.MomentTrimRLS`, regressor ``[phi_a, 1]``)::

    d_wind <- C_rls (.) phi + b_rls

so a vehicle's slowly changing offset is learnt beside the coefficient instead of being read
as a coefficient error. The RLS learns only while nothing is suspected: not detected, and the detector
statistic below ``calibration.freeze_fraction`` x threshold (or the detector not armed
yet), and airborne (with the airborne gate, :mod:`.airborne`: nothing is learnt on the
ground); the detector arms ``calibration.warmup_s`` later. Without it
(:class:`NominalWindMoment`) ``d_wind`` is used as it comes.

Before a detection the scores (eq. 6) use the residual low-passed with the time constant
``tau = isolation.smoothing_s`` [s] (:class:`ExponentialSmoother`)::

    alpha_k  = exp(-dt_k / tau)
    r_smooth = alpha_k r_smooth + (1 - alpha_k) d_fault       (r_smooth = d_fault at the first sample)

``tau <= 0``: no low-pass (:class:`Unsmoothed`, ``r_smooth = d_fault``).
"""
from __future__ import annotations

import numpy as np

from ..moment_rls import MomentCoefficientRLS, MomentTrimRLS
from .noise_threshold import quiet_mask


class NoTrim:
    """``trim.moment_n_m`` all zero: no trim."""

    moment_n_m = None

    def remove(self, d_total_n_m: np.ndarray) -> np.ndarray:
        """d_total (B,3) [N m], unchanged."""
        return d_total_n_m


class ConstantTrim:
    """The vehicle's constant trim ``moment_n_m`` (3,) body FRD [N m] (module docstring)."""

    def __init__(self, moment_n_m):
        self.moment_n_m = np.asarray(moment_n_m, dtype=float).reshape(3)

    def remove(self, d_total_n_m: np.ndarray) -> np.ndarray:
        """d_total - trim (B,3) [N m]."""
        return d_total_n_m - self.moment_n_m


def make_trim(trim):
    """The trim of the ``trim`` section: absent (:class:`NoTrim`) when ``moment_n_m`` is all zero."""
    m = np.asarray(trim.moment_n_m, dtype=float)
    return ConstantTrim(m) if np.any(m != 0) else NoTrim()


class NominalWindMoment:
    """``calibration.online`` off: the wind moment with the airframe's nominal C_moment."""

    rls = None
    warmup_s = 0.0

    def __init__(self, c_nominal_n_s, batch_size: int):
        self.c_yaw_nominal_n_s = float(np.asarray(c_nominal_n_s, dtype=float)[2])
        self.B = int(batch_size)
        self.learning = np.zeros(self.B, dtype=bool)     # (B,) never learns

    def correct(self, d_wind_n_m: np.ndarray) -> np.ndarray:
        """d_wind (B,3) [N m], unchanged."""
        return d_wind_n_m

    def learn(self, d_total_n_m, detected, stat_n_m, threshold_n_m, armed, airborne=True, airspeed_m_s=None) -> None:
        """Nothing to learn."""

    def c_yaw_n_s(self) -> np.ndarray:
        """(B,) yaw coefficient C_z [N s] per vehicle: the nominal one."""
        return np.full(self.B, self.c_yaw_nominal_n_s)


class OnlineWindMoment:
    """``calibration.online``: d_wind = C_rls (.) phi (module docstring). ``rls`` the
    :class:`MomentCoefficientRLS`; ``learning`` (B,) bool: did it learn at the last sample?"""

    def __init__(self, calibration, c_nominal_n_s, batch_size: int):
        c_nom = np.asarray(c_nominal_n_s, dtype=float)
        self.B = int(batch_size)
        rls = MomentTrimRLS if calibration.learn_trim else MomentCoefficientRLS
        self.rls = rls(self.B, c_nominal_n_s, forgetting=calibration.forgetting)
        self._predict = self.rls.predict if calibration.learn_trim else (lambda phi: self.rls.C * phi)
        self.warmup_s = calibration.warmup_s
        self.freeze_fraction = calibration.freeze_fraction
        self._has_c = c_nom != 0
        self._c_div = np.where(self._has_c, c_nom, 1.0)
        self._c_abs = np.abs(c_nom)
        m = float(calibration.min_airspeed_m_s)
        self._excited = (lambda a: np.asarray(a) >= m) if m > 0 else (lambda a: True)
        self.phi = None                                   # regressor of the last sample (B,3) [m/s]
        self.learning = np.zeros(self.B, dtype=bool)

    def correct(self, d_wind_n_m: np.ndarray) -> np.ndarray:
        """d_wind (B,3) [N m] with the nominal C replaced by the RLS estimate."""
        self.phi = np.where(self._has_c, d_wind_n_m / self._c_div, 0.0)
        return self._predict(self.phi)

    def learn(self, d_total_n_m, detected, stat_n_m, threshold_n_m, armed, airborne=True, airspeed_m_s=None) -> None:
        """One RLS update on this sample's (trimmed) DOB output (B,3) [N m], where nothing is
        suspected, the vehicle is ``airborne`` ((B,) bool, or True without the gate) and, with
        ``calibration.min_airspeed_m_s``, the estimated horizontal airspeed (B,) [m/s] reaches it:
        in a weak wind the regressor is mostly the wind estimate's own noise, which biases the
        coefficient towards zero (errors in variables)."""
        quiet = (quiet_mask(detected, stat_n_m, threshold_n_m, self.freeze_fraction, armed) & airborne
                 & self._excited(airspeed_m_s))
        self.rls.update(self.phi, d_total_n_m, quiet)
        self.learning = quiet

    def c_yaw_n_s(self) -> np.ndarray:
        """(B,) yaw coefficient C_z [N s] per vehicle: the RLS estimate."""
        return self.rls.C[:, 2]

    def coefficient_sd_n_s(self, rel_sd: float) -> np.ndarray:
        r"""Each coefficient's 1-sigma uncertainty sd_C (B,3) [N s]: its posterior standard
        deviation from a prior of ``rel_sd`` [-] times the nominal one and the information the
        RLS has taken in, I = 1/P - 1/p0 (its regressors' sum of squares, forgotten as they
        are), with its innovation variance e2 as the noise::

            sd_C = u |C_nom| / sqrt(1 + I (u C_nom)^2 / e2)

        Large before the RLS has learnt anything (in a weak wind with min_airspeed_m_s: I = 0),
        small once it has."""
        prior = rel_sd * self._c_abs
        info = np.maximum(1.0 / self.rls.P - 1.0 / self.rls.p0, 0.0)
        return prior / np.sqrt(1.0 + info * prior * prior / self.rls.innov_var)


def make_wind_moment(calibration, c_nominal_n_s, batch_size: int):
    """The wind-moment correction ``calibration`` (its section) asks for."""
    if calibration.learn_trim and not calibration.online:
        raise ValueError("calibration.learn_trim needs calibration.online: the trim is learnt by the C_moment RLS")
    if calibration.online:
        return OnlineWindMoment(calibration, c_nominal_n_s, batch_size)
    return NominalWindMoment(c_nominal_n_s, batch_size)


class ExponentialSmoother:
    """First-order low-pass of d_fault, ``tau_s`` > 0 [s]. ``r`` (B,3) [N m] the smoothed
    residual (None before the first sample), ``r_prev`` the previous sample's."""

    def __init__(self, tau_s: float):
        self.tau_s = tau_s
        self.r: np.ndarray | None = None
        self.r_prev: np.ndarray | None = None
        self._alpha: dict[float, float] = {}        # exp(-dt / tau) per dt seen

    def step(self, dt_s: float, d_fault_n_m: np.ndarray) -> np.ndarray:
        """r_smooth after this sample (module docstring)."""
        self.r_prev = self.r
        if self.r is None:
            self.r = d_fault_n_m.copy()
            return self.r
        a = self._alpha.get(dt_s)
        if a is None:
            a = self._alpha[dt_s] = np.exp(-dt_s / self.tau_s)
        self.r = a * self.r + (1 - a) * d_fault_n_m
        return self.r


class Unsmoothed:
    """``isolation.smoothing_s <= 0``: r_smooth = d_fault."""

    def __init__(self):
        self.r: np.ndarray | None = None
        self.r_prev: np.ndarray | None = None

    def step(self, dt_s: float, d_fault_n_m: np.ndarray) -> np.ndarray:
        """A copy of d_fault (B,3) [N m]."""
        self.r_prev = self.r
        self.r = d_fault_n_m.copy()
        return self.r


def make_smoother(isolation):
    """The residual low-pass of the ``isolation`` section (``smoothing_s``)."""
    return ExponentialSmoother(isolation.smoothing_s) if isolation.smoothing_s > 0 else Unsmoothed()


def make_statistic_filter(statistic_filter) -> ExponentialSmoother | None:
    r"""The detector's own low-pass of d_fault (``statistic_filter.time_constant_s`` > 0), else None.

    The detector statistic ``||W d_fault||`` of the raw residual carries its full noise (IMU
    noise through the DOB's inverse model has the DOB's bandwidth, 1 / dob.tau_s). A thrust
    fault is a step, which a low-pass keeps while it averages the noise out; the *vector* is
    filtered, before the norm, so zero-mean noise cancels instead of adding its norm::

        r_det = low-pass(d_fault, statistic_filter.time_constant_s)
        stat  = ||W r_det||

    (an :class:`ExponentialSmoother`; the noise-scaled thresholds, the freezes and the CUSUM
    see this statistic). The step reaches 1 - 1/e of its size one time constant later: the
    price is latency. Isolation and severity keep their own residuals."""
    tau = statistic_filter.time_constant_s
    return ExponentialSmoother(tau) if tau > 0 else None
