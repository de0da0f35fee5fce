"""Total wind field: mean wind + Dryden turbulence + discrete gusts, batched.

Units: velocity in m/s, time in s, angles in rad.  Frame NED (x north, y east,
z down).  All outputs carry a leading batch axis B.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional, Sequence

import numpy as np

from .dryden import DrydenTurbulence
from .dryden import batch_param as _dryden_batch_param
from .gust import DiscreteGust

__all__ = ["WindComponents", "WindField", "mean_wind_ned"]


class WindComponents(NamedTuple):
    """Wind components at one time, each (B,3) NED [m/s]."""
    mean: np.ndarray
    turbulence: np.ndarray
    gust: np.ndarray
    total: np.ndarray


def _batch_param(name: str, value, batch_size: int, *, nonnegative: bool = False) -> np.ndarray:
    """Broadcast a scalar or (B,) parameter to a validated float (B,) array (see dryden)."""
    return _dryden_batch_param(name, value, batch_size, minimum=0.0 if nonnegative else None)


def mean_wind_ned(speed_m_s, dir_rad, vertical_m_s=0.0) -> np.ndarray:
    """Mean wind vector(s) (..., 3) NED [m/s].

    ``speed_m_s``: horizontal speed [m/s]; ``dir_rad``: direction the wind
    blows TOWARD, azimuth from north, positive east [rad]; ``vertical_m_s``:
    NED down component [m/s] (positive = downdraft).  Broadcasts.
    """
    s, d, w = np.broadcast_arrays(np.asarray(speed_m_s, float), np.asarray(dir_rad, float),
                                  np.asarray(vertical_m_s, float))
    return np.stack([s * np.cos(d), s * np.sin(d), w], axis=-1)


class WindField:
    """Mean wind + optional Dryden turbulence + discrete gusts.

    Parameters
    ----------
    batch_size : int
        B, >= 1.
    mean_speed_m_s : float or (B,) array
        Horizontal mean wind speed [m/s], >= 0.
    mean_dir_rad : float or (B,) array
        Direction the mean wind blows TOWARD [rad], from north, positive east.
    mean_vertical_m_s : float or (B,) array
        Mean vertical wind, NED down component [m/s] (positive = downdraft).
    turbulence : DrydenTurbulence or None
        Stepped once per ``step()``; its ``batch_size`` must equal B.  For a
        consistent frame, build it with the same ``mean_dir_rad`` (a
        ``ValueError`` is raised when the two disagree by more than 1e-9 rad).
    gusts : sequence of DiscreteGust
        Each with batch size B (or 1, broadcast to all B).

    Notes
    -----
    ``step(t_s)`` advances the turbulence by its own ``dt_s`` regardless of
    ``t_s``; call it once per simulation step, with ``t_s`` the time of the
    new sample (used for the gusts only).
    """

    def __init__(self, batch_size: int, mean_speed_m_s=0.0, mean_dir_rad=0.0, mean_vertical_m_s=0.0,
                 turbulence: Optional[DrydenTurbulence] = None,
                 gusts: Optional[Sequence[DiscreteGust]] = None):
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        B = int(batch_size)
        self.batch_size = B
        self.mean_speed_m_s = _batch_param("mean_speed_m_s", mean_speed_m_s, B, nonnegative=True)
        self.mean_dir_rad = _batch_param("mean_dir_rad", mean_dir_rad, B)
        self.mean_vertical_m_s = _batch_param("mean_vertical_m_s", mean_vertical_m_s, B)
        self.mean_ned_m_s = mean_wind_ned(self.mean_speed_m_s, self.mean_dir_rad, self.mean_vertical_m_s)

        if turbulence is not None:
            if not isinstance(turbulence, DrydenTurbulence):
                raise ValueError(f"turbulence must be a DrydenTurbulence or None, got {type(turbulence).__name__}")
            if turbulence.batch_size != B:
                raise ValueError(f"turbulence batch_size {turbulence.batch_size} != WindField batch_size {B}")
            dpsi = np.angle(np.exp(1j * (turbulence.mean_dir_rad - self.mean_dir_rad)))
            if np.any(np.abs(dpsi) > 1e-9):
                raise ValueError("turbulence.mean_dir_rad differs from the WindField mean_dir_rad; "
                                 "build the DrydenTurbulence with the same mean wind direction")
        self.turbulence = turbulence

        if gusts is None:
            gusts = []
        if isinstance(gusts, DiscreteGust):
            gusts = [gusts]
        gusts = list(gusts)
        for i, g in enumerate(gusts):
            if not isinstance(g, DiscreteGust):
                raise ValueError(f"gusts[{i}] must be a DiscreteGust, got {type(g).__name__}")
            if g.batch_size not in (1, B):
                raise ValueError(f"gusts[{i}] batch_size {g.batch_size} is neither 1 nor {B}")
        self.gusts = gusts
        self._zeros = np.zeros((B, 3))
        self._last: Optional[WindComponents] = None

    @classmethod
    def with_dryden(cls, batch_size: int, dt_s: float, mean_speed_m_s, mean_dir_rad, airspeed_m_s,
                    altitude_m, w20_m_s, mean_vertical_m_s=0.0, variant: str = "mil_f_8785c",
                    gusts: Optional[Sequence[DiscreteGust]] = None, seed=None) -> "WindField":
        """Convenience: build a field whose Dryden turbulence shares the mean wind direction.

        ``w20_m_s`` may be a preset name ("light", "moderate", "severe").
        Units as in ``WindField`` and ``DrydenTurbulence``.
        """
        turb = DrydenTurbulence(batch_size, dt_s, airspeed_m_s, altitude_m, w20_m_s,
                                mean_dir_rad=mean_dir_rad, variant=variant, seed=seed)
        return cls(batch_size, mean_speed_m_s, mean_dir_rad, mean_vertical_m_s, turb, gusts)

    def _gust_sum(self, t_s) -> np.ndarray:
        g = np.zeros((self.batch_size, 3))
        for gust in self.gusts:
            g = g + gust.velocity(t_s)   # (1,3) or (B,3) broadcast
        return g

    def step_components(self, t_s) -> WindComponents:
        """Advance the turbulence one step and return all components at ``t_s`` [s].

        Returns a ``WindComponents`` of (B,3) NED arrays [m/s]:
        mean, turbulence (zeros if none), gust (sum of all gusts), total.
        """
        if isinstance(t_s, float) and math.isfinite(t_s):   # hot path
            mean = self.mean_ned_m_s.copy()
            turb = self.turbulence.step() if self.turbulence is not None else self._zeros
            gust = self._gust_sum(t_s)
            self._last = WindComponents(mean, turb, gust, mean + turb + gust)
            return self._last
        t = np.asarray(t_s, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        if t.ndim not in (0, 1) or (t.ndim == 1 and t.shape != (self.batch_size,)):
            raise ValueError(f"t_s must be a scalar or shape ({self.batch_size},), got shape {t.shape}")
        mean = self.mean_ned_m_s.copy()
        turb = self.turbulence.step() if self.turbulence is not None else np.zeros((self.batch_size, 3))
        gust = self._gust_sum(t)
        self._last = WindComponents(mean, turb, gust, mean + turb + gust)
        return self._last

    def step(self, t_s) -> np.ndarray:
        """Advance one step; total wind velocity (B,3) NED [m/s] at time ``t_s`` [s]."""
        return self.step_components(t_s).total.copy()

    def components(self) -> WindComponents:
        """Components (mean, turbulence, gust, total; each (B,3) NED [m/s]) of the last ``step``.

        Raises RuntimeError if ``step`` has not been called yet.
        """
        if self._last is None:
            raise RuntimeError("WindField.components() called before the first step()")
        return WindComponents(*(a.copy() for a in self._last))
