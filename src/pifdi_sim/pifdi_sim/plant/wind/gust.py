"""Discrete "1 - cosine" wind gust, eq. (8) of the PI-FDI paper.

    V_gust(t) = V_m / 2 * (1 - cos(2 pi (t - t_start) / d_g))   for t_start <= t <= t_start + d_g
    V_gust(t) = 0                                               otherwise

Units: time in s, velocity in m/s, angles in rad.  Frame NED (x north, y east,
z down).  Batched arrays carry a leading batch axis B.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

__all__ = ["one_minus_cosine_gust", "gust_direction_ned", "DiscreteGust"]


def _finite_array(name: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be real-valued, got {value!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN/inf), got {value!r}")
    return arr


def one_minus_cosine_gust(t_s, t_start_s, duration_s, magnitude_m_s) -> np.ndarray:
    """Gust speed of eq. (8) [m/s].

    Parameters
    ----------
    t_s : float or ndarray
        Time [s].
    t_start_s : float or ndarray
        Gust activation time t_start [s].
    duration_s : float or ndarray
        Gust duration d_g [s], > 0.
    magnitude_m_s : float or ndarray
        Peak gust speed V_m [m/s], >= 0 (reached at t_start + d_g/2).

    All arguments broadcast against each other (numpy rules).

    Returns
    -------
    ndarray
        ``V_m/2 (1 - cos(2 pi (t - t_start)/d_g))`` inside
        [t_start, t_start + d_g], 0 outside; shape is the broadcast shape.

    Raises
    ------
    ValueError
        On NaN/inf inputs, d_g <= 0 or V_m < 0.
    """
    t = _finite_array("t_s", t_s)
    t0 = _finite_array("t_start_s", t_start_s)
    d = _finite_array("duration_s", duration_s)
    vm = _finite_array("magnitude_m_s", magnitude_m_s)
    if np.any(d <= 0.0):
        raise ValueError(f"duration_s must be > 0 s, got {duration_s!r}")
    if np.any(vm < 0.0):
        raise ValueError(f"magnitude_m_s must be >= 0 m/s, got {magnitude_m_s!r}")
    tau = t - t0
    inside = (tau >= 0.0) & (tau <= d)
    return np.where(inside, 0.5 * vm * (1.0 - np.cos(2.0 * math.pi * tau / d)), 0.0)


def gust_direction_ned(azimuth_rad, elevation_rad=0.0) -> np.ndarray:
    """Unit direction(s) (..., 3) in NED that a gust blows TOWARD.

    ``azimuth_rad``: from north, positive east [rad]; ``elevation_rad``: above
    the horizontal, positive UP [rad] (so a positive elevation gives a negative
    NED z component).  Scalars or arrays (broadcast); returns shape (..., 3).
    """
    az = _finite_array("azimuth_rad", azimuth_rad)
    el = _finite_array("elevation_rad", elevation_rad)
    az, el = np.broadcast_arrays(az, el)
    ce = np.cos(el)
    return np.stack([ce * np.cos(az), ce * np.sin(az), -np.sin(el)], axis=-1)


def _batch_scalar(name: str, value, batch_size: int) -> np.ndarray:
    arr = _finite_array(name, value)
    if arr.ndim == 0:
        return np.full(batch_size, float(arr))
    if arr.shape != (batch_size,):
        raise ValueError(f"{name} must be a scalar or have shape ({batch_size},), got shape {arr.shape}")
    return arr.copy()


class DiscreteGust:
    """A 1 - cosine gust (eq. (8)) along a fixed direction, batched over B.

    Parameters
    ----------
    t_start_s : float or (B,) array
        Activation time [s].
    duration_s : float or (B,) array
        Duration d_g [s], > 0.
    magnitude_m_s : float or (B,) array
        Peak speed V_m [m/s], >= 0.
    direction : (3,) or (B,3) array
        Direction the gust blows TOWARD, NED unit vectors (north, east, down).
        Vectors with norm within 1e-6 of 1 are accepted and renormalised.
    batch_size : int, optional
        B; inferred from the array arguments when omitted (1 if all scalar).

    Attributes
    ----------
    t_start_s, duration_s, magnitude_m_s : (B,) ndarray [s], [s], [m/s]
    direction_ned : (B,3) ndarray, unit vectors
    batch_size : int
    """

    def __init__(self, t_start_s, duration_s, magnitude_m_s, direction, batch_size: Optional[int] = None):
        dirn = _finite_array("direction", direction)
        if dirn.ndim not in (1, 2) or dirn.shape[-1] != 3:
            raise ValueError(f"direction must have shape (3,) or (B,3), got shape {dirn.shape}")
        if batch_size is None:
            sizes = {np.asarray(a).shape[0] for a in (t_start_s, duration_s, magnitude_m_s)
                     if np.ndim(a) == 1}
            if dirn.ndim == 2:
                sizes.add(dirn.shape[0])
            if len(sizes) > 1:
                raise ValueError(f"inconsistent batch sizes among gust arguments: {sorted(sizes)}")
            batch_size = sizes.pop() if sizes else 1
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        B = int(batch_size)
        self.batch_size = B
        self.t_start_s = _batch_scalar("t_start_s", t_start_s, B)
        self.duration_s = _batch_scalar("duration_s", duration_s, B)
        self.magnitude_m_s = _batch_scalar("magnitude_m_s", magnitude_m_s, B)
        if np.any(self.duration_s <= 0.0):
            raise ValueError(f"duration_s must be > 0 s, got {duration_s!r}")
        if np.any(self.magnitude_m_s < 0.0):
            raise ValueError(f"magnitude_m_s must be >= 0 m/s, got {magnitude_m_s!r}")
        if dirn.ndim == 1:
            dirn = np.broadcast_to(dirn, (B, 3))
        elif dirn.shape[0] != B:
            raise ValueError(f"direction must have shape (3,) or ({B},3), got shape {dirn.shape}")
        norm = np.linalg.norm(dirn, axis=1)
        if np.any(np.abs(norm - 1.0) > 1e-6):
            raise ValueError(f"direction must contain unit vectors (norms {norm.min():.6g}..{norm.max():.6g})")
        self.direction_ned = dirn / norm[:, None]
        self._two_pi_over_d = 2.0 * math.pi / self.duration_s
        self._half_magnitude = 0.5 * self.magnitude_m_s

    @classmethod
    def from_azimuth_elevation(cls, t_start_s, duration_s, magnitude_m_s, azimuth_rad,
                               elevation_rad=0.0, batch_size: Optional[int] = None) -> "DiscreteGust":
        """Gust blowing toward ``azimuth_rad`` (from north, positive east) and
        ``elevation_rad`` (positive up) [rad]; scalars or (B,) arrays."""
        return cls(t_start_s, duration_s, magnitude_m_s,
                   gust_direction_ned(azimuth_rad, elevation_rad), batch_size=batch_size)

    @property
    def t_peak_s(self) -> np.ndarray:
        """Time of the peak, t_start + d_g/2 [s], (B,)."""
        return self.t_start_s + 0.5 * self.duration_s

    def speed(self, t_s) -> np.ndarray:
        """Gust speed (B,) [m/s] at time ``t_s`` [s] (scalar or (B,))."""
        if isinstance(t_s, float) and math.isfinite(t_s):   # hot path: parameters checked at construction
            tau = t_s - self.t_start_s
            inside = (tau >= 0.0) & (tau <= self.duration_s)
            if not inside.any():
                return np.zeros(self.batch_size)
            return np.where(inside, self._half_magnitude * (1.0 - np.cos(self._two_pi_over_d * tau)), 0.0)
        t = _finite_array("t_s", t_s)
        if t.ndim not in (0, 1) or (t.ndim == 1 and t.shape != (self.batch_size,)):
            raise ValueError(f"t_s must be a scalar or shape ({self.batch_size},), got shape {t.shape}")
        return one_minus_cosine_gust(t, self.t_start_s, self.duration_s, self.magnitude_m_s) \
            * np.ones(self.batch_size)

    def velocity(self, t_s) -> np.ndarray:
        """Gust velocity (B,3) in NED [m/s] at time ``t_s`` [s] (scalar or (B,))."""
        return self.speed(t_s)[:, None] * self.direction_ned

    def __repr__(self) -> str:
        return (f"DiscreteGust(B={self.batch_size}, t_start_s={self.t_start_s[0]:.3g}, "
                f"duration_s={self.duration_s[0]:.3g}, magnitude_m_s={self.magnitude_m_s[0]:.3g})")
