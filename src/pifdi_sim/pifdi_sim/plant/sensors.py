"""Sensor models: gyro, accelerometer, velocity and attitude with white noise and bias.

Each measurement is ``truth + bias + sigma * n``, ``n ~ N(0, 1)`` drawn per sample (the
sigma values are per-sample standard deviations at the IMU rate). Attitude noise is a
small rotation ``q_meas = q (x) exp(delta/2)`` with ``delta ~ N(0, sigma_att^2 I)``
[rad] in the body frame. Units: gyro rad/s (FRD), accelerometer m/s^2 specific force
(FRD), velocity m/s (NED).

The noise and bias values are the run's (scalars, 3-vectors) or, when trials have their
own (:meth:`SensorConfig.per_trial`), columns (B, 1) and (B, 3): the same arithmetic.
Scale factor, misalignment, bias random walk and vibration are applied to the truth
before these, by :mod:`~pifdi_sim.plant.sensor_errors`.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from pifdi_estimators.frames import quat_mul, quat_normalize
from pifdi_estimators.schema import make_section

from ..schema import SIM_SCHEMA


@dataclass(frozen=True)
class SensorConfig:
    """The ``sensors.*`` parameters (pifdi_sim.schema: units, ranges, defaults)."""

    imu_rate_hz: float
    gyro_noise_rad_s: float
    gyro_bias_rad_s: np.ndarray
    accel_noise_m_s2: float
    accel_bias_m_s2: np.ndarray
    velocity_noise_m_s: float
    attitude_noise_rad: float
    # applied by SensorErrors (pifdi_sim.plant.sensor_errors), not by Sensors.measure
    accel_bias_walk_m_s2_sqrt_s: float
    gyro_bias_walk_rad_s_sqrt_s: float
    accel_scale_error: np.ndarray
    gyro_scale_error: np.ndarray
    accel_misalignment_rad: np.ndarray
    gyro_misalignment_rad: np.ndarray
    accel_vibration_m_s2: np.ndarray

    MEASURED = ("gyro_noise_rad_s", "gyro_bias_rad_s", "accel_noise_m_s2", "accel_bias_m_s2",
                "velocity_noise_m_s", "attitude_noise_rad")

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> "SensorConfig":
        s = make_section(SIM_SCHEMA, p, "sensors").as_dict()
        return cls(**{k: (np.asarray(v, dtype=float) if isinstance(v, tuple) else v) for k, v in s.items()})

    def per_trial(self, values) -> "SensorConfig":
        """This config with a (B, 1) or (B, 3) column for each noise or bias some trial has its
        own value of (:class:`~pifdi_sim.plant.variation.TrialValues`); the others as they are."""
        cols = {k: values.column("sensors." + k) for k in self.MEASURED if values.varies("sensors." + k)}
        return replace(self, **cols) if cols else self


class Sensors:
    """Batched sensor suite; ``rng`` is a numpy Generator (one stream for the batch)."""

    def __init__(self, cfg: SensorConfig, batch_size: int, rng: np.random.Generator):
        self.cfg, self.B, self.rng = cfg, int(batch_size), rng

    def measure(self, omega_b_rad_s, f_b_m_s2, v_n_m_s, q_nb) -> dict[str, np.ndarray]:
        c, B, r = self.cfg, self.B, self.rng
        n = r.standard_normal((B, 12))
        dq = np.ones((B, 4))
        dq[:, 1:] = 0.5 * c.attitude_noise_rad * n[:, 9:12]
        return {
            "omega_b_rad_s": omega_b_rad_s + c.gyro_bias_rad_s + c.gyro_noise_rad_s * n[:, 0:3],
            "f_b_m_s2": f_b_m_s2 + c.accel_bias_m_s2 + c.accel_noise_m_s2 * n[:, 3:6],
            "v_n_m_s": v_n_m_s + c.velocity_noise_m_s * n[:, 6:9],
            "q_nb": quat_normalize(quat_mul(q_nb, dq)),
        }
