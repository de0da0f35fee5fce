r"""Flight controller: position hold -> thrust vector -> attitude (SO(3)) -> allocation.

Position loop (NED)::

    a_des = K_p e_p + K_d (v_ref - v) + K_i \int e_p,     |a_des,xy| <= g tan(tilt_max)
    a_des <- LPF(a_des, accel_filter_tau_s)   keeps velocity noise out of the attitude setpoint
    F_des = m (a_des - g e_z),   T = -F_des . z_b,   z_b,des = -F_des / ||F_des||

Attitude loop (geometric, on the measured attitude R and gyro omega)::

    e_R = 1/2 vee(R_des^T R - R^T R_des)
    tau = -K_R e_R - K_w omega - K_I \int e_R + omega x J_n omega

With ``controller.dob_feedforward`` the controller runs its own disturbance observer
(the same :class:`~pifdi_estimators.dob.DisturbanceObserver` as the FDI, eq. 3) on the
gyro and the torque its clipped commands produce through the rotor lag, and subtracts
the estimate: ``tau <- tau - d_hat`` (DOB-based disturbance rejection).

Allocation within thrust limits, giving up yaw first::

    f_0 = A^+ [T, tau_x, tau_y, 0],  f_y = A^+ [0, 0, 0, tau_z]
    f   = clip(f_0 + s f_y, f_min, f_max) with the largest s in [0, 1] that fits

After :meth:`FlightController.set_failed_motors` (``controller.reconfigure_on_failure``:
the fault status reported a complete failure) the failed motors are dropped and the
others solve a bounded, weighted least-squares problem (scipy's BVLS), yaw weighted last::

    f = argmin || W (A_r f - [T, tau]) ||,   f_min <= f <= f_max,   W = diag(1, 10, 10, 0.1)

so thrust, roll and pitch are met whenever the remaining motors can meet them, and yaw
takes what is left (on a Hexa-X with one motor out, balancing yaw means switching the
opposite motor off too, leaving a quad; when that does not fit, the vehicle spins).

Why it spins: with a motor out, the roll/pitch torques the others make at hover thrust
*with yaw balanced* form a cone with its apex at zero torque (on a Hexa-X, one sign of the
failed motor's axis only: :meth:`ReducedAllocation.yaw_balanced_trim`). A wind moment whose
counter-torque lies outside it can only be met by giving up yaw.
``controller.failure_strategy``:

- ``yaw_last``: the allocation above, nothing else.
- ``weathervane``: the heading gets its own rate-limited loop, the yaw weight
  rises with the yaw-rate error so the vehicle does not spin up, and, with the flapping
  law (whose moment turns with the vehicle), the heading is turned until the wind moment
  is one whose counter-torque lies inside the cone with ``failure_trim_margin_n_m`` to
  spare. The turn goes the way the unbalanced yaw torque already pushes. Under the
  paper's eq. 2 the wind moment does not depend on the heading: the heading is held.
- ``drift`` (default): the heading as in ``weathervane``, and the horizontal position is given up
  first: the tilt command goes level, so the whole thrust holds altitude and the drag
  carries the vehicle with the wind. The air-relative speed, and with it the wind moment
  (eq. 2) and the tilt the gyroscopic torque of a spinning vehicle acts on, decay
  towards zero (time constant m / c_drag = 4 s), until the counter-torque lies inside the
  cone and yaw can be balanced again. The vehicle ends up flying with the wind. The thrust
  holds the vertical force at the tilt the vehicle actually has, ``T = -F_z / cos(tilt)``
  (tilt capped at ``tilt_max``), instead of the projection ``-F . z_b``, which falls with
  cos^2(tilt) while a spinning vehicle cones.

Gains are per axis and live in config/sim.yaml (``controller.*``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from pifdi_estimators.airframe import Airframe
from pifdi_estimators.frames import cross, quat_to_rotmat
from pifdi_estimators.dob import DisturbanceObserver
from pifdi_estimators.schema import make_section

from ..schema import SIM_SCHEMA

YAW_WEIGHT_MAX = 10.0                 # yaw weight of the reduced allocation at large yaw-rate errors [1/(N m)]
YAW_WEIGHT_RAMP_RAD_S = (0.5, 2.0)    # yaw-rate error over which it rises from 0.1 to YAW_WEIGHT_MAX [rad/s]
TURN_LATCH_RAD = np.deg2rad(20.0)     # heading error below which a turn ends (its direction is free again)


@dataclass(frozen=True)
class ControllerGains:
    """The ``controller.*`` parameters (pifdi_sim.schema: units, ranges, defaults); the tilt
    limit in radians here (``controller.tilt_max_deg``)."""

    kp_pos: np.ndarray                 # [1/s^2]
    kd_pos: np.ndarray                 # [1/s]
    ki_pos: np.ndarray                 # [1/s^3]
    kr_att: np.ndarray                 # [N m/rad]
    kw_att: np.ndarray                 # [N m s/rad]
    ki_att: np.ndarray                 # [N m/(rad s)]
    tilt_max_rad: float
    att_integral_limit_n_m: float
    dob_feedforward: bool
    accel_filter_tau_s: float
    dob_tau_s: float
    reconfigure_on_failure: bool
    failure_strategy: str
    failure_trim_margin_n_m: float
    failure_wind_tau_s: float
    failure_yaw_rate_max_rad_s: float

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> "ControllerGains":
        s = make_section(SIM_SCHEMA, p, "controller").as_dict()
        s["tilt_max_rad"] = np.deg2rad(s.pop("tilt_max_deg"))
        return cls(**{k: (np.asarray(v, dtype=float) if isinstance(v, tuple) else v) for k, v in s.items()})


def allocate_yaw_last(af: Airframe, wrench: np.ndarray) -> np.ndarray:
    """Per-motor thrusts (B, N) [N] for wrench (B, 4) = [T, tau]; yaw is reduced first when
    the request does not fit in [f_min, f_max], then the result is clipped."""
    Ap = af.allocation_pinv
    w0 = wrench.copy()
    w0[:, 3] = 0.0
    f0 = w0 @ Ap.T
    fy = wrench[:, 3:4] * Ap[:, 3][None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        lim = np.where(fy > 0, (af.f_max_n - f0) / fy, np.where(fy < 0, (af.f_min_n - f0) / fy, np.inf))
    s = np.clip(np.min(lim, axis=1), 0.0, 1.0)
    return np.clip(f0 + s[:, None] * fy, af.f_min_n, af.f_max_n)


class ReducedAllocation:
    """Allocation without some motors (module docstring)."""

    WEIGHTS = np.array([1.0, 10.0, 10.0, 0.1])     # thrust [1/N], roll, pitch, yaw [1/(N m)]

    def __init__(self, af: Airframe):
        self.af = af
        self._pinv: dict[tuple, np.ndarray] = {}
        self._trim: dict[tuple, np.ndarray] = {}

    def _exact(self, failed_row: np.ndarray) -> np.ndarray:
        key = tuple(bool(x) for x in failed_row)
        P = self._pinv.get(key)
        if P is None:
            A = self.af.allocation.copy()
            A[:, failed_row] = 0.0
            P = self._pinv[key] = np.linalg.pinv(A)
        return P

    def __call__(self, wrench: np.ndarray, failed: np.ndarray, yaw_weight: np.ndarray | None = None) -> np.ndarray:
        """Thrusts (B, N) [N] for wrench (B, 4) with ``failed`` (B, N) bool motors left out;
        ``yaw_weight`` (B,) replaces the yaw weight of :attr:`WEIGHTS` per row.

        Where the exact four-axis solution (pseudo-inverse) fits in the limits it is the
        least-squares optimum (zero error) and is used directly; elsewhere BVLS."""
        from scipy.optimize import lsq_linear
        af = self.af
        f = np.zeros((wrench.shape[0], af.n_motors))
        for b in range(wrench.shape[0]):
            keep = ~failed[b]
            fa = self._exact(failed[b]) @ wrench[b]
            if np.all(fa[keep] >= af.f_min_n) and np.all(fa[keep] <= af.f_max_n):
                f[b] = fa
            else:
                W = self.WEIGHTS.copy()
                if yaw_weight is not None:
                    W[3] = yaw_weight[b]
                res = lsq_linear(W[:, None] * af.allocation[:, keep], W * wrench[b],
                                 bounds=(af.f_min_n, af.f_max_n), method="bvls")
                f[b, keep] = res.x
        f[failed] = 0.0
        return f

    def yaw_balanced_trim(self, failed_row: np.ndarray, thrust_n: float, margin_n_m: float,
                          n_dirs: int = 16) -> np.ndarray:
        """Roll/pitch torque (2,) [N m] the remaining motors should trim at, with yaw balanced.

        With a motor out, the torques the others can make with thrust ``thrust_n`` and zero
        yaw torque form a cone with its apex at zero torque (on a Hexa-X: one sign of the
        failed motor's own axis only). This is the point of that cone closest to zero
        (L1) whose every neighbour within ``margin_n_m`` can still be made with yaw
        balanced, or, if the cone is narrower, 0.8 of its widest margin. Linear programme
        over the centre c, the margin r and one thrust split per direction u_k::

            min |c|_1   s.t.   A_T f_k = T,  A_yaw f_k = 0,  A_rp f_k = c + r u_k,
                               f_min <= f_k <= f_max,  r >= r_req
        """
        from scipy.optimize import linprog
        key = (tuple(bool(x) for x in failed_row), float(thrust_n), float(margin_n_m))
        hit = self._trim.get(key)
        if hit is not None:
            return hit
        keep = np.nonzero(~np.asarray(failed_row, bool))[0]
        nv, A_eq, b_eq, A_ub, b_ub, bounds = self._trim_constraints(keep, thrust_n, int(n_dirs))
        c = np.zeros(nv)
        c[2] = -1.0
        widest = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds)
        if not widest.success:               # no yaw-balanced hover at all: trim at zero torque
            out = np.zeros(2)
        else:
            a = np.zeros(nv)
            a[2] = -1.0
            A_ub.append(a)
            b_ub.append(-min(margin_n_m, 0.8 * widest.x[2]))
            c = np.zeros(nv)
            c[nv - 2:] = 1.0
            res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds)
            out = res.x[:2].copy() if res.success else widest.x[:2].copy()
        self._trim[key] = out
        return out

    def _trim_constraints(self, keep: np.ndarray, thrust_n: float, K: int):
        """The linear programme of :meth:`yaw_balanced_trim` over ``K`` directions, motors ``keep``:
        (number of variables, A_eq, b_eq, A_ub, b_ub, bounds), the constraints as lists."""
        af, A = self.af, self.af.allocation
        n = keep.size
        ang = 2 * np.pi * np.arange(K) / K
        U = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        nv = 3 + K * n + 2                   # c (2), r, f_k (K n), |c| bounds (2)
        A_eq, b_eq = [], []
        for k in range(K):
            sl = slice(3 + k * n, 3 + (k + 1) * n)
            for row, rhs in ((0, thrust_n), (3, 0.0)):
                a = np.zeros(nv)
                a[sl] = A[row, keep]
                A_eq.append(a)
                b_eq.append(rhs)
            for j in (0, 1):
                a = np.zeros(nv)
                a[sl], a[j], a[2] = A[1 + j, keep], -1.0, -U[k, j]
                A_eq.append(a)
                b_eq.append(0.0)
        A_ub, b_ub = [], []
        for j in (0, 1):
            for sign in (1.0, -1.0):
                a = np.zeros(nv)
                a[j], a[nv - 2 + j] = sign, -1.0
                A_ub.append(a)
                b_ub.append(0.0)
        bounds = [(None, None)] * 2 + [(0.0, None)] + [(af.f_min_n, af.f_max_n)] * (K * n) + [(0.0, None)] * 2
        return nv, A_eq, b_eq, A_ub, b_ub, bounds

    def shortfall(self, wrench: np.ndarray, failed: np.ndarray) -> float:
        """Smallest ||[T, tau_x, tau_y] error|| the remaining motors can reach within their
        limits, for one wrench (4,) [N, N m]: 0 when it is feasible with yaw given up."""
        from scipy.optimize import lsq_linear
        keep = ~np.asarray(failed, bool)
        res = lsq_linear(self.af.allocation[:3, keep], wrench[:3], bounds=(self.af.f_min_n, self.af.f_max_n),
                         method="bvls")
        return float(np.linalg.norm(self.af.allocation[:3, keep] @ res.x - wrench[:3]))


class FlightController:
    """Batched position-hold controller using the *nominal* airframe."""

    def __init__(self, airframe: Airframe, gains: ControllerGains, batch_size: int = 1):
        self.af, self.k, self.B = airframe, gains, int(batch_size)
        self.reset()

    def reset(self) -> None:
        self.i_pos = np.zeros((self.B, 3))
        self.i_att = np.zeros((self.B, 3))
        self.R_des = np.broadcast_to(np.eye(3), (self.B, 3, 3)).copy()
        self.dob = (DisturbanceObserver(self.B, self.af.inertia_kg_m2, self.k.dob_tau_s)
                    if self.k.dob_feedforward else None)
        self.f_model = None      # thrust produced by the last commands (nominal rotor lag) [N]
        self.f_cmd_prev = None
        self.a_des_f = None
        self._alpha_cache: dict = {}
        self._a_lim = self.af.gravity_m_s2 * np.tan(self.k.tilt_max_rad)
        self._cos_tilt_max = float(np.cos(self.k.tilt_max_rad))
        self._g_vec = np.array([0.0, 0.0, self.af.gravity_m_s2])
        self._i_att_lim = self.k.att_integral_limit_n_m / np.maximum(self.k.ki_att, 1e-9)
        self.failed = None       # (B, N) bool motors dropped from the allocation, None = all in use
        self._reduced = ReducedAllocation(self.af)
        self._turn_sign = None       # (B,) direction of the current heading turn, 0 = none
        self.wind_moment_f = None    # low-passed DOB estimate of the wind moment, heading frame [N m] (weathervane)

    def set_failed_motors(self, failed: np.ndarray) -> None:
        """Drop motors from the allocation, (B, N) bool (OR-ed with those already dropped)."""
        failed = np.asarray(failed, dtype=bool).reshape(self.B, self.af.n_motors)
        self.failed = failed.copy() if self.failed is None else (self.failed | failed)

    def update(self, dt_s: float, p_ref_n_m, yaw_ref_rad, p_n_m, v_n_m_s, q_nb, omega_b_rad_s):
        """Returns (f_cmd_n (B,N) clipped thrust commands, wrench_cmd (B,4) requested)."""
        k = self.k
        a_des = self._position_accel(dt_s, p_ref_n_m, p_n_m, v_n_m_s)
        R = quat_to_rotmat(q_nb)
        yaw = np.broadcast_to(np.asarray(yaw_ref_rad, float), (self.B,))
        psi_des = f_rows = psi = None
        rows_f = self._drift_level(a_des)   # (B,) bool: trials flying the drift strategy with a motor dropped
        if (k.reconfigure_on_failure and k.failure_strategy in ("weathervane", "drift")
                and self.dob is not None):
            psi, psi_des, f_rows, yaw = self._failure_heading(dt_s, R, yaw)
        a_des = self._shape_accel(dt_s, a_des)
        F, T = self._thrust(a_des, R, rows_f)
        Rd = self._desired_attitude(F, yaw)
        w = omega_b_rad_s
        tau = self._attitude_torque(dt_s, Rd, R, w)
        yaw_weight = None
        if f_rows is not None and f_rows.size:
            tau, yaw_weight = self._heading_loop(tau, psi_des, f_rows, psi, w)
        f_cmd, wrench = self._allocate(T, tau, yaw_weight)
        self.f_cmd_prev = f_cmd
        return f_cmd, wrench

    def _position_accel(self, dt_s, p_ref_n_m, p_n_m, v_n_m_s):
        """Position PID: the acceleration wanted (B, 3) [m/s^2]; updates its integrator."""
        k = self.k
        e_p = p_ref_n_m - p_n_m
        self.i_pos = np.clip(self.i_pos + e_p * dt_s, -20.0, 20.0)
        return k.kp_pos * e_p - k.kd_pos * v_n_m_s + k.ki_pos * self.i_pos

    def _drift_level(self, a_des):
        """``drift``: level ``a_des`` (in place) of the rows with a motor dropped; those rows, or None."""
        k = self.k
        rows_f = None
        if k.reconfigure_on_failure and k.failure_strategy == "drift" and self.failed is not None:
            rows_f = self.failed.any(axis=1)
            if rows_f.any():      # level: the drag carries the vehicle with the wind, airspeed -> 0
                a_des[rows_f, :2] = 0.0
                self.i_pos[rows_f, :2] = 0.0
        return rows_f

    def _failure_heading(self, dt_s, R, yaw):
        """Measured heading, wanted heading, rows with a motor dropped, and the yaw to tilt about."""
        psi = np.arctan2(R[:, 1, 0], R[:, 0, 0])          # measured heading [rad]
        psi_des, f_rows = self._weathervane(dt_s, psi)
        if f_rows.size:               # tilt about the current heading; the heading has its own loop below
            yaw = yaw.copy()
            yaw[f_rows] = psi[f_rows]
        return psi, psi_des, f_rows, yaw

    def _shape_accel(self, dt_s, a_des):
        """Limit the tilt (in place) and low-pass the wanted acceleration."""
        k = self.k
        a_xy = np.sqrt(a_des[:, 0] ** 2 + a_des[:, 1] ** 2)
        if np.any(a_xy > self._a_lim):
            a_des[:, :2] *= np.minimum(1.0, self._a_lim / np.maximum(a_xy, 1e-9))[:, None]
        if k.accel_filter_tau_s > 0:          # smooth the sensor noise out of the attitude setpoint
            if self.a_des_f is None:
                self.a_des_f = a_des
            else:
                a = self._alpha(dt_s, k.accel_filter_tau_s)
                self.a_des_f = a * self.a_des_f + (1 - a) * a_des
            a_des = self.a_des_f
        return a_des

    def _thrust(self, a_des, R, rows_f):
        """The force wanted F (B, 3) [N] and the collective thrust T (B,) [N]."""
        F = self.af.mass_kg * (a_des - self._g_vec)
        T = np.maximum(0.0, -(F * R[:, :, 2]).sum(axis=1))
        if rows_f is not None and rows_f.any():
            # drift: the horizontal is given up, so the thrust holds the vertical force whatever
            # the tilt the spinning vehicle is thrown to: T = -F_z / cos(tilt), tilt <= tilt_max
            cos_tilt = np.maximum(R[rows_f, 2, 2], self._cos_tilt_max)
            T[rows_f] = np.maximum(T[rows_f], -F[rows_f, 2] / cos_tilt)
        return F, T

    def _desired_attitude(self, F, yaw):
        """R_des (B, 3, 3): body z along -F, heading ``yaw``; kept in :attr:`R_des`."""
        zb = F * (-1.0 / np.sqrt((F * F).sum(axis=1)))[:, None]
        xc = np.zeros((self.B, 3))
        xc[:, 0], xc[:, 1] = np.cos(yaw), np.sin(yaw)
        yb = cross(zb, xc)
        yb *= (1.0 / np.sqrt((yb * yb).sum(axis=1)))[:, None]
        xb = cross(yb, zb)
        Rd = np.empty((self.B, 3, 3))
        Rd[:, :, 0], Rd[:, :, 1], Rd[:, :, 2] = xb, yb, zb
        self.R_des = Rd
        return Rd

    def _attitude_torque(self, dt_s, Rd, R, w):
        """Geometric attitude PID torque (B, 3) [N m], minus the DOB estimate when fed forward."""
        af, k = self.af, self.k
        RdT_R = np.swapaxes(Rd, 1, 2) @ R
        # vee(Rd^T R - R^T Rd) / 2: R^T Rd is the transpose of Rd^T R
        e_R = 0.5 * np.stack([RdT_R[:, 2, 1] - RdT_R[:, 1, 2], RdT_R[:, 0, 2] - RdT_R[:, 2, 0],
                              RdT_R[:, 1, 0] - RdT_R[:, 0, 1]], axis=1)
        self.i_att = np.clip(self.i_att + e_R * dt_s, -self._i_att_lim, self._i_att_lim)
        tau = (-k.kr_att * e_R - k.kw_att * w - k.ki_att * self.i_att
               + cross(w, w @ af.inertia_kg_m2.T))
        if self.dob is not None:
            if self.f_model is None:
                self.f_model = np.full((self.B, af.n_motors), af.hover_thrust_n)
            else:
                a = self._alpha(dt_s, af.rotor_tau_s)
                self.f_model = a * self.f_model + (1 - a) * self.f_cmd_prev
            tau = tau - self.dob.step(dt_s, w, self.f_model @ af.mixer.T)
        return tau

    def _allocate(self, T, tau, yaw_weight):
        """Thrust commands (B, N) [N] and the wrench (B, 4) [T, tau]; dropped motors left out."""
        af = self.af
        wrench = np.empty((self.B, 4))
        wrench[:, 0], wrench[:, 1:] = T, tau
        if self.failed is None or not self.failed.any():
            f_cmd = allocate_yaw_last(af, wrench)
        else:
            f_cmd = allocate_yaw_last(af, wrench)
            rows = self.failed.any(axis=1)
            f_cmd[rows] = self._reduced(wrench[rows], self.failed[rows],
                                        None if yaw_weight is None else yaw_weight[rows])
        return f_cmd, wrench

    def _weathervane(self, dt_s, psi):
        """Heading wanted by the ``weathervane`` strategy (module docstring): (psi_des (B,)
        [rad], rows of the trials with a motor dropped).

        The wind moment is the controller's DOB estimate rotated by the heading psi into the
        level heading frame, where the flapping law does not depend on psi, and low-passed
        (``failure_wind_tau_s``, running from the start so a failure finds it settled):
        ``w_h = Rz(psi) w_b``. The wanted wind moment is ``w* = -tau*``, minus the
        torque :meth:`ReducedAllocation.yaw_balanced_trim` puts the trim at; the flapping
        moment turns with the heading, so ``psi_des = angle(w_h) - angle(w*)``. Under the
        paper's eq. 2, where the heading changes nothing, and in light wind (``|w_h|``
        below half the margin) the heading is held where it is."""
        af, k = self.af, self.k
        d = self.dob.d_total
        cp, sp = np.cos(psi), np.sin(psi)
        w_h = np.stack([cp * d[:, 0] - sp * d[:, 1], sp * d[:, 0] + cp * d[:, 1]], axis=1)
        if self.wind_moment_f is None:
            self.wind_moment_f = w_h
        else:
            a = self._alpha(dt_s, k.failure_wind_tau_s)
            self.wind_moment_f = a * self.wind_moment_f + (1 - a) * w_h
        psi_des = psi.copy()
        if self.failed is None:
            return psi_des, np.zeros(0, dtype=int)
        rows = np.nonzero(self.failed.any(axis=1))[0]
        if rows.size == 0 or af.wind_moment_law != "flapping":
            return psi_des, rows
        T_trim = 1.05 * af.mass_kg * af.gravity_m_s2
        w_star = np.stack([-self._reduced.yaw_balanced_trim(self.failed[b], T_trim, k.failure_trim_margin_n_m)
                           for b in rows])
        w = self.wind_moment_f[rows]
        strong = np.hypot(w[:, 0], w[:, 1]) > 0.5 * k.failure_trim_margin_n_m
        want = np.arctan2(w[:, 1], w[:, 0]) - np.arctan2(w_star[:, 1], w_star[:, 0])
        psi_des[rows] = np.where(strong, want, psi[rows])
        return psi_des, rows

    def _heading_loop(self, tau, psi_des, rows, psi, w):
        """Yaw of the failed rows: a rate-limited heading loop instead of the attitude loop's
        yaw axis, ``r_cmd = clip(k_R/k_w wrap(psi_des - psi), +-failure_yaw_rate_max)``,
        ``tau_z = k_w (r_cmd - r)``; and the yaw weight of the reduced allocation rises from
        0.1 to 10 (that of roll and pitch) as the rate error grows from 0.5 to 2 rad/s, so
        the vehicle does not spin up where giving up yaw would let it. A turn of more than
        ``TURN_LATCH_RAD`` goes the way the last command's yaw torque already pushed (when
        that torque is over 0.05 N m, else the short way), latched until the turn ends:
        fighting the unbalanced torque to take the short way spins the vehicle up instead."""
        k = self.k
        e = np.angle(np.exp(1j * (psi_des[rows] - psi[rows])))
        # turn the way the unbalanced yaw torque already turns the vehicle (latched per turn)
        if self._turn_sign is None:
            self._turn_sign = np.zeros(self.B)
        sign = self._turn_sign[rows]
        tz = self.f_cmd_prev[rows] @ self.af.allocation[3] if self.f_cmd_prev is not None else np.zeros(rows.size)
        small = np.abs(e) < TURN_LATCH_RAD
        start = (sign == 0) & ~small
        sign = np.where(start, np.where(np.abs(tz) > 0.05, np.sign(tz), np.sign(e)), sign)
        sign = np.where(small, 0.0, sign)
        self._turn_sign[rows] = sign
        e = np.where(sign == 0, e, sign * np.mod(sign * e, 2 * np.pi))
        r_lim = k.failure_yaw_rate_max_rad_s
        r_cmd = np.clip(k.kr_att[2] / max(k.kw_att[2], 1e-9) * e, -r_lim, r_lim)
        tau = tau.copy()
        r_err = r_cmd - w[rows, 2]
        tau[rows, 2] = k.kw_att[2] * r_err
        weight = np.full(self.B, ReducedAllocation.WEIGHTS[3])
        lo, hi = YAW_WEIGHT_RAMP_RAD_S
        weight[rows] = 0.1 + (YAW_WEIGHT_MAX - 0.1) * np.clip((np.abs(r_err) - lo) / (hi - lo), 0.0, 1.0)
        return tau, weight

    def _alpha(self, dt_s: float, tau_s: float) -> float:
        key = (dt_s, tau_s)
        a = self._alpha_cache.get(key)
        if a is None:
            a = self._alpha_cache[key] = float(np.exp(-dt_s / tau_s))
        return a
