r"""The direction test (``direction_test.drift`` > 0): a CUSUM along each motor's loss signature.

The whitened test adds the residual's three axes, noise and signal alike, into one norm and
decides on one sample. A loss of thrust on motor i has a known direction, ``-m_i`` (the
mixer column, eq. 5), and persists. Per vehicle, body FRD, with ``r`` the detector's
residual (after the online trim), ``sigma_a`` the whitened test's per-axis noise (its online
rms, floored at the threshold's level; :mod:`.whitened`) and ``M`` the mixer (3, N) [m]::

    a_i  = -M[:, i] / sigma                         motor i's loss signature, whitened
    z_i  = a_i . (r / sigma) / ||a_i||              the residual along it [-], ~ N(0, 1) in noise
    g_i <- max(0, g_i + (z_i - nu) dt)              while enabled; 0 where not       [s]
    fire  when max_i g_i > h,  motor = argmax_i g_i

``nu = direction_test.drift`` [-] (in noise standard deviations), ``h =
direction_test.limit_s`` [s]. This is the CUSUM of a one-degree-of-freedom test per motor (the
generalised likelihood ratio for a step along a known direction): a residual that sits a few
standard deviations along one motor's signature, below the whitened test's ``k``, adds up;
zero-mean noise with ``nu`` above its typical excursion does not. Unlike the CUSUM on the
norm (``detector.sequential``) the statistic has zero mean in noise.

Suspicion: while ``max_i g_i > direction_test.freeze_fraction h`` the learners (online trim,
C_moment / trim RLS, the whitened and noise-scaled rms) are frozen as they are after a
detection, so a small persistent loss is not learnt away as trim while the evidence builds.

Off (``drift`` 0, the default) it is absent (:class:`NoDirectionTest`: never fires, suspects
nothing).
"""
from __future__ import annotations

import numpy as np


class DirectionTest:
    """The test of the module docstring, batch B, N motors. State: ``g`` (B, N) [s]."""

    def __init__(self, direction_test, mixer, batch_size: int):
        self.nu = float(direction_test.drift)
        self.h_s = float(direction_test.limit_s)
        self.freeze_fraction = float(direction_test.freeze_fraction)
        self.M = np.asarray(mixer, dtype=float)                 # (3, N) [m]
        self.M2 = self.M * self.M
        self.B = int(batch_size)
        self.g = np.zeros((self.B, self.M.shape[1]))

    def z(self, r_n_m, sigma_n_m) -> np.ndarray:
        """z (B, N) [-]: the residual (B,3) [N m] along each motor's whitened loss signature,
        with the per-axis noise sigma (B,3) [N m] (inf: an axis left out)."""
        s2inv = 1.0 / (sigma_n_m * sigma_n_m)                   # (B,3) [1/(N m)^2], 0 where inf
        num = -(r_n_m * s2inv) @ self.M                         # (B,N)
        den = np.sqrt(s2inv @ self.M2)
        return num / np.maximum(den, 1e-300)

    def step(self, dt_s: float, r_n_m, sigma_n_m, enabled) -> tuple[np.ndarray, np.ndarray]:
        """One update; (fired (B,) bool, motor (B,) 0-based: the largest g)."""
        z = self.z(r_n_m, sigma_n_m)
        g = np.maximum(0.0, self.g + (z - self.nu) * dt_s)
        en = np.broadcast_to(np.asarray(enabled, dtype=bool), (self.B,))
        self.g = np.where(en[:, None], g, 0.0)
        motor = np.argmax(self.g, axis=1)
        return self.g[np.arange(self.B), motor] > self.h_s, motor

    def frozen(self, detected) -> np.ndarray:
        """(B,) bool: the learners freeze here: detected, or suspected (module docstring)."""
        return np.asarray(detected, dtype=bool) | (self.g.max(axis=1) > self.freeze_fraction * self.h_s)


class NoDirectionTest:
    """``direction_test.drift`` 0: fires never, suspects nothing."""

    def __init__(self, batch_size: int):
        self._never = np.zeros(int(batch_size), dtype=bool)
        self._none = np.zeros(int(batch_size), dtype=int)

    def step(self, dt_s, r_n_m, sigma_n_m, enabled):
        return self._never, self._none

    def frozen(self, detected):
        return detected


def make_direction_test(direction_test, mixer, batch_size: int) -> DirectionTest | NoDirectionTest:
    """The direction test of the ``direction_test`` section (a null object when off)."""
    if direction_test.drift <= 0:
        return NoDirectionTest(batch_size)
    return DirectionTest(direction_test, mixer, batch_size)
