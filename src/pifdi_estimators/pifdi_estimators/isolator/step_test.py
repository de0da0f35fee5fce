r"""The step test (``direction_test.step_limit`` > 0): an abrupt change along a motor's signature.

The direction test's CUSUMs add up a residual that *sits* above their drift; the learners
(the online trim above all, 0.5 s) take a small loss in within a few hundred milliseconds,
so a 5-10 % loss, which steps the whitened residual along its motor's signature ``z_i`` by
about 3-4 noise standard deviations in 50-100 ms, is gone before a drift of 2.75-3.5 has
added much of it. What tells such a loss from the unmodelled moment of a gust is how fast it
comes: a rotor loses its thrust within its lag, a gust's moment error grows over a second.
Per vehicle and motor, with ``z_i`` the direction test's whitened residual (its module)::

    f_i <- f_i + a_f (z_i - f_i),   a_f = 1 - exp(-dt / step_fast_s)      fast mean of z_i
    s_i <- s_i + a_s (z_i - s_i),   a_s = 1 - exp(-dt / step_slow_s)      slow mean of z_i
    D_i  = f_i - s_i                                   the recent change of z_i [-]
    fire  when max_i D_i > step_limit,  motor = argmax_i D_i

While not enabled (unarmed, on the ground, saturated) both means follow z_i (D = 0), and the
test fires and suspects only once enabled for ``step_slow_s`` without a break (the slow mean's
memory), so arming or a release, and the learners' own settling after them, do not show as a
step. A ramp of slope ``c`` [1/s] settles at
``D = c (step_slow_s - step_fast_s)``; a step of size ``A`` peaks near ``A`` (less the part
the learners and the fast mean's lag take off).

Suspicion: while ``max_i D_i > step_freeze_fraction step_limit`` the learners freeze as for
the direction test, so a step that the test has not yet declared is not learnt away.

Off (``step_limit`` 0, the default) it is absent: :func:`make_step_test` gives None and the
direction test is built without it (:mod:`.direction_test`).
"""
from __future__ import annotations

import math

import numpy as np


class StepTest:
    """The test of the module docstring, batch B, N motors. State: ``fast``, ``slow`` (B, N) [-]."""

    def __init__(self, direction_test, batch_size: int, n_motors: int):
        self.limit = float(direction_test.step_limit)
        self.fast_s = float(direction_test.step_fast_s)
        self.slow_s = float(direction_test.step_slow_s)
        self.freeze_fraction = float(direction_test.step_freeze_fraction)
        self.B, self.N = int(batch_size), int(n_motors)
        self.fast = np.zeros((self.B, self.N))
        self.slow = np.zeros((self.B, self.N))
        self.change = np.zeros((self.B, self.N))        # D (B, N) of the last sample
        self.on_s = np.zeros(self.B)                    # time enabled without a break [s]
        self._ready = np.zeros(self.B, dtype=bool)      # on_s >= slow_s
        self._peak = np.zeros(self.B)                   # max_i D_i of the last sample
        self._gains: dict[float, tuple[float, float]] = {}

    def _gain(self, dt_s: float) -> tuple[float, float]:
        g = self._gains.get(dt_s)
        if g is None:
            g = self._gains[dt_s] = (1.0 - math.exp(-dt_s / self.fast_s), 1.0 - math.exp(-dt_s / self.slow_s))
        return g

    def step(self, dt_s: float, z, en) -> tuple[np.ndarray, np.ndarray]:
        """One update on z (B, N) [-] where ``en`` (B,) bool; (fired (B,) bool, motor (B,) 0-based)."""
        a_f, a_s = self._gain(dt_s)
        on = en[:, None]
        self.fast = np.where(on, self.fast + a_f * (z - self.fast), z)
        self.slow = np.where(on, self.slow + a_s * (z - self.slow), z)
        self.on_s = np.where(en, self.on_s + dt_s, 0.0)
        self._ready = self.on_s >= self.slow_s
        self.change = self.fast - self.slow
        motor = np.argmax(self.change, axis=1)
        self._peak = self.change[np.arange(self.B), motor]
        return self._ready & (self._peak > self.limit), motor

    def suspects(self) -> np.ndarray:
        """(B,) bool: the step seen so far is above ``step_freeze_fraction`` of the limit."""
        return self._ready & (self._peak > self.freeze_fraction * self.limit)


def make_step_test(direction_test, batch_size: int, n_motors: int) -> StepTest | None:
    """The step test of the ``direction_test`` section, or None when ``step_limit`` is 0."""
    if direction_test.step_limit <= 0:
        return None
    return StepTest(direction_test, batch_size, n_motors)
