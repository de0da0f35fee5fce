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

**In steady air** (``direction_test.steady_drift`` > 0, :class:`SteadyAirDirectionTest`): a
second CUSUM on the same z_i, with its own drift and limit (``steady_drift``, ``steady_limit_s``,
smaller than the first's), that runs only where the whitened test's model terms are a small
part of its variance (the wind-moment law's uncertainty at the regressor's departure from its
mean, :class:`~.whitened.ModelAwareWhitenedTest`)::

    share = min_a  max(v_a, floor_a^2) / sigma_a^2            1 in steady air, < 1 in a gust
    g2_i <- max(0, g2_i + (z_i - nu2) dt)   while enabled and share >= steady_noise_share; else 0
    fire  when max_i g2_i > h2 as well

A 5-10 % loss steps z along its motor's signature by about 3-4 (the 50 ms mean, against a noise
sd of 0.4 there), and the learners take it in within a few hundred milliseconds unless
something suspects it first; a gust's unmodelled moment, which the low drift would add up as
well, mostly comes with a regressor away from its mean. The learners also freeze while
``max_i g2_i > steady_freeze_fraction h2``: not sooner, since a frozen online trim stops taking
in a gust's slow rise where the share stays near 1, and the low drift then adds that up
(docs/realistic.md, "A second CUSUM in steady air").

**A step** (``direction_test.step_limit`` > 0, :class:`StepDirectionTest`): the same z_i
also feed the step test of :mod:`.step_test` (a fast mean less a slow one), which declares
and suspects beside the CUSUMs.

Off (``drift`` 0, the default) it is absent (:class:`NoDirectionTest`: never fires, suspects
nothing).
"""
from __future__ import annotations

import numpy as np

from .step_test import StepTest, make_step_test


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
        en = np.broadcast_to(np.asarray(enabled, dtype=bool), (self.B,))
        return self._cusums(dt_s, self.z(r_n_m, sigma_n_m), en)

    def _cusums(self, dt_s: float, z, en) -> tuple[np.ndarray, np.ndarray]:
        """The CUSUMs' update on z (B, N) where ``en`` (B,); (fired, motor) as :meth:`step`."""
        self.g, fired, motor = _cusum(self.g, z, self.nu, self.h_s, dt_s, en)
        return fired, motor

    def frozen(self, detected) -> np.ndarray:
        """(B,) bool: the learners freeze here: detected, or suspected (module docstring)."""
        return np.asarray(detected, dtype=bool) | (self.g.max(axis=1) > self.freeze_fraction * self.h_s)


class SteadyAirDirectionTest(DirectionTest):
    """The direction test with its steady-air CUSUM (module docstring). ``whitened`` is the
    whitened test whose ``noise_share`` (B,) gates it. State: ``g2`` (B, N) [s]."""

    def __init__(self, direction_test, mixer, batch_size: int, whitened):
        super().__init__(direction_test, mixer, batch_size)
        self.nu2 = float(direction_test.steady_drift)
        self.h2_s = float(direction_test.steady_limit_s)
        self.share_min = float(direction_test.steady_noise_share)
        self.freeze2 = float(direction_test.steady_freeze_fraction)
        self.whitened = whitened
        self.g2 = np.zeros_like(self.g)

    def _cusums(self, dt_s: float, z, en) -> tuple[np.ndarray, np.ndarray]:
        fired, motor = super()._cusums(dt_s, z, en)
        steady = en & (self.whitened.noise_share >= self.share_min)
        self.g2, fired2, motor2 = _cusum(self.g2, z, self.nu2, self.h2_s, dt_s, steady)
        return fired | fired2, np.where(fired, motor, motor2)

    def frozen(self, detected) -> np.ndarray:
        return (super().frozen(detected)
                | (self.g2.max(axis=1) > self.freeze2 * self.h2_s))


class StepDirectionTest:
    """A direction test (either class above) with the step test on its z (module docstring):
    it fires when either does (the CUSUMs' motor first) and suspects when either does."""

    def __init__(self, inner: DirectionTest, step_test: StepTest):
        self.inner, self.step_test = inner, step_test

    def step(self, dt_s: float, r_n_m, sigma_n_m, enabled) -> tuple[np.ndarray, np.ndarray]:
        inner = self.inner
        en = np.broadcast_to(np.asarray(enabled, dtype=bool), (inner.B,))
        z = inner.z(r_n_m, sigma_n_m)
        fired, motor = inner._cusums(dt_s, z, en)
        fired_s, motor_s = self.step_test.step(dt_s, z, en)
        return fired | fired_s, np.where(fired, motor, motor_s)

    def frozen(self, detected) -> np.ndarray:
        return self.inner.frozen(detected) | self.step_test.suspects()


def _cusum(g, z, nu: float, h_s: float, dt_s: float, en) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One CUSUM update g <- max(0, g + (z - nu) dt), reset to 0 where not ``en`` (B,):
    (new g (B, N), fired (B,) where max_i g_i > h_s, motor (B,) argmax_i g_i)."""
    g = np.where(en[:, None], np.maximum(0.0, g + (z - nu) * dt_s), 0.0)
    motor = np.argmax(g, axis=1)
    return g, g[np.arange(g.shape[0]), motor] > h_s, motor


class NoDirectionTest:
    """``direction_test.drift`` 0: fires never, suspects nothing."""

    def __init__(self, batch_size: int):
        self._never = np.zeros(int(batch_size), dtype=bool)
        self._none = np.zeros(int(batch_size), dtype=int)

    def step(self, dt_s, r_n_m, sigma_n_m, enabled):
        return self._never, self._none

    def frozen(self, detected):
        return detected


def make_direction_test(direction_test, mixer, batch_size: int,
                        whitened=None) -> DirectionTest | StepDirectionTest | NoDirectionTest:
    """The direction test of the ``direction_test`` section (a null object when off); with
    ``steady_drift`` > 0 its steady-air CUSUM, gated by ``whitened`` (the stage's whitened test,
    which must be model-aware: it raises ValueError otherwise); with ``step_limit`` > 0 the
    step test beside it."""
    if direction_test.drift <= 0:
        return NoDirectionTest(batch_size)
    if direction_test.steady_drift <= 0:
        test = DirectionTest(direction_test, mixer, batch_size)
    elif not hasattr(whitened, "noise_share"):
        raise ValueError("direction_test.steady_drift needs the model-aware whitened test "
                         "(whitened_test.wind_moment_uncertainty > 0)")
    else:
        test = SteadyAirDirectionTest(direction_test, mixer, batch_size, whitened)
    step = make_step_test(direction_test, batch_size, test.M.shape[1])
    return test if step is None else StepDirectionTest(test, step)
