r"""Fault isolation (eq. 6) and severity (eq. 7) from the decoupled residual.

A thrust *loss* on motor i changes the body moment by ``-delta_f m_i`` (``m_i`` the i-th
mixer column, eq. 5), so the residual ``d_fault`` points along ``-m_i``::

    S_i = d_fault . (-m_i) / (||d_fault|| ||m_i||)            (eq. 6), in [-1, 1]
    i*  = argmax_i S_i
    delta_f [N] = ||d_fault|| / ||m_i*||                        (eq. 7), newtons
    severity fraction = delta_f / f_cmd,i*                      of the commanded thrust

This is a loss-only hypothesis: on geometries with opposite motors (m_4 = -m_1 on a
Hexa-X) a loss on one motor is indistinguishable from a gain on its opposite.

``isolation.method: weighted_projection`` (robust preset) evaluates eq. 6 on the
axis-weighted residual ``W d_fault`` and ``W m_i`` (W = ``detector.axis_weights``: the yaw
axis carries the least-known wind moment), and replaces eq. 7's norm, which noise biases
upwards, by the weighted least-squares size of the loss along ``-m_i``::

    delta_f [N] = -(W d_fault) . (W m_i) / ||W m_i||^2
"""
from __future__ import annotations

import numpy as np

_EPS = 1e-12


def isolation_scores(d_fault_n_m: np.ndarray, mixer: np.ndarray, weights=None) -> np.ndarray:
    """(B, N) scores S_i of eq. (6) for residuals (B, 3) [N m] and mixer (3, N) [m].

    ``weights`` (3,) roll/pitch/yaw weights W (None: the paper's unweighted scores).
    A zero residual gives zero scores.
    """
    d = np.asarray(d_fault_n_m, dtype=float)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"d_fault_n_m: expected shape (B, 3), got {d.shape}")
    M = np.asarray(mixer, dtype=float)
    if M.ndim != 2 or M.shape[0] != 3:
        raise ValueError(f"mixer: expected shape (3, N), got {M.shape}")
    return MixerIsolation(M, weights).scores(d)


def isolate(scores: np.ndarray) -> np.ndarray:
    """(B,) 0-based index of the most likely faulty motor."""
    return np.argmax(scores, axis=1)


def severity(d_fault_n_m: np.ndarray, mixer: np.ndarray, motor_idx: np.ndarray,
             f_cmd_n: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (7): lost thrust [N] (B,) and, given commanded thrusts (B, N) [N], the fraction.

    The fraction is NaN where the commanded thrust of the motor is not positive.
    """
    d = np.asarray(d_fault_n_m, dtype=float)
    idx = np.asarray(motor_idx, dtype=int)
    if np.any(idx < 0) or np.any(idx >= mixer.shape[1]):
        raise ValueError(f"motor index out of range 0..{mixer.shape[1] - 1}: {idx}")
    return MixerIsolation(mixer).severity(d, idx, None if f_cmd_n is None else np.asarray(f_cmd_n, dtype=float))


def severity_projection(d_fault_n_m: np.ndarray, mixer: np.ndarray, motor_idx: np.ndarray,
                        f_cmd_n: np.ndarray | None = None, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least-squares loss [N] (B,) along ``-m_i`` and its fraction (see module doc)."""
    d = np.asarray(d_fault_n_m, dtype=float)
    idx = np.asarray(motor_idx, dtype=int)
    if np.any(idx < 0) or np.any(idx >= mixer.shape[1]):
        raise ValueError(f"motor index out of range 0..{mixer.shape[1] - 1}: {idx}")
    return MixerIsolation(mixer, weights).severity_projection(
        d, idx, None if f_cmd_n is None else np.asarray(f_cmd_n, dtype=float))


def _row_norm(d: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """``np.linalg.norm(d, axis=1)`` by the same ufunc calls, without its Python overhead."""
    return np.sqrt(np.add.reduce(d * d, axis=1, keepdims=keepdims))


class MixerIsolation:
    """Eq. 6 and eq. 7 for one mixer (and optional axis weights), the mixer's column norms
    computed once, for the per-sample hot path; :func:`isolation_scores`, :func:`severity`
    and :func:`severity_projection` check their inputs and call it. Motor indices are
    trusted (0-based, in range: they come from :func:`isolate`)."""

    def __init__(self, mixer: np.ndarray, weights=None):
        M = np.asarray(mixer, dtype=float)
        self.mixer = M
        self.col_norm = np.linalg.norm(M, axis=0)
        self.weights = None if weights is None else np.asarray(weights, dtype=float).reshape(3)
        self.M_scores = M if self.weights is None else M * self.weights[:, None]
        self._score_norm = np.linalg.norm(self.M_scores, axis=0)[None, :]
        self._w_proj = np.ones(3) if self.weights is None else self.weights
        self._rows = None

    def scores(self, d: np.ndarray) -> np.ndarray:
        if self.weights is not None:
            d = d * self.weights
        norms = _row_norm(d, keepdims=True) * self._score_norm
        ok = norms > _EPS
        if ok.all():      # (then np.maximum and np.where below change nothing)
            return -(d @ self.M_scores) / norms
        return np.where(ok, -(d @ self.M_scores) / np.maximum(norms, _EPS), 0.0)

    def _pick(self, f_cmd_n: np.ndarray, idx: np.ndarray) -> np.ndarray:
        if self._rows is None or self._rows.size != idx.size:
            self._rows = np.arange(idx.size)
        return f_cmd_n[self._rows, idx]

    def severity(self, d: np.ndarray, idx: np.ndarray, f_cmd_n: np.ndarray | None = None):
        sev_n = _row_norm(d) / self.col_norm[idx]
        if f_cmd_n is None:
            return sev_n, np.full_like(sev_n, np.nan)
        f_i = self._pick(f_cmd_n, idx)
        return sev_n, np.where(f_i > _EPS, sev_n / np.maximum(f_i, _EPS), np.nan)

    def severity_projection(self, d: np.ndarray, idx: np.ndarray, f_cmd_n: np.ndarray | None = None):
        m = self.mixer[:, idx].T * self._w_proj          # (built exactly as severity_projection does)
        sev_n = -((d * self._w_proj) * m).sum(axis=1) / np.maximum((m * m).sum(axis=1), _EPS)
        if f_cmd_n is None:
            return sev_n, np.full_like(sev_n, np.nan)
        f_i = self._pick(f_cmd_n, idx)
        return sev_n, np.where(f_i > _EPS, sev_n / np.maximum(f_i, _EPS), np.nan)


def check_severity(fraction: float, name: str = "severity") -> float:
    """Validate a loss fraction in [0, 1] (used for fault injection and configuration)."""
    f = float(fraction)
    if not np.isfinite(f) or f < 0.0 or f > 1.0:
        raise ValueError(f"{name}: a thrust-loss fraction must be within [0, 1], got {fraction}")
    return f
