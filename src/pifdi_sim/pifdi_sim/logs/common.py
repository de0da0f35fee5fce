"""What an autopilot log gives the importer, whatever the autopilot: :class:`FlightLog`."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class LogImportError(Exception):
    """The log cannot be imported (unsupported file, missing message, unsupported frame).
    The message is one line; ``pifdi-import`` prints it and exits 2."""


@dataclass
class FlightLog:
    """One flight, in the log's own time (``*_t_us``: microseconds since the autopilot's boot).

    Frames: gyro and specific force body FRD; ``att_q`` (w, x, y, z) rotates body FRD into
    NED; velocity and position NED. ``outputs`` are the motor outputs as logged, one column
    per output channel (``output_kind`` ``pwm`` [us] or ``normalized`` [0, 1]). ``bat_*``: the
    battery's voltage [V] and current [A, nan when not logged] as logged (none: empty)."""

    autopilot: str                      # "ardupilot" | "px4"
    path: Path
    version: str
    params: dict[str, float]            # values at the start of the log
    param_changes: list[tuple[int, str, float]]   # (t_us, name, new value) later in the log
    imu_t_us: np.ndarray
    gyro: np.ndarray                    # (n, 3) rad/s FRD
    accel: np.ndarray                   # (n, 3) m/s^2 FRD, specific force
    att_t_us: np.ndarray
    att_q: np.ndarray                   # (n, 4) w, x, y, z
    vel_t_us: np.ndarray
    vel_ned: np.ndarray                 # (n, 3) m/s
    pos_ned: np.ndarray                 # (n, 3) m
    out_t_us: np.ndarray
    outputs: np.ndarray                 # (n, channels)
    output_kind: str                    # "pwm" | "normalized"
    events: list[tuple[int, str, str, str]] = field(default_factory=list)  # (t_us, level, source, text)
    sources: dict[str, str] = field(default_factory=dict)   # input -> the log message it came from
    notes: list[str] = field(default_factory=list)
    bat_t_us: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    bat_voltage_v: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bat_current_a: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # fault injections the log records: {t_us (as logged), earliest_us (the injection is in
    # (earliest_us, t_us]), motors (1-based, or []), source, text}
    injections: list[dict] = field(default_factory=list)

    def rates_hz(self) -> dict[str, float]:
        """Median-interval rate of each input series [Hz]."""
        return {k: rate_hz(t) for k, t in (("imu", self.imu_t_us), ("attitude", self.att_t_us),
                                             ("velocity", self.vel_t_us), ("outputs", self.out_t_us))}


def trim_to_inputs(log: FlightLog) -> int:
    """Keep the IMU samples from the first velocity and output sample on (before them a latest-
    value pairing has nothing to pair them with) and, with the velocity samples, within the
    attitude's time span (no extrapolated attitude); returns how many were dropped."""
    lo, hi = log.att_t_us[0], log.att_t_us[-1]
    keep = (log.vel_t_us >= lo) & (log.vel_t_us <= hi)
    n = int((~keep).sum())
    log.vel_t_us, log.vel_ned, log.pos_ned = log.vel_t_us[keep], log.vel_ned[keep], log.pos_ned[keep]
    if len(log.vel_t_us) < 2:
        raise LogImportError(f"{log.path}: the velocity and attitude samples do not overlap")
    keep = (log.imu_t_us >= max(lo, log.vel_t_us[0], log.out_t_us[0])) & (log.imu_t_us <= hi)
    n += int((~keep).sum())
    log.imu_t_us, log.gyro, log.accel = log.imu_t_us[keep], log.gyro[keep], log.accel[keep]
    if len(log.imu_t_us) < 2:
        raise LogImportError(f"{log.path}: the IMU, velocity and attitude samples do not overlap")
    return n


def rate_hz(t_us: np.ndarray) -> float:
    """1 / the median sample interval [Hz] (nan with fewer than two samples)."""
    if len(t_us) < 2:
        return float("nan")
    return 1e6 / float(np.median(np.diff(np.asarray(t_us, dtype=float))))


def interval_quantile_s(t_us: np.ndarray, q: float) -> float:
    """The q-quantile of the sample intervals [s]."""
    if len(t_us) < 2:
        return float("nan")
    return float(np.quantile(np.diff(np.asarray(t_us, dtype=float)), q)) * 1e-6


def sorted_unique(t_us: np.ndarray, *arrays: np.ndarray):
    """Sort by time and drop repeated stamps (keep the first); returns (t, *arrays)."""
    t_us = np.asarray(t_us, dtype=np.int64)
    order = np.argsort(t_us, kind="stable")
    t_sorted = t_us[order]
    keep = np.ones(t_sorted.size, dtype=bool)
    keep[1:] = np.diff(t_sorted) > 0
    idx = order[keep]
    return (t_us[idx],) + tuple(np.asarray(a)[idx] for a in arrays)


def normalize_quat(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) with w >= 0."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def slerp_at(t_us: np.ndarray, q: np.ndarray, t_query_us: np.ndarray) -> np.ndarray:
    """Attitude (w, x, y, z) at ``t_query_us``: spherical interpolation between the logged
    samples, held at the first / last sample outside their span."""
    t = np.asarray(t_us, dtype=float)
    tq = np.clip(np.asarray(t_query_us, dtype=float), t[0], t[-1])
    q = normalize_quat(q)
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, len(t) - 2)
    span = t[i + 1] - t[i]
    s = np.where(span > 0, (tq - t[i]) / np.where(span > 0, span, 1.0), 0.0)[:, None]
    q0, q1 = q[i], q[i + 1]
    dot = np.sum(q0 * q1, axis=1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_t = np.sin(theta)
    small = sin_t < 1e-9
    w0 = np.where(small, 1.0 - s, np.sin((1.0 - s) * theta) / np.where(small, 1.0, sin_t))
    w1 = np.where(small, s, np.sin(s * theta) / np.where(small, 1.0, sin_t))
    return normalize_quat(w0 * q0 + w1 * q1)


def rotate_ned_to_body(q: np.ndarray, v_ned: np.ndarray) -> np.ndarray:
    """v_body = R(q)^T v_ned for each row (q rotates body into NED)."""
    w, x, y, z = (q[:, k] for k in range(4))
    r = np.empty((len(q), 3, 3))
    r[:, 0] = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1)
    r[:, 1] = np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1)
    r[:, 2] = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)
    return np.einsum("nji,nj->ni", r, v_ned)
