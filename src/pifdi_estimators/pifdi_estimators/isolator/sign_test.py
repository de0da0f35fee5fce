r"""Loss or gain? The sign test (``isolation.sign_test``) on the settled mean residual.

Eq. 6 assumes a loss, along ``-m_i``; a thrust *gain* on motor j points along ``+m_j``, and
on mirror pairs (``m_j = -m_i``) the two are the same moment. On the settled mean residual
r_bar (:mod:`.severity`), with scores S::

    i = argmax S  (loss on i, score s_loss = S_i)        j = argmin S  (gain on j, s_gain = -S_j)
    tie      = |s_loss - s_gain| < SIGN_TIE_SCORE
    gain     = D_c < 0  if tie  else  s_gain > s_loss

D_c the mean thrust deficit (accelerometer z, > 0 a loss, < 0 a gain; running mean with the
same weights as r_bar), corrected for the vertical-wind error through the yaw axis: an error
e [m/s] in the vertical air-relative wind adds ``c_drag e`` to the deficit and ``C_z e`` to
the yaw residual; a thrust change on motor i adds ``-m_i dF`` to the moments, so with dF
from roll/pitch (the loss hypothesis on i; a gain on the mirror motor predicts the same
yaw)::

    dF  = -(r_bar,xy . m_i,xy) / max(||m_i,xy||^2, 1e-12)           [N]
    e   = (r_bar,z + m_i,z dF) / C_z       (0 where C_z = 0)        [m/s]
    D_c = D_bar - c_drag e                                          [N]

A gain is reported as a negative loss: eq. 7's norm (``isolation.method: paper``) is a
size >= 0 and is negated; the least-squares projection is signed already.
"""
from __future__ import annotations

import numpy as np

SIGN_TIE_SCORE = 0.05   # |s_loss - s_gain| below this: the deficit decides [-]


def corrected_deficit(deficit_n, r_sev, mixer, motor_idx, c_yaw_n_s, c_drag_n_s_m) -> np.ndarray:
    """D_c (B,) [N] of the module docstring: mean deficit (B,) [N], r_bar (B,3) [N m],
    mixer (3,N) [m], loss hypothesis (B,), C_z (B,) [N s], c_drag [N s/m]."""
    m = mixer[:, motor_idx].T                                         # (B, 3) moment per newton of motor i
    mxy2 = np.maximum((m[:, :2] ** 2).sum(axis=1), 1e-12)
    d_f = -(r_sev[:, :2] * m[:, :2]).sum(axis=1) / mxy2              # loss [N] seen in roll/pitch
    ok = c_yaw_n_s != 0.0                                             # no yaw coupling: no correction
    e = np.where(ok, (r_sev[:, 2] + m[:, 2] * d_f) / np.where(ok, c_yaw_n_s, 1.0), 0.0)   # [m/s]
    return deficit_n - c_drag_n_s_m * e


class SignTest:
    """The sign test of the module docstring. ``deficit_sev`` (B,) [N] D_bar, ``gain`` (B,)
    bool: a gain is reported. ``signed_size``: the severity is signed already (projection)."""

    def __init__(self, mixer, c_drag_n_s_m: float, batch_size: int, signed_size: bool):
        B = int(batch_size)
        self.mixer, self.c_drag_n_s_m, self.B = mixer, c_drag_n_s_m, B
        self.signed_size = signed_size
        self.deficit_sev = np.zeros(B)
        self.gain = np.zeros(B, dtype=bool)

    def decide(self, settled, w, scores, refined, thrust_deficit_n, keep, r_sev, c_yaw_n_s) -> np.ndarray:
        """One settled sample: updates D_bar (weights w (B,1)) and ``gain`` on the ``settled``
        rows not in ``keep`` (a complete failure already declared); returns the motor (B,),
        ``refined`` (eq. 6 on r_bar, ``scores``) or, for a gain, the gain hypothesis j."""
        dfc = np.asarray(thrust_deficit_n, dtype=float)
        self.deficit_sev = np.where(settled, (1 - w[:, 0]) * self.deficit_sev + w[:, 0] * dfc, 0.0)
        best_gain = np.argmin(scores, axis=1)
        s_loss = np.take_along_axis(scores, refined[:, None], 1)[:, 0]
        s_gain = -np.take_along_axis(scores, best_gain[:, None], 1)[:, 0]
        tie = np.abs(s_loss - s_gain) < SIGN_TIE_SCORE
        d_c = corrected_deficit(self.deficit_sev, r_sev, self.mixer, refined, c_yaw_n_s, self.c_drag_n_s_m)
        gain = np.where(tie, d_c < 0.0, s_gain > s_loss)
        self.gain = np.where(settled & ~keep, gain, False)
        return np.where(self.gain, best_gain, refined)

    def clear(self) -> None:
        """Nothing settled: no deficit mean, no gain."""
        if self.deficit_sev.any():
            self.deficit_sev = np.zeros(self.B)
        if self.gain.any():
            self.gain = np.zeros(self.B, dtype=bool)

    def sign(self, sev_n: np.ndarray, frac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 7's (delta_f [N], fraction) with a gain as a negative loss."""
        if self.signed_size or not self.gain.any():
            return sev_n, frac
        return np.where(self.gain, -sev_n, sev_n), np.where(self.gain, -frac, frac)
