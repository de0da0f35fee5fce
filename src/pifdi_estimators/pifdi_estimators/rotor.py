"""Nominal rotor-lag model: commanded thrust -> produced thrust.

First-order lag ``f_dot = (f_cmd - f) / tau_m`` integrated exactly for a command held
over the sample (zero-order hold)::

    f_k = alpha f_{k-1} + (1 - alpha) f_cmd_{k-1},   alpha = exp(-dt / tau_m)

Because the lag is linear it can be applied to per-motor thrusts [N] or to the
thrust/torque wrench ``A f`` [N, N m] with the same result.
"""
from __future__ import annotations

import numpy as np

from ._checks import batch_array, positive_dt


class RotorLag:
    """Batched first-order lag. ``value`` (B, n) is the modelled produced quantity."""

    def __init__(self, batch_size: int, width: int, tau_s: float):
        if tau_s <= 0:
            raise ValueError(f"rotor time constant must be > 0 s, got {tau_s}")
        self.batch_size, self.width, self.tau_s = int(batch_size), int(width), float(tau_s)
        self.value: np.ndarray | None = None
        self._cmd_prev: np.ndarray | None = None
        self._alpha: dict[float, float] = {}       # exp(-dt / tau) per dt seen

    def reset(self) -> None:
        self.value = None
        self._cmd_prev = None

    def step(self, dt_s: float, cmd: np.ndarray) -> np.ndarray:
        """Advance to the current sample and return the produced value there.

        ``cmd`` is the command issued *at* this sample; it takes effect from now on, so the
        value returned here is driven by the previous command. The first call starts in
        steady state (value = cmd).
        """
        cmd = batch_array(cmd, "command", self.batch_size, (self.width,))
        if self.value is None:
            self.value = cmd.copy()
        else:
            alpha = self._alpha.get(dt_s)
            if alpha is None:
                alpha = self._alpha[dt_s] = np.exp(-positive_dt(dt_s) / self.tau_s)
            self.value = alpha * self.value + (1.0 - alpha) * self._cmd_prev
        self._cmd_prev = cmd.copy()
        return self.value

    @property
    def rate(self) -> np.ndarray | None:
        """d value / dt (B, n) [unit/s] over the next sample: (command - value) / tau (None
        before the first step)."""
        return None if self.value is None else (self._cmd_prev - self.value) / self.tau_s
