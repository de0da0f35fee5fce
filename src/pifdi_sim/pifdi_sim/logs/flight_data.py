"""A pifdi bag's estimator inputs as arrays on the IMU stamps, for identification.

:func:`load_flight` reads ``/imu``, ``/odom``, ``/motor_commands`` (and ``/battery`` when
the bag has it) and pairs them as the estimators' ``sync_mode: latest`` does: every IMU
sample takes the latest odometry, command and voltage at or before its stamp. Body FRD,
world NED, SI units, times in the log's seconds since boot.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: a motor command above this (normalized) counts as spinning in flight
SPIN_U = 0.05


@dataclass
class FlightData:
    """Arrays on the IMU stamps (n samples); ``u`` (n, N) normalized commands in [0, 1]."""

    t_s: np.ndarray
    omega_b_rad_s: np.ndarray
    f_b_m_s2: np.ndarray
    q_nb: np.ndarray               # (n, 4) w, x, y, z, body FRD -> NED
    v_n_m_s: np.ndarray
    u: np.ndarray
    voltage_v: np.ndarray | None   # (n,) battery voltage [V], None without /battery
    fresh: np.ndarray              # (n,) bool: odometry and commands both seen

    @property
    def n_motors(self) -> int:
        return int(self.u.shape[1])

    @property
    def rate_hz(self) -> float:
        """The IMU rate: 1 / the median interval."""
        return float(1.0 / np.median(np.diff(self.t_s)))

    def spinning(self) -> np.ndarray:
        """(n,) bool: every motor commanded above SPIN_U (the vehicle can be airborne)."""
        return self.fresh & np.all(self.u > SPIN_U, axis=1)

    def flight_mask(self, settle_s: float = 2.0, before_landing_s: float = 1.0) -> np.ndarray:
        """(n,) bool: inside a stretch of :meth:`spinning`, at least ``settle_s`` after its
        start (take-off, ground effect) and ``before_landing_s`` before its end."""
        spin = self.spinning()
        out = np.zeros_like(spin)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], spin.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            t0, t1 = self.t_s[a] + settle_s, self.t_s[b - 1] - before_landing_s
            out[a:b] = (self.t_s[a:b] >= t0) & (self.t_s[a:b] <= t1)
        return out


def stamps_in(t_s: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """(len(t_s),) bool: which stamps [s] are among ``times_s`` (to the microsecond): the
    estimators' outputs carry the IMU stamps they answer."""
    return np.isin(np.round(t_s, 6), np.round(times_s, 6))


def _held(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The latest ``values`` at or before each ``t`` and a mask of the stamps that have one."""
    k = np.searchsorted(t_src, t, side="right") - 1
    ok = k >= 0
    return values[np.clip(k, 0, None)], ok


def load_flight(bag: str | Path) -> FlightData:
    """Read a pifdi bag (as pifdi-import writes it) into :class:`FlightData`."""
    from pifdi_estimators.ros.conversions import imu_from_msg, stamp_s, velocity_ned_from_odom
    from ..graph.bags import bag_topics, decode_bag
    topics = bag_topics(bag)
    need = ("/imu", "/odom", "/motor_commands")
    missing = [t for t in need if t not in topics]
    if missing:
        raise ValueError(f"{bag}: no {', '.join(missing)} topic (a bag written by pifdi-import has them)")
    msgs = decode_bag(bag, [*need, *(["/battery"] if "/battery" in topics else [])])
    imu = msgs["/imu"]
    t = np.array([stamp_s(m.header.stamp) for m in imu])
    w, f, q = (np.concatenate(x) for x in zip(*(imu_from_msg(m) for m in imu)))
    t_v = np.array([stamp_s(m.header.stamp) for m in msgs["/odom"]])
    v = np.concatenate([velocity_ned_from_odom(m) for m in msgs["/odom"]])
    t_u = np.array([stamp_s(m.header.stamp) for m in msgs["/motor_commands"]])
    u = np.array([list(m.normalized) for m in msgs["/motor_commands"]], dtype=float)
    v_i, ok_v = _held(t_v, v, t)
    u_i, ok_u = _held(t_u, u, t)
    volt = None
    if msgs.get("/battery"):
        t_b = np.array([stamp_s(m.header.stamp) for m in msgs["/battery"]])
        vb = np.array([m.voltage for m in msgs["/battery"]], dtype=float)
        good = np.isfinite(vb) & (vb > 0)
        if good.any():
            volt, ok_b = _held(t_b[good], vb[good], t)
            volt = np.where(ok_b, volt, vb[good][0])
    return FlightData(t, w, f, q, v_i, u_i, volt, ok_v & ok_u)
