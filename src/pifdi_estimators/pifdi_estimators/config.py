"""The estimators' configuration, nested by section: ``cfg.detector.threshold_n_m``.

Built from the parameter schema (:mod:`.schema`), which holds every default, type and
range; :meth:`FdiConfig.from_params` adds the checks that span several parameters.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .params import ParameterError
from .schema import ESTIMATOR_SCHEMA, Section, make_section

#: the direction test's CUSUM limits and the step test's fast mean span at least this many IMU samples
DIRECTION_MIN_SAMPLES = 5

SECTIONS = ("fdi", "wind_ekf", "dob", "detector", "isolation", "calibration", "trim", "airborne", "baseline",
            "online_trim", "noise_threshold", "normalised_threshold", "whitened_test",
            "direction_test", "lag_calibration", "statistic_filter")


@dataclass(frozen=True)
class FdiConfig:
    """Estimator settings, one :class:`~.schema.Section` per parameter section (units in the names)."""

    fdi: Section
    wind_ekf: Section
    dob: Section
    detector: Section
    isolation: Section
    calibration: Section
    trim: Section
    airborne: Section
    baseline: Section
    online_trim: Section
    noise_threshold: Section
    normalised_threshold: Section
    whitened_test: Section
    direction_test: Section
    lag_calibration: Section
    statistic_filter: Section

    @classmethod
    def from_params(cls, p: Mapping[str, Any] | None = None) -> "FdiConfig":
        """Validate and collect the estimator sections of the flat parameters ``p``
        (defaults from the schema); a bad value raises :class:`ParameterError` naming it."""
        p = {} if p is None else p
        cfg = cls(**{s: make_section(ESTIMATOR_SCHEMA, p, s) for s in SECTIONS})
        cfg._check()
        return cfg

    def _check(self) -> None:
        win = self.baseline.reference_window_s
        if win[1] <= win[0]:
            raise ParameterError("baseline.reference_window_s", "end must be after start")
        if not any(self.detector.axis_weights):
            raise ParameterError("detector.axis_weights", "at least one weight must be > 0")
        if self.detector.threshold_mode == "airspeed_schedule":
            sx, sy = self.detector.schedule_airspeed_m_s, self.detector.schedule_threshold_n_m
            if len(sx) != len(sy):
                raise ParameterError("detector.schedule_threshold_n_m",
                                     "needs one value per schedule_airspeed_m_s entry")
            if np.any(np.diff(sx) <= 0):
                raise ParameterError("detector.schedule_airspeed_m_s", "must be strictly increasing")
        if self.whitened_test.wind_moment_uncertainty > 0 and (
                not self.calibration.online or self.whitened_test.full_covariance or self.whitened_test.sigmas <= 0):
            raise ParameterError("whitened_test.wind_moment_uncertainty", "needs the per-axis whitened test "
                                 "(whitened_test.sigmas > 0, full_covariance false) and the online RLS "
                                 "(calibration.online true), whose P it reads")
        if self.calibration.min_airspeed_m_s > 0 and not (self.calibration.online and self.needs_air_data):
            raise ParameterError("calibration.min_airspeed_m_s", "needs the online RLS (calibration.online) and "
                                 "the estimated airspeed (detector.threshold_mode airspeed_schedule or "
                                 "isolation.sign_test)")
        if self.whitened_test.rotor_lag_uncertainty_s > 0 and (
                self.whitened_test.full_covariance or self.whitened_test.sigmas <= 0):
            raise ParameterError("whitened_test.rotor_lag_uncertainty_s", "needs the per-axis whitened test "
                                 "(whitened_test.sigmas > 0, full_covariance false)")
        if self.whitened_test.learn_on_noise_only and not (
                self.whitened_test.wind_moment_uncertainty > 0 or self.whitened_test.rotor_lag_uncertainty_s > 0
                or self.lag_calibration.widen):
            raise ParameterError("whitened_test.learn_on_noise_only", "needs a model-uncertainty term of the "
                                 "whitened test (whitened_test.wind_moment_uncertainty or rotor_lag_uncertainty_s "
                                 "> 0, or lag_calibration.widen)")
        if self.direction_test.drift > 0 and (self.whitened_test.sigmas <= 0 or self.whitened_test.full_covariance):
            raise ParameterError("direction_test.drift", "the direction test needs the per-axis whitened test "
                                 "(whitened_test.sigmas > 0, whitened_test.full_covariance false) for its noise")
        if self.direction_test.step_limit > 0 and self.direction_test.drift <= 0:
            raise ParameterError("direction_test.step_limit", "the step test reads the direction test's whitened "
                                 "residual: needs direction_test.drift > 0")
        if self.direction_test.step_limit > 0 and self.direction_test.step_slow_s <= self.direction_test.step_fast_s:
            raise ParameterError("direction_test.step_slow_s", f"must exceed direction_test.step_fast_s "
                                 f"({self.direction_test.step_fast_s:g} s)")
        if self.lag_calibration.widen and (not self.lag_calibration.online or self.whitened_test.sigmas <= 0
                                           or self.whitened_test.full_covariance):
            raise ParameterError("lag_calibration.widen", "needs lag_calibration.online and the per-axis whitened "
                                 "test (whitened_test.sigmas > 0, full_covariance false)")
        self._check_rate()

    def _check_rate(self) -> None:
        """Refuse time constants and bandwidths the estimator rate ``fdi.rate_hz`` cannot
        resolve: a DOB Q-filter faster than one sample, a wind-EKF bandwidth above the
        Nyquist rate pi * rate_hz [rad/s] (the discrete filter's gain saturates there), and a
        direction-test CUSUM limit or step-test fast mean shorter than
        :data:`DIRECTION_MIN_SAMPLES` samples (one or two noisy samples would then declare)."""
        rate = self.fdi.rate_hz
        dt = 1.0 / rate
        self._check_direction_rate(rate, dt)
        tau = self.dob.tau_s
        if tau < dt * (1 - 1e-9):
            raise ParameterError("dob.tau_s", f"{tau:g} s is shorter than one sample at fdi.rate_hz {rate:g} Hz "
                                              f"({dt:.3f} s): the observer cannot follow it; "
                                              f"set dob.tau_s >= {_ceil3(dt):g}")
        nyquist = np.pi * rate
        for name in ("bandwidth_rad_s", "vertical_bandwidth_rad_s"):
            bw = getattr(self.wind_ekf, name)
            if bw > nyquist * (1 + 1e-9):
                raise ParameterError(f"wind_ekf.{name}",
                                     f"{bw:g} rad/s is above the Nyquist rate at fdi.rate_hz {rate:g} Hz "
                                     f"(pi * rate = {nyquist:.1f} rad/s): the sampled filter cannot reach it; "
                                     f"set wind_ekf.{name} <= {np.floor(nyquist * 10) / 10:g}")

    def _check_direction_rate(self, rate: float, dt: float) -> None:
        """The direction test's limits are in noise standard deviations times seconds and its
        step test's means in seconds, chosen at 500 Hz, where the 0.1 s limit spans 50 samples
        and five observer time constants. At 25 Hz the same 0.1 s is 2.5 samples, and one
        noisy sample above drift + limit / dt (6 sd for drift 3.5) declares: measured on
        ArduPilot logs at 25 Hz, a false alarm before the injection on both SITL failure logs
        and on a good real flight (docs/logs.md, "A simulation preset on the logs")."""
        dt_min = DIRECTION_MIN_SAMPLES * dt
        d = self.direction_test
        if d.drift <= 0:
            return
        checks = [("limit_s", d.limit_s)]
        if d.steady_drift > 0:
            checks.append(("steady_limit_s", d.steady_limit_s))
        if d.step_limit > 0:
            checks.append(("step_fast_s", d.step_fast_s))
        for name, value in checks:
            if value < dt_min * (1 - 1e-9):
                raise ParameterError(f"direction_test.{name}",
                                     f"{value:g} s is {value / dt:.3g} samples at fdi.rate_hz {rate:g} Hz, fewer "
                                     f"than {DIRECTION_MIN_SAMPLES}: one or two noisy samples would declare; set "
                                     f"direction_test.{name} >= {_ceil3(dt_min):g} s, or leave the direction test "
                                     f"off (direction_test.drift 0) at this rate")

    def replace(self, **changes: Any) -> "FdiConfig":
        """A copy with some parameters changed, by dotted name: ``replace(**{"dob.tau_s": 0.03})``."""
        flat = self.as_params()
        flat.update(changes)
        ESTIMATOR_SCHEMA.check_names(changes)
        return FdiConfig.from_params(flat)

    def as_params(self) -> dict[str, Any]:
        """The flat ``{dotted.name: value}`` of every parameter of these sections."""
        return {f"{s}.{k}": v for s in SECTIONS for k, v in getattr(self, s).as_dict().items()}

    @property
    def needs_air_data(self) -> bool:
        """The isolator needs the wind stage's airspeed and thrust deficit (air_data)."""
        return self.detector.threshold_mode != "fixed" or self.isolation.sign_test


def _ceil3(x: float) -> float:
    """x > 0 rounded up to 3 significant digits (a bound that still passes its check)."""
    step = 10.0 ** (np.floor(np.log10(x)) - 2)
    return float(np.ceil(x / step - 1e-9) * step)
