r"""Identify a vehicle's estimator parameters from a fault-free stretch of its flight.

Least squares on the estimators' own models, with the data of :mod:`.flight_data` (body
FRD, world NED, the IMU stamps; ``S = sum_i c(u_i) s(V)`` the commanded thrust in units of
one motor's maximum, c the thrust curve, s the battery scale)::

    translation (eq. 1, with a constant wind w):
        f_b = -k R^T v + R^T p - e_z theta S          k = c_drag / m,  p = k w,  theta = f_max / m
    rotation (the DOB's model, eq. 3, per axis a; ~ the same low-pass on both sides):
        wdot_a + [J^-1 (w x J w)]_a = g_a (tau_a + C_a phi_a + b_a)     roll, pitch: g_a = 1 / J_a
        wdot_z + [..]_z = g_z kappa (sigma . f) + g_z C_z phi_z + g_z b_z          yaw: J_z kept
    with f = m theta c(u) s(V) the modelled thrusts (rotor lag applied), tau = M f the mixer's
    roll and pitch moments, phi = the wind-moment regressor (d_wind = C (.) phi, eq. 2) of the
    air-relative velocity w - v.

What the data fixes: ``theta`` (so ``thrust_to_weight = N theta / g``, mass-free), ``k`` (so
``c_drag = k m``), ``m / J_x`` and ``m / J_y`` (so J_x, J_y for the given mass) and ``kappa /
J_z`` (the yaw lever for the given J_z). Mass and J_z are not identifiable from these data:
they stay as given (the user's file, or the import's guesses). Each estimate carries a 95 %
interval: the OLS covariance with the sample count cut to the effective count of the
residual's lag-1 autocorrelation, ``n_eff = n (1 - rho) / (1 + rho)``. An estimate whose
interval is wider than :data:`MAX_REL_CI` of its value (or of the wrong sign) is not used.

The wind moment (eq. 2) is then fitted on the estimators' own output run with those values
(:func:`fit_wind_moment`: the DOB's d_total against the wind EKF's airspeed, both laws tried,
the better kept), on an axis whose regressor's std exceeds :data:`MIN_EXCITATION_M_S`.
The trim (the constant residual of fault-free flight) and a threshold are then taken from
the estimators run on the bag with the identified parameters (:func:`residual_trim`).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .flight_data import FlightData, stamps_in
from .rates import observer_settings

#: a wind-moment axis is identified only when its regressor's std over the segment exceeds this
MIN_EXCITATION_M_S = 0.2
#: ... and its coefficient is written when its 95 % half-interval is below MAX_REL_CI of it or
#: below this [N s] (a coefficient known to be about zero)
C_ABS_CI_N_S = 0.01
#: the wind-moment laws tried (eq. 2 as written, rotor flapping); the better fit is kept
LAWS = ("paper_eq2", "flapping")
#: an estimate is used only when its 95 % half-interval is below this fraction of its value
MAX_REL_CI = 0.25
#: low-pass time constant applied to both sides of the rotational regression [s]
FIT_LOWPASS_S = 0.1


@dataclass
class Estimate:
    """One identified quantity: value, 95 % half-interval, whether it is written, and why."""

    name: str
    value: float
    ci95: float
    unit: str
    used: bool = True
    note: str = ""

    def text(self) -> str:
        v = f"{self.value:.4g} +- {self.ci95:.2g} {self.unit}".rstrip()
        return f"{self.name:<34} {v:<28} {'written' if self.used else 'NOT written'}" + \
            (f"  ({self.note})" if self.note else "")


@dataclass
class Identification:
    """The estimates, the parameters to write and the notes printed beside them."""

    estimates: list[Estimate] = field(default_factory=list)
    params: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    n_samples: int = 0
    segment_s: tuple[float, float] = (float("nan"), float("nan"))

    def get(self, name: str) -> Estimate:
        return next(e for e in self.estimates if e.name == name)


# ------------------------------------------------------------------ least squares
def _lsq(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(beta, 95 % half-intervals, residual) of y ~ X beta, autocorrelation-corrected."""
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ beta
    n, p = X.shape
    rho = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if n > 3 and np.std(r) > 0 else 0.0
    rho = min(max(rho, 0.0), 0.99)
    n_eff = max(p + 1.0, n * (1.0 - rho) / (1.0 + rho))
    s2 = float(r @ r) / max(1.0, n - p)
    cov = s2 * np.linalg.pinv(X.T @ X) * (n / n_eff)
    return beta, 1.96 * np.sqrt(np.clip(np.diag(cov), 0.0, None)), r


def _lowpass(x: np.ndarray, t: np.ndarray, tau_s: float) -> np.ndarray:
    """Causal first-order low-pass along axis 0 (exact for held input), starting at x[0]."""
    out = np.empty_like(x)
    out[0] = x[0]
    a = np.exp(-np.diff(t, prepend=t[0]) / tau_s)
    for k in range(1, len(x)):
        out[k] = a[k] * out[k - 1] + (1.0 - a[k]) * x[k]
    return out


def _rotor_lag(f: np.ndarray, t: np.ndarray, tau_s: float) -> np.ndarray:
    return _lowpass(f, t, tau_s) if tau_s > 0 else f


# ------------------------------------------------------------------ models
def thrust_fractions(d: FlightData, linear_fraction: float, reference_voltage_v: float) -> np.ndarray:
    """(n, N) c(u_i) s(V): each motor's thrust in units of its maximum at the reference voltage."""
    a = float(linear_fraction)
    c = a * d.u + (1.0 - a) * d.u ** 2
    if d.voltage_v is not None and reference_voltage_v > 0:
        from pifdi_estimators.thrust_curve import battery_thrust_scale
        c = c * np.asarray(battery_thrust_scale(d.voltage_v, reference_voltage_v, a))[:, None]
    return c


def fit_translation(d: FlightData, mask: np.ndarray, frac: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """theta = (f_max/m [m/s^2], k [1/s], p_n, p_e [m/s^2]), their 95 % half-intervals and the
    residual std per body axis [m/s^2]. Two passes: the second weights each axis by 1 / its
    first-pass residual std."""
    from pifdi_estimators.frames import quat_to_rotmat
    R = quat_to_rotmat(d.q_nb[mask])
    RT = np.swapaxes(R, 1, 2)
    S = frac[mask].sum(axis=1)
    n = len(S)
    X = np.zeros((n, 3, 4))
    X[:, 2, 0] = -S
    X[:, :, 1] = -(RT @ d.v_n_m_s[mask][:, :, None])[:, :, 0]
    X[:, :, 2] = RT[:, :, 0]
    X[:, :, 3] = RT[:, :, 1]
    y = d.f_b_m_s2[mask]
    w = np.ones(3)
    for _ in range(2):
        # axis-major rows, so that the lag-1 autocorrelation is taken along time
        Xw = np.transpose(X * w[None, :, None], (1, 0, 2)).reshape(-1, 4)
        beta, ci, r = _lsq(Xw, (y * w).T.reshape(-1))
        sd = (r.reshape(3, n).T / w).std(axis=0)
        w = 1.0 / np.maximum(sd, 1e-6)
    return beta, ci, sd


def _rotation_data(d: FlightData, af, f_n: np.ndarray, wind_n: np.ndarray):
    """(wdot + gyroscopic term (n,3) [rad/s^2], roll/pitch moments (n,2) [N m], sigma . f
    (n,) [N], regressor phi (n,3) [m/s]), all low-passed with FIT_LOWPASS_S, on every sample."""
    from pifdi_estimators.frames import quat_to_rotmat
    from pifdi_estimators.wind_moment import wind_moment
    t, w = d.t_s, d.omega_b_rad_s
    wdot = np.gradient(w, t, axis=0)
    J = np.diag(af.inertia_kg_m2)
    gyro = np.cross(w, w * J) / J
    tau_rp = f_n @ af.mixer[:2].T
    yaw_f = f_n @ np.asarray(af.geometry.sigma, dtype=float)
    phi = wind_moment(af.wind_moment_law, np.ones(3), wind_n[None, :] - d.v_n_m_s, quat_to_rotmat(d.q_nb))
    lp = [_lowpass(x, t, FIT_LOWPASS_S) for x in (wdot + gyro, tau_rp, yaw_f, phi)]
    return lp


def fit_rotation(d: FlightData, mask: np.ndarray, af, f_n: np.ndarray, wind_n: np.ndarray) -> dict[str, tuple]:
    """Per axis: {'roll'|'pitch'|'yaw': (beta, ci95, excited)}; beta = (g or g kappa, g C, g b)
    (without the C column when the axis is not excited). The C and b columns are nuisance terms
    here: the wind moment and the trim are fitted on the estimators' own residual
    (:func:`fit_wind_moment`, :func:`residual_trim`)."""
    lhs, tau_rp, yaw_f, phi = _rotation_data(d, af, f_n, wind_n)
    out = {}
    for a, name in enumerate(("roll", "pitch", "yaw")):
        drive = tau_rp[:, a] if a < 2 else yaw_f
        excited = bool(np.std(phi[mask, a]) > MIN_EXCITATION_M_S)
        cols = [drive[mask], *([phi[mask, a]] if excited else []), np.ones(int(mask.sum()))]
        beta, ci, _ = _lsq(np.column_stack(cols), lhs[mask, a])
        out[name] = (beta, ci, excited)
    return out


# ------------------------------------------------------------------ the whole identification
def identify(d: FlightData, params: Mapping[str, Any], mask: np.ndarray) -> Identification:
    """Fit the module docstring's models on the samples ``mask``; ``params`` the flat
    parameters to start from (mass, J_z, geometry, thrust curve). Returns the estimates and
    the ``airframe.*`` parameters they change."""
    from pifdi_estimators.airframe import build_airframe
    af = build_airframe(params)
    if int(mask.sum()) < 50:
        raise ValueError(f"only {int(mask.sum())} samples in flight in the segment: at least 50 are needed")
    ident = Identification(n_samples=int(mask.sum()), segment_s=(float(d.t_s[mask][0]), float(d.t_s[mask][-1])))
    frac, th, ci = _thrust_model(ident, d, mask, params)
    m, g, N = af.mass_kg, af.gravity_m_s2, af.n_motors
    _add(ident, "airframe.thrust_to_weight", N * th[0] / g, N * ci[0] / g, "-", ok_min=1.0)
    k, k_ci = th[1], ci[1]
    _add(ident, "airframe.c_drag_n_s_m", k * m, k_ci * m, "N s/m", ok_min=0.0,
         note=f"k = c_drag / m = {k:.3g} 1/s, for m = {m:g} kg")
    wind = np.array([th[2], th[3], 0.0]) / k if k > 0 else np.zeros(3)
    ident.notes.append(f"mean wind over the segment {np.hypot(*wind[:2]):.2f} m/s (fitted with the drag)")
    f_n = _rotor_lag(m * th[0] * frac, d.t_s, af.rotor_tau_s)
    rot = fit_rotation(d, mask, af, f_n, wind)
    J = np.diag(af.inertia_kg_m2).copy()
    for a_i, name in enumerate(("roll", "pitch")):
        beta, bci, _ = rot[name]
        gain, gci = beta[0], bci[0]
        e = _add(ident, f"airframe.inertia_kg_m2[{a_i}]", 1.0 / gain if gain > 0 else float("nan"),
                 gci / gain ** 2 if gain > 0 else float("inf"), "kg m^2", ok_min=0.0, note=f"for m = {m:g} kg")
        if e.used:
            J[a_i] = e.value
    beta, bci, _ = rot["yaw"]
    lever = beta[0] * J[2]
    e = _add(ident, "yaw lever (k_drag / k_thrust)", lever, bci[0] * J[2], "m", ok_min=0.0,
             note=f"for J_z = {J[2]:.4g} kg m^2 (kept)")
    _write(ident, af, params, J, lever if e.used else None)
    return ident


def _thrust_model(ident, d: FlightData, mask, params):
    """(thrust fractions, theta, ci) of the translation fit; with a battery voltage, the
    voltage-scaled model is kept only when it fits the accelerometer's z better than the
    plain one (the data decide whether the thrust follows the voltage)."""
    a = float(params.get("thrust_curve.linear_fraction", 1.0))
    v_ref = float(params.get("thrust_curve.reference_voltage_v", 0.0))
    frac = thrust_fractions(d, a, v_ref)
    th, ci, sd = fit_translation(d, mask, frac)
    if d.voltage_v is None or v_ref <= 0:
        return frac, th, ci
    plain = thrust_fractions(d, a, 0.0)
    th0, ci0, sd0 = fit_translation(d, mask, plain)
    keep = sd[2] <= sd0[2]
    verdict = ("the voltage scaling is kept" if keep else
               "thrust_curve.reference_voltage_v set to 0 (the thrust does not follow the voltage here)")
    ident.notes.append(f"thrust against the battery voltage: z residual {sd[2]:.4f} m/s^2 with s(V), {sd0[2]:.4f} "
                       f"without: {verdict}")
    if keep:
        return frac, th, ci
    ident.params["thrust_curve.reference_voltage_v"] = 0.0
    return plain, th0, ci0


def _add(ident, name, value, ci, unit, ok_min=None, note="") -> Estimate:
    """Append an estimate, used when finite, above ``ok_min`` and with a narrow enough interval."""
    used, why = True, note
    if not np.isfinite(value) or (ok_min is not None and value <= ok_min):
        used, why = False, f"outside the physical range; the given value is kept{'; ' + note if note else ''}"
    elif not np.isfinite(ci) or ci > MAX_REL_CI * abs(value):
        used, why = False, (f"95 % interval wider than {MAX_REL_CI:.0%} of the value; the given value is kept"
                            + (f"; {note}" if note else ""))
    e = Estimate(name, float(value), float(ci), unit, used, why)
    ident.estimates.append(e)
    return e


def _write(ident: Identification, af, params, J, lever) -> None:
    """The airframe parameters the used estimates change."""
    p = ident.params
    for e in ident.estimates:
        if e.used and e.name in ("airframe.thrust_to_weight", "airframe.c_drag_n_s_m"):
            p[e.name] = round(e.value, 5)
    p["airframe.inertia_kg_m2"] = [round(float(x), 6) for x in J]
    if lever is not None:
        p["airframe.k_drag_n_m_s2"] = float(f"{lever * af.k_thrust_n_s2:.5g}")


# ------------------------------------------------------------------ trim and threshold
def run_estimators(bag, params: Mapping[str, Any], with_wind: bool = False):
    """The bag through the estimators in this process (the replay's path):
    (status stamps (n,) [s], residual d_fault (n, 3) body FRD [N m]) and, ``with_wind``, the
    wind EKF's estimate at those stamps (n, 3) NED [m/s] (held from its last sample)."""
    from pifdi_estimators.ros.conversions import stamp_s
    from ..graph.replay import analyse_bag, edge_options
    quiet = logging.getLogger("pifdi.replay.estimators")     # its declarations are not this command's
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    try:
        msgs = analyse_bag(bag, params, {}, edge_options(params))
    finally:
        quiet.setLevel(level)
    st = [msgs["fault_status"][k] for k in sorted(msgs["fault_status"])]
    t = np.array([stamp_s(m.header.stamp) for m in st])
    r = np.array([[m.residual_n_m.x, m.residual_n_m.y, m.residual_n_m.z] for m in st])
    if not with_wind:
        return t, r
    wk = sorted(msgs["wind_velocity"])
    tw = np.array([k * 1e-9 for k in wk])
    w = np.array([[msgs["wind_velocity"][k].vector.x, msgs["wind_velocity"][k].vector.y,
                   msgs["wind_velocity"][k].vector.z] for k in wk])
    idx = np.clip(np.searchsorted(tw, t + 1e-9, side="right") - 1, 0, len(tw) - 1)
    return t, r, w[idx]


def fit_wind_moment(d: FlightData, t_s: np.ndarray, d_total_n_m: np.ndarray, wind_n_m_s: np.ndarray,
                    in_segment: np.ndarray) -> dict[str, Any]:
    r"""Eq. 2 fitted on the estimators' own output: with ``C_moment = 0`` their residual is the
    DOB's d_total, and per axis a, over the segment, for each law of :data:`LAWS`::

        d_total,a = C_a phi_a(w_hat - v) + b_a        (phi: d_wind with C = 1, w_hat the wind EKF's)

    (only b_a on an axis whose phi_a has a std below :data:`MIN_EXCITATION_M_S`). The law whose
    roll and pitch fits leave the smaller residual is kept. Returns {law, c (3,), ci (3,),
    excited (3,), rms: {law: N m}}."""
    from pifdi_estimators.frames import quat_to_rotmat
    from pifdi_estimators.wind_moment import wind_moment
    k = np.clip(np.searchsorted(d.t_s, t_s - 1e-9), 0, len(d.t_s) - 1)
    R = quat_to_rotmat(d.q_nb[k])
    fits, rms = {}, {}
    for law in LAWS:
        phi = wind_moment(law, np.ones(3), wind_n_m_s - d.v_n_m_s[k], R)[in_segment]
        y = d_total_n_m[in_segment]
        out = []
        for a in range(3):
            excited = bool(np.std(phi[:, a]) > MIN_EXCITATION_M_S)
            X = np.column_stack([*([phi[:, a]] if excited else []), np.ones(len(y))])
            beta, ci, r = _lsq(X, y[:, a])
            out.append((beta[0] if excited else np.nan, ci[0] if excited else np.nan, excited, r))
        fits[law] = out
        rms[law] = float(np.sqrt(np.mean(out[0][3] ** 2) + np.mean(out[1][3] ** 2)))
    law = min(LAWS, key=lambda x: rms[x])
    f = fits[law]
    return dict(law=law, c=np.array([x[0] for x in f]), ci=np.array([x[1] for x in f]),
                excited=np.array([x[2] for x in f]), rms=rms)


def wind_moment_estimates(ident: Identification, fit: Mapping[str, Any], nominal_n_s) -> np.ndarray:
    """The C_moment to write: each axis' fitted value where excited and its interval narrow enough
    (below MAX_REL_CI of it or C_ABS_CI_N_S), else the given one; the estimates appended."""
    c = np.asarray(nominal_n_s, dtype=float).copy()
    for a, name in enumerate(("roll", "pitch", "yaw")):
        label = f"airframe.c_moment_n_s[{a}]"
        if not fit["excited"][a]:
            ident.estimates.append(Estimate(label, c[a], float("nan"), "N s", False,
                                            f"{name}: airspeed regressor std below {MIN_EXCITATION_M_S} m/s in "
                                            "the segment; the given value is kept"))
            continue
        value, ci = float(fit["c"][a]), float(fit["ci"][a])
        used = ci <= max(MAX_REL_CI * abs(value), C_ABS_CI_N_S)
        ident.estimates.append(Estimate(label, value, ci, "N s", used, f"{name}, {fit['law']} law" if used else
                                        f"{name}: interval wider than {MAX_REL_CI:.0%} of the value and than "
                                        f"{C_ABS_CI_N_S} N s; the given value is kept"))
        if used:
            c[a] = value
    return c


def residual_trim(t_s: np.ndarray, d_fault: np.ndarray, in_segment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(trim (3,) [N m], its 95 % half-interval): the mean residual over the segment samples,
    the interval from the lag-1-corrected effective count (as :func:`_lsq`)."""
    x = d_fault[in_segment]
    if len(x) < 10:
        raise ValueError("fewer than 10 residual samples in the segment")
    ones = np.ones((len(x), 1))
    out = [_lsq(ones, x[:, a]) for a in range(3)]
    return np.array([o[0][0] for o in out]), np.array([o[1][0] for o in out])


def threshold_from(stat_n_m: np.ndarray, margin: float = 1.25) -> float:
    """The paper's rule: ``margin`` x the largest fault-free statistic [N m]."""
    s = np.asarray(stat_n_m, dtype=float)
    s = s[np.isfinite(s)]
    if not len(s):
        raise ValueError("no finite residual in the fault-free samples")
    return float(margin * np.max(s))


# ------------------------------------------------------------------ the observer's time constant
#: observer time constants tried after the rate-matched one [s]
OBSERVER_LADDER_S = (0.25, 0.5, 1.0, 2.0, 4.0)


def reference_residual_n_m(params: Mapping[str, Any], loss_fraction: float) -> float:
    """The smallest residual norm [N m] a loss of ``loss_fraction`` of one motor's hover thrust
    gives (eq. 4 with d_fault = -delta_f m_i), over the motors."""
    from pifdi_estimators.airframe import build_airframe
    af = build_airframe(params)
    return float(loss_fraction * af.hover_thrust_n * np.min(np.linalg.norm(af.mixer, axis=0)))


@dataclass
class ObserverTrial:
    tau_s: float
    trim_n_m: np.ndarray
    trim_ci_n_m: np.ndarray
    max_n_m: float
    median_n_m: float
    threshold_n_m: float


def settled_times(d: FlightData, segment: np.ndarray, settle_s: float) -> np.ndarray:
    """The segment's IMU stamps [s] at which the airborne gate (``settle_s`` after take-off) is open."""
    return d.t_s[segment & d.flight_mask(settle_s=settle_s)]


def observer_trial(bag, params: Mapping[str, Any], d: FlightData, segment: np.ndarray, tau_s: float, margin: float,
                   with_trim: bool = True) -> ObserverTrial:
    """Run the estimators with the observer ``tau_s`` (no trim); the mean residual (the trim) of
    the segment's samples the airborne gate lets through (``settle_s`` follows tau), and the
    threshold on the residual with it subtracted."""
    settings = observer_settings(tau_s)
    p = {**params, **settings, "trim.moment_n_m": [0.0, 0.0, 0.0]}
    t, r = run_estimators(bag, p)
    inside = stamps_in(t, settled_times(d, segment, settings["airborne.settle_s"]))
    trim, ci = residual_trim(t, r, inside) if with_trim else (np.zeros(3), np.zeros(3))
    stat = np.linalg.norm(r[inside] - trim, axis=1)
    return ObserverTrial(tau_s, trim, ci, float(np.max(stat)), float(np.median(stat)), threshold_from(stat, margin))


def choose_observer(bag, params: Mapping[str, Any], d: FlightData, segment: np.ndarray, margin: float,
                    target_n_m: float, with_trim: bool = True) -> tuple[ObserverTrial, list[ObserverTrial]]:
    """The shortest observer (the rate-matched ``dob.tau_s``, then :data:`OBSERVER_LADDER_S`)
    whose threshold is at most ``target_n_m``; the longest tried when none is. Returns
    (chosen, every trial)."""
    tau0 = float(params.get("dob.tau_s", 0.02))
    trials = []
    for tau in (tau0, *[x for x in OBSERVER_LADDER_S if x > tau0]):
        trials.append(observer_trial(bag, params, d, segment, tau, margin, with_trim))
        if trials[-1].threshold_n_m <= target_n_m:
            break
    return trials[-1], trials
