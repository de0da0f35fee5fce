r"""Between the flight controller's thrust commands and the rotors: the ESC and motor chain.

The estimators see the command ``f_cmd`` [N] the controller issued; the truth rotors
follow, per trial::

    u     = sqrt(clip(f_cmd, 0, f_max) / f_max)          throttle (thrust ~ throttle^2)
    u_q   = round(u / du) du                              PWM quantisation, du = truth.throttle_resolution
    f_tgt = k_i f_max u_q^2                               k_i = truth.thrust_scale of motor i

and the rotor lag (:mod:`~pifdi_sim.plant.dynamics`) follows ``f_tgt`` issued
``truth.motor_latency_s`` earlier, rounded to the integration step (commands are issued
once per IMU sample and held). f_max is the nominal per-motor maximum. Trials with du = 0
are not quantised, with k_i = 1 not scaled, with no latency not delayed: their rotors get
the command's own numbers.

:meth:`Actuators.build` returns None when no trial has any of these on, and the
simulation then hands the command to the rotors as before.
"""
from __future__ import annotations

import numpy as np

from .variation import TrialValues


class Actuators:
    """Batched command path (module docstring). ``delay_steps`` (B,) int sim steps of latency,
    ``resolution`` (B, 1) throttle step or None, ``thrust_scale`` (B, N) or None."""

    def __init__(self, delay_steps: np.ndarray, resolution, thrust_scale, f_max_n: float, substeps: int,
                 f_target0: np.ndarray):
        self.delay = np.asarray(delay_steps, dtype=int)
        self.res, self.k = resolution, thrust_scale
        self.f_max_n, self.S = float(f_max_n), int(substeps)
        B = self.delay.size
        self.rows = np.arange(B)
        self.H = int(-(-int(self.delay.max()) // self.S)) + 2 if B else 1    # history length in IMU samples
        self.hist = np.repeat(np.asarray(f_target0, dtype=float)[None], self.H, axis=0)
        self.k_now = -1                                              # index of the last command pushed
        self._delayed = bool(np.any(self.delay > 0))

    @classmethod
    def build(cls, values: TrialValues, f_max_n: float, dt_sim_s: float, substeps: int,
              f_target0: np.ndarray) -> "Actuators | None":
        """None when no trial has latency, quantisation or a thrust-coefficient error."""
        lat = values.column("truth.motor_latency_s")[:, 0]
        res = values.column("truth.throttle_resolution")
        k = values.column("truth.thrust_scale")
        if not (np.any(lat > 0) or np.any(res > 0) or np.any(k != 1.0)):
            return None
        return cls(np.rint(lat / dt_sim_s).astype(int), res if np.any(res > 0) else None,
                   k if np.any(k != 1.0) else None, f_max_n, substeps, f_target0)

    def target(self, f_cmd: np.ndarray) -> np.ndarray:
        """The thrust (B, N) [N] a command makes the rotors aim at (quantised, scaled), no delay."""
        f = f_cmd
        if self.res is not None:
            fm = self.f_max_n
            step = np.where(self.res > 0, self.res, 1.0)
            u = np.sqrt(np.clip(f, 0.0, fm) / fm)
            f = np.where(self.res > 0, fm * (np.rint(u / step) * step) ** 2, f)
        if self.k is not None:
            f = self.k * f
        return f

    def push(self, f_cmd: np.ndarray) -> None:
        """The controller issued ``f_cmd`` (B, N) [N] at this IMU sample."""
        self.k_now += 1
        self.hist[self.k_now % self.H] = self.target(f_cmd)

    def command(self, j: int) -> np.ndarray:
        """What the rotors follow (B, N) [N] at sub-step ``j`` of the current IMU sample: the
        target issued at the last sample at or before (now - latency); before the first, the trim."""
        k = self.k_now
        if not self._delayed:
            return self.hist[k % self.H]
        m = (k * self.S + j - self.delay) // self.S                  # the sample whose command applies
        return self.hist[m % self.H, self.rows]
