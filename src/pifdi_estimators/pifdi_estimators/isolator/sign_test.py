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

**At the declaration**, before r_bar exists, the same question is asked of the samples that
triggered it: D_above, the mean deficit over the run of samples whose statistic is above the
threshold while detection is enabled (armed, airborne, not inhibited; reset at every other
sample: on the ground the ground's reaction reads as a large negative deficit), with dF from
the smoothed residual r. It is not corrected through yaw: the yaw residual is still in the
DOB's transient then, and where C_z is near zero (a vehicle identified without wind) the
correction's division by C_z would swamp the deficit. On a tie the loss hypothesis (eq. 6, the prior: a loss is the
common fault) is kept unless the deficit is clearly that of a gain on the mirror motor::

    gain_declared = tie  and  dF > 0  and  D_above < -GAIN_EVIDENCE dF

A loss on i predicts D_c = +dF, a gain on the mirror motor -dF; half way to the gain's
prediction is the evidence asked. The declared motor and kind then hold until r_bar
settles, when the settled test above takes over.
"""
from __future__ import annotations

import numpy as np

SIGN_TIE_SCORE = 0.05   # |s_loss - s_gain| below this: the deficit decides [-]
GAIN_EVIDENCE = 0.5     # at the declaration, a gain needs D_c < -GAIN_EVIDENCE dF [-]


def loss_in_roll_pitch(r_sev, mixer, motor_idx) -> np.ndarray:
    """dF (B,) [N] of the module docstring: the loss on motor ``motor_idx`` (B,) that the
    roll/pitch of the residual ``r_sev`` (B,3) [N m] shows; mixer (3,N) [m]."""
    m = mixer[:, motor_idx].T                                         # (B, 3) moment per newton of motor i
    mxy2 = np.maximum((m[:, :2] ** 2).sum(axis=1), 1e-12)
    return -(r_sev[:, :2] * m[:, :2]).sum(axis=1) / mxy2


def corrected_deficit(deficit_n, r_sev, mixer, motor_idx, c_yaw_n_s, c_drag_n_s_m) -> np.ndarray:
    """D_c (B,) [N] of the module docstring: mean deficit (B,) [N], r_bar (B,3) [N m],
    mixer (3,N) [m], loss hypothesis (B,), C_z (B,) [N s], c_drag [N s/m]."""
    m = mixer[:, motor_idx].T
    d_f = loss_in_roll_pitch(r_sev, mixer, motor_idx)                 # loss [N] seen in roll/pitch
    ok = c_yaw_n_s != 0.0                                             # no yaw coupling: no correction
    e = np.where(ok, (r_sev[:, 2] + m[:, 2] * d_f) / np.where(ok, c_yaw_n_s, 1.0), 0.0)   # [m/s]
    return deficit_n - c_drag_n_s_m * e


def _tie_and_gain_motor(scores, loss_motor):
    """(tie (B,) bool, gain hypothesis j (B,)) for the loss hypothesis ``loss_motor``."""
    best_gain = np.argmin(scores, axis=1)
    s_loss = np.take_along_axis(scores, loss_motor[:, None], 1)[:, 0]
    s_gain = -np.take_along_axis(scores, best_gain[:, None], 1)[:, 0]
    return np.abs(s_loss - s_gain) < SIGN_TIE_SCORE, best_gain, s_gain > s_loss


class SignTest:
    """The sign test of the module docstring. ``deficit_sev`` (B,) [N] D_bar, ``gain`` (B,)
    bool: a gain is reported. ``signed_size``: the severity is signed already (projection)."""

    def __init__(self, mixer, c_drag_n_s_m: float, batch_size: int, signed_size: bool):
        B = int(batch_size)
        self.mixer, self.c_drag_n_s_m, self.B = mixer, c_drag_n_s_m, B
        self.signed_size = signed_size
        self.deficit_sev = np.zeros(B)
        self.gain = np.zeros(B, dtype=bool)
        self._above_sum, self._above_n = np.zeros(B), np.zeros(B)    # D_above's running sum [N] and count
        self.declared_gain = np.zeros(B, dtype=bool)                 # gain named at the declaration

    def track(self, above, thrust_deficit_n) -> None:
        """Every sample: D_above's run over the samples with the statistic above the threshold."""
        dfc = np.asarray(thrust_deficit_n, dtype=float)
        self._above_sum = np.where(above, self._above_sum + dfc, 0.0)
        self._above_n = np.where(above, self._above_n + 1.0, 0.0)

    def declare(self, new, det, scores, best, r_smooth) -> np.ndarray:
        """At the detection (``new`` rows): the motor declared, ``best`` (the loss hypothesis)
        or, with the gain evidence of the module docstring, the mirror motor; kept in
        ``declared_gain`` while ``det``."""
        if new.any():
            tie, best_gain, _ = _tie_and_gain_motor(scores, best)
            d_above = self._above_sum / np.maximum(self._above_n, 1.0)
            d_f = loss_in_roll_pitch(r_smooth, self.mixer, best)
            gain = new & tie & (d_f > 0.0) & (d_above < -GAIN_EVIDENCE * d_f)
            self.declared_gain = np.where(new, gain, self.declared_gain)
            best = np.where(gain, best_gain, best)
        self.declared_gain = self.declared_gain & det
        return best

    def decide(self, settled, w, scores, refined, thrust_deficit_n, keep, r_sev, c_yaw_n_s) -> np.ndarray:
        """One settled sample: updates D_bar (weights w (B,1)) and ``gain`` on the ``settled``
        rows not in ``keep`` (a complete failure already declared); returns the motor (B,),
        ``refined`` (eq. 6 on r_bar, ``scores``) or, for a gain, the gain hypothesis j."""
        dfc = np.asarray(thrust_deficit_n, dtype=float)
        self.deficit_sev = np.where(settled, (1 - w[:, 0]) * self.deficit_sev + w[:, 0] * dfc, 0.0)
        tie, best_gain, gain_wins = _tie_and_gain_motor(scores, refined)
        d_c = corrected_deficit(self.deficit_sev, r_sev, self.mixer, refined, c_yaw_n_s, self.c_drag_n_s_m)
        gain = np.where(tie, d_c < 0.0, gain_wins)
        self.gain = np.where(settled & ~keep, gain, self.declared_gain & ~settled)
        return np.where(settled & self.gain, best_gain, refined)

    def clear(self) -> None:
        """Nothing settled: no deficit mean; a gain only as declared."""
        if self.deficit_sev.any():
            self.deficit_sev = np.zeros(self.B)
        if self.gain.any() or self.declared_gain.any():
            self.gain = self.declared_gain.copy()

    def sign(self, sev_n: np.ndarray, frac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 7's (delta_f [N], fraction) with a gain as a negative loss."""
        if self.signed_size or not self.gain.any():
            return sev_n, frac
        return np.where(self.gain, -sev_n, sev_n), np.where(self.gain, -frac, frac)
