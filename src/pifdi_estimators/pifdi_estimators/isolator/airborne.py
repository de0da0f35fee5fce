r"""The airborne gate (``airborne.min_thrust_fraction`` > 0): no declaration on the ground.

A flight log holds the ground segments too: motors spinning up, sitting on the ground, the
landing. The DOB then reads the ground's reaction as a moment and the residual is no fault's.
Per vehicle, at stamp t [s], with the motor commands f_cmd (B, N) [N] and the weight m g [N]::

    up(t)       = sum_i f_cmd,i >= min_thrust_fraction m g         commanded total thrust
    t_up        = start of the current run of up                   (inf outside one)
    airborne(t) = up(t) and t - t_up >= settle_s                   (airborne.settle_s [s])

so a take-off counts only ``settle_s`` after the thrust first reaches the fraction, and a
drop below it (landing, ground contact) resets the gate. The isolator's detector is enabled
only where airborne (with ``armed`` and the saturation guard), so no debounce count or CUSUM
sum builds up on the ground; the online C_moment learns only where airborne. Off
(``min_thrust_fraction`` 0, the simulator) the gate is absent: always airborne.
"""
from __future__ import annotations

import numpy as np


class AirborneGate:
    """The gate of the module docstring, from the ``airborne`` section and the weight
    ``weight_n`` = m g [N]. State (B,): ``up_start_s`` (t_up [s]), ``airborne`` (bool)."""

    def __init__(self, airborne, weight_n: float, batch_size: int):
        B = int(batch_size)
        self.min_thrust_n = airborne.min_thrust_fraction * weight_n
        self.settle_s = airborne.settle_s
        self._settle_tol_s = self.settle_s - 1e-9
        self.up_start_s = np.full(B, np.inf)
        self.airborne = np.zeros(B, dtype=bool)

    def step(self, t_s: float, f_cmd_n) -> np.ndarray:
        """(B,) bool: airborne at stamp t_s [s], given the motor commands (B,N) [N]."""
        if f_cmd_n is None:
            raise ValueError("airborne.min_thrust_fraction > 0 needs the motor commands (f_cmd_n): "
                             "the airborne gate compares their sum with the weight")
        t = float(t_s)
        up = np.add.reduce(np.asarray(f_cmd_n, dtype=float), axis=1) >= self.min_thrust_n
        # the start is inf outside a run, so min() keeps a run's first sample
        self.up_start_s = np.where(up, np.minimum(self.up_start_s, t), np.inf)
        self.airborne = t - self.up_start_s >= self._settle_tol_s
        return self.airborne


def make_airborne_gate(airborne, weight_n: float, batch_size: int) -> AirborneGate | None:
    """The airborne gate of the ``airborne`` section, None (absent) when ``min_thrust_fraction`` is 0."""
    if airborne.min_thrust_fraction <= 0:
        return None
    return AirborneGate(airborne, weight_n, batch_size)
