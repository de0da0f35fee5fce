"""Per-trial values of the truth plant's and the sensors' parameters (the imperfections).

Each trial of a batch may carry its own value of any parameter of :data:`PER_TRIAL`
(``TrialSpec.overrides``, drawn by a Monte Carlo scenario's ``imperfections``); the
others take the run's value (params files, ``--set``, the schema's default).
:class:`TrialValues` resolves them into per-trial columns; :class:`TruthVariation` holds
the truth plant's per-trial physics (mass, drag, C_moment, per-motor rotor lags, centre of
gravity) for :class:`~pifdi_sim.plant.dynamics.MultirotorPlant`. A batch whose trials
all have the run's values, and whose run has none of these imperfections on, builds no
TruthVariation (None): the plant then computes exactly what it computed before.

docs/realistic.md describes each imperfection and where its range comes from.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from pifdi_estimators.airframe import Airframe
from pifdi_estimators.params import ParameterError

from ..schema import SIM_SCHEMA

#: the parameters a trial may have its own value of
PER_TRIAL = (
    "sensors.gyro_noise_rad_s", "sensors.gyro_bias_rad_s", "sensors.accel_noise_m_s2", "sensors.accel_bias_m_s2",
    "sensors.velocity_noise_m_s", "sensors.attitude_noise_rad",
    "sensors.accel_bias_walk_m_s2_sqrt_s", "sensors.gyro_bias_walk_rad_s_sqrt_s",
    "sensors.accel_scale_error", "sensors.gyro_scale_error",
    "sensors.accel_misalignment_rad", "sensors.gyro_misalignment_rad", "sensors.accel_vibration_m_s2",
    "truth.mass_scale", "truth.c_drag_scale", "truth.c_moment_scale", "truth.thrust_scale",
    "truth.rotor_time_constant_scale", "truth.cog_offset_m", "truth.motor_latency_s", "truth.throttle_resolution",
)

#: per-motor parameters: one value for every motor, or one per motor
PER_MOTOR = ("truth.thrust_scale", "truth.rotor_time_constant_scale")


def check_overrides(overrides: Mapping[str, Any], where: str = "trial") -> None:
    """Refuse a name outside :data:`PER_TRIAL` (with the closest one) or a value its schema refuses."""
    for name, value in overrides.items():
        if name not in PER_TRIAL:
            import difflib
            close = difflib.get_close_matches(name, PER_TRIAL, n=1, cutoff=0.6)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ParameterError(name, f"{where}: cannot be given per trial{hint}; per-trial parameters: "
                                       f"{', '.join(PER_TRIAL)}")
        SIM_SCHEMA[name].check(list(value) if isinstance(value, (tuple, np.ndarray)) else value)


class TrialValues:
    """The per-trial values of :data:`PER_TRIAL` for a batch: a trial's override, else the run's value."""

    def __init__(self, params: Mapping[str, Any], trials: Sequence, n_motors: int):
        self.B, self.n_motors = len(trials), int(n_motors)
        self._run = {n: params.get(n, SIM_SCHEMA[n].default) for n in PER_TRIAL}
        self._over = [dict(getattr(t, "overrides", None) or {}) for t in trials]
        for i, o in enumerate(self._over):
            check_overrides(o, f"trial {i}")
        for n in PER_TRIAL:
            SIM_SCHEMA[n].check(self._run[n])

    def varies(self, name: str) -> bool:
        """Whether any trial has its own value of ``name``."""
        return any(name in o for o in self._over)

    def _row(self, name: str, value) -> np.ndarray:
        v = np.atleast_1d(np.asarray(value, dtype=float))
        if name in PER_MOTOR:
            if v.size not in (1, self.n_motors):
                raise ParameterError(name, f"expected 1 or {self.n_motors} values (one per motor), got {v.size}")
            v = np.broadcast_to(v, (self.n_motors,))
        return v

    def column(self, name: str) -> np.ndarray:
        """(B, n) per-trial values of ``name`` (n = 1 for a scalar, the motors for a per-motor one)."""
        return np.stack([self._row(name, o.get(name, self._run[name])) for o in self._over])

    def any_nonzero(self, name: str, neutral: float = 0.0) -> bool:
        """Whether any trial's value of ``name`` differs from ``neutral`` (the imperfection is on)."""
        return bool(np.any(self.column(name) != neutral))


@dataclass
class TruthVariation:
    """The truth plant's per-trial physics, arrays with the batch first (SI units, body FRD)."""

    mass_kg: np.ndarray               # (B,)
    c_drag_n_s_m: np.ndarray          # (B,)
    c_moment_n_s: np.ndarray          # (B, 3)
    rotor_tau_s: np.ndarray           # (B, N)
    cog_offset_m: np.ndarray | None   # (B, 2) x, y; None = at the rotors' centre in every trial

    SCALES = ("truth.mass_scale", "truth.c_drag_scale", "truth.c_moment_scale")

    @classmethod
    def build(cls, values: TrialValues, nominal: Airframe, params: Mapping[str, Any]) -> "TruthVariation | None":
        """None unless some trial has its own mass, drag or C_moment scale, or a rotor lag
        spread or a centre-of-gravity offset is on: then the per-trial values, computed as
        :func:`~pifdi_sim.plant.truth.truth_airframe` computes the run's (same products)."""
        from pifdi_estimators.schema import make_section
        lag, cog = "truth.rotor_time_constant_scale", "truth.cog_offset_m"
        if not (any(values.varies(n) for n in cls.SCALES) or values.any_nonzero(lag, 1.0)
                or values.any_nonzero(cog)):
            return None
        tau = make_section(SIM_SCHEMA, params, "truth").rotor_time_constant_s
        c = values.column(cog)
        return cls(mass_kg=float(nominal.mass_kg) * values.column("truth.mass_scale")[:, 0],
                   c_drag_n_s_m=float(nominal.c_drag_n_s_m) * values.column("truth.c_drag_scale")[:, 0],
                   c_moment_n_s=np.asarray(nominal.c_moment_n_s, dtype=float) * values.column("truth.c_moment_scale"),
                   rotor_tau_s=tau * values.column(lag),
                   cog_offset_m=c if np.any(c != 0.0) else None)
