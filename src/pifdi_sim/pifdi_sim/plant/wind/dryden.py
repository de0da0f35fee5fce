"""Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797, low altitude), batched, exact.

Frames and units
----------------
* World frame NED: x north, y east, z down.  Velocities in m/s, time in s,
  angles in rad, lengths in m unless a name says ``_ft``.
* Every state / output array carries a leading batch axis ``B`` (``B``
  independent vehicles or Monte Carlo trials stepping together; ``B = 1`` for a
  single run).

Model
-----
The standard defines the gust velocity components in a frame aligned with the
mean wind: ``u`` along the mean wind direction, ``v`` lateral (to the right of
``u`` seen from above, i.e. ``u`` rotated by +90 deg about NED z) and ``w``
down.  Each component is white noise shaped by a forming filter (frozen
turbulence field, spatial frequency Omega = omega / V):

    H_u(s) = sigma_u sqrt(2 L_u/(pi V)) / (1 + (L_u/V) s)
    H_v(s) = sigma_v sqrt(  L_v/(pi V)) (1 + sqrt(3) (L_v/V) s) / (1 + (L_v/V) s)^2
    H_w(s) = sigma_w sqrt(  L_w/(pi V)) (1 + sqrt(3) (L_w/V) s) / (1 + (L_w/V) s)^2

(MIL-F-8785C).  The MIL-HDBK-1797 form replaces ``L_v`` by ``2 L_v`` and
``L_w`` by ``2 L_w`` inside H_v and H_w, *and* the handbook defines the
low-altitude length scales accordingly (``L_u = 2 L_v``, ``2 L_w = h``), so at
low altitude both variants give the same spectra; they differ in the reported
``L_m`` of v and w (halved for the handbook).

Low-altitude scales and intensities (h in ft, W20 = wind speed at 20 ft):

    MIL-F-8785C:   L_w = h,      L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    MIL-HDBK-1797: L_w = h / 2,  L_u = 2 L_v = h / (0.177 + 0.000823 h)^1.2
    sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

The intensities are velocity ratios, so they hold in any velocity unit; here
``W20`` and ``sigma`` are in m/s.  Light / moderate / severe turbulence use
W20 = 15 / 30 / 45 kt.

Noise convention and discretisation
-----------------------------------
The driving noise has unit one-sided PSD (equivalently continuous white noise
of two-sided intensity ``q = pi``: E[n(t) n(t')] = pi delta(t - t')), which is
exactly the normalisation for which the output variance equals sigma^2.  Each
filter is written in state-space form ``dx/dt = A x + G n``, ``y = C x`` and
discretised exactly for the step ``dt_s``:

    x[k+1] = Ad x[k] + chol(Qd) e[k],   e[k] ~ N(0, I)
    Ad = expm(A dt),   Qd = int_0^dt expm(A s) G q G^T expm(A^T s) ds

with ``Qd`` computed by Van Loan's method (on a sub-step with exact doubling
when dt is long compared with a filter time constant).  The sampled process therefore has
the continuous-time covariance at every sample time, independent of ``dt``
(there is no band-limited-noise approximation).  Each filter starts in its
stationary distribution N(0, P_inf) with A P_inf + P_inf A^T + G q G^T = 0.

Validity clamps (documented behaviour, not errors)
--------------------------------------------------
* Altitude is clamped to [10 ft, 1000 ft] = [3.048 m, 304.8 m] before the
  formulas are evaluated: L_w = h -> 0 at the ground makes the w filter
  degenerate, and the formulas are the standard's low-altitude model only
  (h < 1000 ft; at 1000 ft they already give L = 1000 ft and
  sigma_u = sigma_v = sigma_w, i.e. the start of the medium-altitude model).
* Airspeed is clamped to at least 1 m/s: the spatial-to-temporal conversion
  divides by V, which vanishes in hover.  Pass the vehicle airspeed (including
  the mean wind), e.g. about the mean wind speed for a hovering multirotor.

Airspeed and altitude are frozen at construction (the transition matrices are
computed once with ``scipy.linalg.expm``); ``step()`` is pure numpy and fully
vectorised over the batch.
"""

from __future__ import annotations

import math
from typing import Optional, Union

import numpy as np
import scipy.linalg

__all__ = [
    "FT_TO_M",
    "KT_TO_M_S",
    "INTENSITY_W20_KT",
    "VARIANTS",
    "w20_from_intensity",
    "dryden_low_altitude_params",
    "DrydenTurbulence",
]

FT_TO_M = 0.3048
"""Metres per foot (exact)."""
KT_TO_M_S = 1852.0 / 3600.0
"""Metres per second per knot (exact)."""

INTENSITY_W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
"""Wind speed at 20 ft, W20 [kt], for the MIL-F-8785C intensity presets."""

VARIANTS = ("mil_f_8785c", "mil_hdbk_1797")

MIN_ALTITUDE_FT = 10.0
MAX_ALTITUDE_FT = 1000.0
MIN_AIRSPEED_M_S = 1.0

SeedLike = Union[None, int, np.random.Generator, np.random.SeedSequence]


def _as_generator(seed: SeedLike) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or isinstance(seed, (int, np.integer, np.random.SeedSequence)):
        if isinstance(seed, (int, np.integer)) and seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed}")
        return np.random.default_rng(seed)
    raise ValueError(
        f"seed must be None, a non-negative int, a SeedSequence or a numpy Generator, "
        f"got {type(seed).__name__}")


def batch_param(name: str, value, batch_size: int, *, minimum: Optional[float] = None,
                strictly_positive: bool = False) -> np.ndarray:
    """Broadcast a scalar or (B,) parameter to a float (B,) array, with validation."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real scalar or an array of shape ({batch_size},)") from exc
    if arr.ndim == 0:
        arr = np.full(batch_size, float(arr))
    elif arr.shape != (batch_size,):
        raise ValueError(
            f"{name} must be a scalar or have shape ({batch_size},) (batch_size), got shape {arr.shape}")
    else:
        arr = arr.copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN/inf), got {value!r}")
    if strictly_positive and np.any(arr <= 0.0):
        raise ValueError(f"{name} must be > 0, got min {arr.min()}")
    if minimum is not None and np.any(arr < minimum):
        raise ValueError(f"{name} must be >= {minimum}, got min {arr.min()}")
    return arr


def w20_from_intensity(intensity: str) -> float:
    """Wind speed at 20 ft W20 [m/s] for an intensity preset name.

    ``intensity``: ``"light"`` (15 kt), ``"moderate"`` (30 kt) or ``"severe"``
    (45 kt), case-insensitive.  Returns W20 in m/s.  Unknown names raise
    ValueError.
    """
    if not isinstance(intensity, str):
        raise ValueError(f"intensity must be a preset name {sorted(INTENSITY_W20_KT)}, got {intensity!r}")
    key = intensity.strip().lower()
    if key not in INTENSITY_W20_KT:
        raise ValueError(
            f"unknown turbulence intensity preset {intensity!r}; expected one of {sorted(INTENSITY_W20_KT)}")
    return INTENSITY_W20_KT[key] * KT_TO_M_S


def dryden_low_altitude_params(altitude_m, w20_m_s, variant: str = "mil_f_8785c"):
    """Low-altitude length scales and intensities of the standard.

    Parameters
    ----------
    altitude_m : float or ndarray
        Altitude above ground [m], >= 0; clamped to [10 ft, 1000 ft].
    w20_m_s : float or ndarray
        Wind speed at 20 ft [m/s], >= 0.
    variant : {"mil_f_8785c", "mil_hdbk_1797"}

    Returns
    -------
    L_m : ndarray (..., 3)
        Length scales (L_u, L_v, L_w) [m] as defined by ``variant``.
    sigma_m_s : ndarray (..., 3)
        Intensities (sigma_u, sigma_v, sigma_w) [m/s].
    h_used_m : ndarray (...)
        Altitude actually used after clamping [m].
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown Dryden variant {variant!r}; expected one of {VARIANTS}")
    h_m = np.asarray(altitude_m, dtype=float)
    w20 = np.asarray(w20_m_s, dtype=float)
    h_ft = np.clip(h_m / FT_TO_M, MIN_ALTITUDE_FT, MAX_ALTITUDE_FT)
    base = 0.177 + 0.000823 * h_ft
    L_u_ft = h_ft / base ** 1.2
    if variant == "mil_f_8785c":
        L_v_ft, L_w_ft = L_u_ft, h_ft
    else:  # MIL-HDBK-1797: L_u = 2 L_v, 2 L_w = h
        L_v_ft, L_w_ft = 0.5 * L_u_ft, 0.5 * h_ft
    sigma_w = 0.1 * w20
    sigma_uv = sigma_w / base ** 0.4
    L_m = np.stack(np.broadcast_arrays(L_u_ft, L_v_ft, L_w_ft), axis=-1) * FT_TO_M
    sigma = np.stack(np.broadcast_arrays(sigma_uv, sigma_uv, sigma_w), axis=-1)
    return L_m, sigma, h_ft * FT_TO_M


def _lyapunov_continuous(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Batched solve of A P + P A^T + Q = 0 for small n (Kronecker form). A, Q: (B,n,n)."""
    B, n, _ = A.shape
    eye = np.eye(n)
    # vec (row-major) of A P + P A^T = (A kron I + I kron A) vec(P)
    K = np.einsum("bij,kl->bikjl", A, eye).reshape(B, n * n, n * n) + \
        np.einsum("ij,bkl->bikjl", eye, A).reshape(B, n * n, n * n)
    P = np.linalg.solve(K, -Q.reshape(B, n * n, 1)).reshape(B, n, n)
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def _psd_sqrt(M: np.ndarray) -> np.ndarray:
    """Batched lower-triangular square root of symmetric PSD matrices (B,n,n).

    Cholesky; for numerically semi-definite matrices (tiny dt relative to the
    filter time constants) fall back to an eigen-decomposition square root with
    negative round-off eigenvalues clipped to zero (then the factor is not
    triangular but still satisfies S S^T = M).
    """
    M = 0.5 * (M + np.swapaxes(M, -1, -2))
    try:
        return np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(M)
        w = np.clip(w, 0.0, None)
        return V * np.sqrt(w)[:, None, :]


class DrydenTurbulence:
    """Batched Dryden turbulence generator (MIL-F-8785C / MIL-HDBK-1797, low altitude).

    Parameters
    ----------
    batch_size : int
        Number ``B`` of independent streams (vehicles / trials), >= 1.
    dt_s : float
        Step [s], > 0; ``step()`` must be called once every ``dt_s``.
    airspeed_m_s : float or (B,) array
        Airspeed V [m/s], >= 0; clamped to >= 1 m/s (hover).
    altitude_m : float or (B,) array
        Altitude above ground h [m], >= 0; clamped to [10 ft, 1000 ft]
        = [3.048 m, 304.8 m].
    w20_m_s : float, (B,) array or preset name
        Wind speed at 20 ft W20 [m/s], >= 0 (0 gives zero turbulence).  A
        string ``"light" | "moderate" | "severe"`` selects 15 / 30 / 45 kt.
    mean_dir_rad : float or (B,) array
        Direction the mean wind blows TOWARD [rad], azimuth from north,
        positive east.  Sets the orientation of the u (along-wind) and v
        (lateral, to the right of u) axes in NED.
    variant : {"mil_f_8785c", "mil_hdbk_1797"}
    seed : None, int, SeedSequence or numpy.random.Generator
        Randomness source.  A Generator is used (and advanced) in place.

    Attributes
    ----------
    sigma_m_s : (B,3) ndarray
        Standard deviations (sigma_u, sigma_v, sigma_w) [m/s] of the output.
    L_m : (B,3) ndarray
        Length scales (L_u, L_v, L_w) [m] as defined by ``variant``.
    tau_s : (B,3) ndarray
        Filter time constants as they appear in the forming filters [s]
        (L_u/V, L_v/V, L_w/V for MIL-F-8785C; L_u/V, 2L_v/V, 2L_w/V for
        MIL-HDBK-1797).
    airspeed_used_m_s, altitude_used_m : (B,) ndarray
        Airspeed and altitude after clamping [m/s], [m].
    state : (B,5) ndarray
        Filter state [u (1), v (2), w (2)] in internal units (integrated
        unit-intensity noise, not m/s); see ``C`` for the output map.
    P_inf : (B,5,5) ndarray
        Stationary state covariance (initial distribution N(0, P_inf)).
    Ad, Sd : (B,5,5) ndarray
        Discrete transition matrix and square root of the discrete noise
        covariance (``Sd @ Sd.T = Qd``), block-diagonal per component.
    C : (B,3,5) ndarray
        Output matrix: (u, v, w) turbulence in the mean-wind frame [m/s] = C x.
    """

    N_STATES = 5

    def __init__(self, batch_size: int, dt_s: float, airspeed_m_s, altitude_m, w20_m_s,
                 mean_dir_rad=0.0, variant: str = "mil_f_8785c", seed: SeedLike = None):
        B, dt = self._check_settings(batch_size, dt_s, variant)
        if isinstance(w20_m_s, str):
            w20_m_s = w20_from_intensity(w20_m_s)

        V = batch_param("airspeed_m_s", airspeed_m_s, B, minimum=0.0)
        h = batch_param("altitude_m", altitude_m, B, minimum=0.0)
        w20 = batch_param("w20_m_s", w20_m_s, B, minimum=0.0)
        psi = batch_param("mean_dir_rad", mean_dir_rad, B)

        self.batch_size = B
        self.dt_s = dt
        self.variant = variant
        self.w20_m_s = w20
        self.mean_dir_rad = psi
        self.airspeed_m_s = V
        self.altitude_m = h
        self.airspeed_used_m_s = np.maximum(V, MIN_AIRSPEED_M_S)
        self.L_m, self.sigma_m_s, self.altitude_used_m = dryden_low_altitude_params(h, w20, variant)

        self._discretise(variant, dt)
        self._output_map(B, psi)

        self._rng = _as_generator(seed)
        self.reset()

    @staticmethod
    def _check_settings(batch_size, dt_s, variant) -> tuple[int, float]:
        """Validate the batch size, step and variant; returns (B, dt [s])."""
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        B = int(batch_size)
        try:
            dt = float(dt_s)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"dt_s must be a positive finite float [s], got {dt_s!r}") from exc
        if not math.isfinite(dt) or dt <= 0.0:
            raise ValueError(f"dt_s must be a positive finite float [s], got {dt_s!r}")
        if not isinstance(variant, str) or variant not in VARIANTS:
            raise ValueError(f"unknown Dryden variant {variant!r}; expected one of {VARIANTS}")
        return B, dt

    def _discretise(self, variant: str, dt: float) -> None:
        """Forming filters, their exact discretisation for ``dt`` [s] and stationary covariance."""
        Vu = self.airspeed_used_m_s
        # Effective length in the forming filter: the handbook writes 2 L_v, 2 L_w.
        L_eff = self.L_m.copy()
        if variant == "mil_hdbk_1797":
            L_eff[:, 1:] *= 2.0
        self.tau_s = L_eff / Vu[:, None]

        A, G, C = self._continuous_model(self.tau_s, self.sigma_m_s, L_eff, Vu)
        q = math.pi  # two-sided intensity of the unit one-sided-PSD white noise
        Qc = q * G @ np.swapaxes(G, -1, -2)
        # The three filters are independent: enforce the block-diagonal structure
        # exactly (removes round-off couplings and any subnormal entries, which
        # would slow the per-step contraction).
        mask = self._block_mask()
        Ad, Qd = self._van_loan(A, Qc, dt)
        self.Ad = Ad * mask
        self.Sd = _psd_sqrt(Qd * mask) * mask
        self.C = C
        self._A = A
        self._Qc = Qc
        self.P_inf = _lyapunov_continuous(A, Qc) * mask
        self._S_inf = _psd_sqrt(self.P_inf) * mask

    def _output_map(self, B: int, psi: np.ndarray) -> None:
        """The mean-wind frame -> NED rotation and the per-step matrices, subnormals flushed."""
        # Rotation mean-wind frame (u, v, w) -> NED: columns are the u, v, w axes.
        c, s = np.cos(psi), np.sin(psi)
        R = np.zeros((B, 3, 3))
        R[:, 0, 0], R[:, 1, 0] = c, s          # u: along the mean wind
        R[:, 0, 1], R[:, 1, 1] = -s, c         # v: to the right of u (NED z down)
        R[:, 2, 2] = 1.0                       # w: down
        self.R_ned_from_uvw = R
        self._M_out = R @ self.C               # (B,3,5): NED turbulence = M x
        self._AdSd = np.concatenate([self.Ad, self.Sd], axis=2)   # (B,5,10) for one contraction
        for arr in (self._AdSd, self._M_out, self._S_inf):
            arr[np.abs(arr) < 1e-250] = 0.0    # flush (near-)subnormals: they slow every step

    # ------------------------------------------------------------------ set-up
    @classmethod
    def from_intensity(cls, intensity: str, batch_size: int, dt_s: float, airspeed_m_s, altitude_m,
                       mean_dir_rad=0.0, variant: str = "mil_f_8785c",
                       seed: SeedLike = None) -> "DrydenTurbulence":
        """Build from a preset name: ``"light"`` / ``"moderate"`` / ``"severe"``
        (W20 = 15 / 30 / 45 kt).  Other arguments as in the constructor
        (airspeed [m/s], altitude [m], direction [rad], dt [s])."""
        return cls(batch_size, dt_s, airspeed_m_s, altitude_m, w20_from_intensity(intensity),
                   mean_dir_rad=mean_dir_rad, variant=variant, seed=seed)

    @staticmethod
    def _block_mask() -> np.ndarray:
        """(5,5) 0/1 mask of the u (1x1), v (2x2), w (2x2) diagonal blocks."""
        m = np.zeros((5, 5))
        m[0, 0] = 1.0
        m[1:3, 1:3] = 1.0
        m[3:5, 3:5] = 1.0
        return m

    @staticmethod
    def _continuous_model(tau, sigma, L_eff, V):
        """Block-diagonal state-space model of the three forming filters.

        tau (B,3) [s], sigma (B,3) [m/s], L_eff (B,3) [m], V (B,) [m/s].
        States: x0 (u lag), x1..x2 (v, controllable canonical), x3..x4 (w).
        """
        B = tau.shape[0]
        A = np.zeros((B, 5, 5))
        G = np.zeros((B, 5, 3))   # one independent unit-PSD white noise per component
        C = np.zeros((B, 3, 5))
        # u: K/(1 + tau s), K = sigma sqrt(2 L/(pi V)) -> x' = -x/tau + n, y = (K/tau) x
        tu = tau[:, 0]
        Ku = sigma[:, 0] * np.sqrt(2.0 * L_eff[:, 0] / (math.pi * V))
        A[:, 0, 0] = -1.0 / tu
        G[:, 0, 0] = 1.0
        C[:, 0, 0] = Ku / tu
        # v, w: K (1 + sqrt3 tau s)/(1 + tau s)^2 = (K/tau^2)(1 + sqrt3 tau s)/(s^2 + 2s/tau + 1/tau^2)
        for row, i0 in ((1, 1), (2, 3)):
            t = tau[:, row]
            K = sigma[:, row] * np.sqrt(L_eff[:, row] / (math.pi * V))
            A[:, i0, i0 + 1] = 1.0
            A[:, i0 + 1, i0] = -1.0 / t ** 2
            A[:, i0 + 1, i0 + 1] = -2.0 / t
            G[:, i0 + 1, row] = 1.0
            C[:, row, i0] = K / t ** 2
            C[:, row, i0 + 1] = math.sqrt(3.0) * K / t
        return A, G, C

    @staticmethod
    def _van_loan(A, Qc, dt):
        """Exact discretisation: Ad = expm(A dt), Qd by Van Loan. A, Qc (B,n,n), dt [s].

        Van Loan's block exponential contains expm(-A h), which overflows /
        cancels when h |A| is large (dt much longer than a filter time
        constant).  It is therefore evaluated on a sub-step h = dt / 2^k with
        h ||A||_inf <= 0.5 and the exact doubling recursion
        Qd(2h) = Ad(h) Qd(h) Ad(h)^T + Qd(h), Ad(2h) = Ad(h)^2 is applied k times.
        """
        B, n, _ = A.shape
        rate = float(np.max(np.abs(A).sum(axis=-1)))       # ||A||_inf [1/s]
        k = max(0, int(math.ceil(math.log2(max(rate * dt / 0.5, 1.0)))))
        h = dt / 2.0 ** k
        M = np.zeros((B, 2 * n, 2 * n))
        M[:, :n, :n] = -A
        M[:, :n, n:] = Qc
        M[:, n:, n:] = np.swapaxes(A, -1, -2)
        F = scipy.linalg.expm(M * h)   # batched over the leading axis
        Ad = np.swapaxes(F[:, n:, n:], -1, -2)
        Qd = Ad @ F[:, :n, n:]
        for _ in range(k):
            Qd = Ad @ Qd @ np.swapaxes(Ad, -1, -2) + Qd
            Ad = Ad @ Ad
        Ad = scipy.linalg.expm(A * dt)
        return Ad, 0.5 * (Qd + np.swapaxes(Qd, -1, -2))

    # ---------------------------------------------------------------- stepping
    def reset(self) -> None:
        """Redraw the filter states from their stationary distribution N(0, P_inf)."""
        e = self._rng.standard_normal((self.batch_size, self.N_STATES))
        self.state = np.einsum("bij,bj->bi", self._S_inf, e)
        self._last = np.einsum("bij,bj->bi", self._M_out, self.state)

    def step(self) -> np.ndarray:
        """Advance all B streams by ``dt_s`` and return the turbulence velocity.

        Returns
        -------
        (B,3) ndarray
            Turbulence velocity in NED [m/s] (north, east, down): u along the
            mean wind direction, v to its right, w down, rotated to NED.
        """
        z = np.empty((self.batch_size, 2 * self.N_STATES))
        z[:, :self.N_STATES] = self.state
        z[:, self.N_STATES:] = self._rng.standard_normal((self.batch_size, self.N_STATES))
        self.state = np.einsum("bij,bj->bi", self._AdSd, z)      # Ad x + Sd e
        self._last = np.einsum("bij,bj->bi", self._M_out, self.state)
        return self._last.copy()

    def current(self) -> np.ndarray:
        """Turbulence velocity (B,3) NED [m/s] at the current state (no step)."""
        return self._last.copy()

    def current_uvw(self) -> np.ndarray:
        """Turbulence (B,3) [m/s] in the mean-wind frame (u along, v right, w down)."""
        return np.einsum("bij,bj->bi", self.C, self.state)

    def sample(self, n_steps: int) -> np.ndarray:
        """Run ``n_steps`` steps; returns (n_steps, B, 3) NED turbulence [m/s]."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ValueError(f"n_steps must be a non-negative integer, got {n_steps!r}")
        out = np.empty((int(n_steps), self.batch_size, 3))
        for k in range(int(n_steps)):
            out[k] = self.step()
        return out

    def __repr__(self) -> str:
        return (f"DrydenTurbulence(B={self.batch_size}, dt_s={self.dt_s}, variant={self.variant!r}, "
                f"sigma_m_s[0]={np.round(self.sigma_m_s[0], 4).tolist()}, "
                f"L_m[0]={np.round(self.L_m[0], 3).tolist()})")
