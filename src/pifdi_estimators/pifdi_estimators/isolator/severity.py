r"""Eq. 7's severity on the settled mean residual, and the isolation refined on it.

At the detection the motor is latched (argmax of eq. 6 on the smoothed residual). Once
the DOB has settled, ``severity_delay_s`` [s] after the detection, the severity uses the
running mean of d_fault since then, which averages turbulence out: over at most
``severity_window_s`` [s], then a moving exponential average with that time constant.
Per settled vehicle, with ``n_max = max(1, severity_window_s / dt)``::

    n_k      = min(n_{k-1} + 1, n_max)            (n = 0 while not settled)
    w_k      = 1 / max(n_k, 1)
    r_bar_k  = (1 - w_k) r_bar_{k-1} + w_k d_fault_k             [N m]
    f_bar_k  = (1 - w_k) f_bar_{k-1} + w_k f_model_k             [N], modelled thrusts

and eq. 7's fraction is the mean loss over the mean thrust of the same window::

    delta_f  = ||r_bar|| / ||m_i||            (eq. 7; isolation.method: paper)
    delta_f  = -(W r_bar) . (W m_i) / ||W m_i||^2    (weighted_projection: least squares)
    fraction = delta_f / f_bar,i

The fraction is taken against a floor of the motor's thrust, ``f_floor`` [N] (the stage's:
COMPLETE_IDLE_FRACTION of the hover thrust, the thrust below which a motor counts as no
longer commanded)::

    fraction = delta_f / max(f_i, f_floor)

A motor commanded to about 0 (the allocation idles it, a logged output that is not the
mixer's command) would otherwise give a fraction of 0 / 0 (NaN) or of a finite loss over a
vanishing thrust (1e5). Above the floor nothing changes. The fraction is NaN only without
motor commands (f_model None) or for a non-finite residual.

The isolation is re-evaluated on r_bar (more evidence, same rule): i = argmax_i S_i(r_bar).
Before the severity settles, and for vehicles with nothing detected, r_smooth and the
modelled thrust of the moment are used instead.
"""
from __future__ import annotations

import numpy as np

from ..isolation import MixerIsolation, isolate


def loss_size_of(iso: MixerIsolation, f_floor_n: float = 0.0):
    """Eq. 7 (``iso`` without weights) or its weighted least-squares twin, as a function
    ``(r (B,3) [N m], motor (B,), f_model (B,N) [N] or None) -> (delta_f (B,) [N], fraction (B,))``,
    the fraction against max(f_model, ``f_floor_n`` [N]) (module docstring; 0: no floor, the
    fraction is NaN where the thrust is not positive)."""
    size = iso.severity if iso.weights is None else iso.severity_projection
    if f_floor_n <= 0:
        return size
    return FlooredLossSize(size, f_floor_n)


class FlooredLossSize:
    """Eq. 7 (or its twin) ``size`` with the thrust floored at ``f_floor_n`` [N]."""

    def __init__(self, size, f_floor_n: float):
        self.size = size
        self.f_floor_n = float(f_floor_n)

    def __call__(self, r, motor, f_model):
        """(delta_f (B,) [N], fraction (B,)) of residual r (B,3) [N m] for ``motor`` (B,)."""
        if f_model is None:
            return self.size(r, motor, None)
        return self.size(r, motor, np.maximum(f_model, self.f_floor_n))


class SettledSeverity:
    """The settled mean of the module docstring, from the ``isolation`` section
    (``severity_delay_s``, ``severity_window_s``). ``r_sev`` (B,3) [N m] r_bar,
    ``f_sev`` (B,N) [N] f_bar, ``n_sev`` (B,) n."""

    def __init__(self, isolation, iso: MixerIsolation, batch_size: int, n_motors: int):
        B = int(batch_size)
        self.delay_s = isolation.severity_delay_s
        self.window_s = isolation.severity_window_s
        self.iso = iso
        self.B = B
        self.r_sev = np.zeros((B, 3))
        self.f_sev = np.zeros((B, n_motors))
        self.n_sev = np.zeros(B)

    def settled(self, t: float, detected: np.ndarray, detection_time_s: np.ndarray) -> np.ndarray:
        """(B,) bool: detected, and at least ``severity_delay_s`` since the detection."""
        return detected & (t >= detection_time_s + self.delay_s - 1e-9)

    def update(self, dt: float, settled: np.ndarray, d_fault, r_smooth, f_model):
        """One sample of the running means on the ``settled`` rows (zero elsewhere). Returns
        the residual and thrusts eq. 7 uses (r_bar, f_bar where settled; r_smooth, f_model
        elsewhere) and the weight w (B,1)."""
        n_max = max(1.0, self.window_s / dt)
        self.n_sev = np.where(settled, np.minimum(self.n_sev + 1, n_max), 0.0)
        w = np.where(settled, 1.0 / np.maximum(self.n_sev, 1.0), 0.0)[:, None]
        rows = settled[:, None]
        self.r_sev = np.where(rows, (1 - w) * self.r_sev + w * d_fault, 0.0)
        r = np.where(rows, self.r_sev, r_smooth)
        f = f_model
        if f_model is not None:   # (w = 1 at the first settled sample)
            self.f_sev = np.where(rows, (1 - w) * self.f_sev + w * f_model, 0.0)
            f = np.where(rows, self.f_sev, f_model)
        return r, f, w

    def clear(self, r_smooth, f_model):
        """Nothing settled: the running mean is zero; eq. 7 uses r_smooth and f_model."""
        if self.n_sev.any() or self.r_sev.any():
            self.n_sev, self.r_sev = np.zeros(self.B), np.zeros((self.B, 3))
        return r_smooth, f_model

    def refine(self) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 6 on r_bar: its scores (B,N) and its argmax (B,)."""
        scores = self.iso.scores(self.r_sev)
        return scores, isolate(scores)
