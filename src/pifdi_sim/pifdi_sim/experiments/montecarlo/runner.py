"""Monte Carlo engine (Case 2): N trials stepping together on the batch axis, over cores.

Every trial draws its wind, gust and fault from its own random stream
(``SeedSequence([master_seed, kind, index])``) and its sensor/turbulence noise from
streams keyed by its own seed, and trials are always grouped into chunks of a fixed size
whatever the number of worker processes. So the same master seed gives the same numbers
per trial on one core or on many, and a trial run alone through the single-vehicle path
gives the same result as inside a batch (to floating-point rounding of batched products).

Per trial only a summary is kept (no time series): detection time, isolated motor,
severity, the settled mean residual (Fig. 6), the largest pre-fault residual, and the same
for the standard-DOB baseline.
"""
from __future__ import annotations

import copy
import multiprocessing as mp
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from pifdi_estimators.isolation import isolate, isolation_scores, severity
from pifdi_estimators.pipeline import FdiConfig, FdiPipeline

from ...plant.faults import MODES as FAULT_MODES
from ..scenario import GustSpec, TrialSpec, resolve_scenario_path
from ...plant.simulation import Simulation

KIND_FAULTY, KIND_FREE = 1, 0
SEED_STRIDE = 1_000_000
FREE_OFFSET = 500_000


@dataclass
class McScenario:
    name: str
    seed: int
    calibration_seed: int
    n_trials: int
    fault_free_trials: int
    duration_s: float
    altitude_m: float
    ranges: dict
    severity_bands: list
    wind_bands_m_s: list
    threshold_n_m: float | None = None
    path: str = ""

    @classmethod
    def load(cls, name_or_path: str = "case2") -> "McScenario":
        path = resolve_scenario_path(name_or_path)
        d = yaml.safe_load(path.read_text())
        if "ranges" not in d:
            raise ValueError(f"{path.name}: not a Monte Carlo scenario (no 'ranges')")
        sc = cls(str(d.get("name", path.stem)), int(d["seed"]), int(d.get("calibration_seed", d["seed"] + 7)),
                 int(d.get("n_trials", 300)), int(d.get("fault_free_trials", d.get("n_trials", 300))),
                 float(d["duration_s"]), float(d.get("altitude_m", 10.0)), dict(d["ranges"]),
                 list(d.get("severity_bands", [0.05, 0.1, 0.2, 0.3, 0.4])),
                 list(d.get("wind_bands_m_s", [0, 5, 10, 15])),
                 d.get("threshold_n_m"), str(path))
        if sc.seed == sc.calibration_seed:
            raise ValueError(f"{path.name}: calibration_seed must differ from seed")
        return sc


def _u(rng, lo_hi):
    lo, hi = float(lo_hi[0]), float(lo_hi[1])
    return float(lo + (hi - lo) * rng.random())


def make_trials(sc: McScenario, master_seed: int, n: int, faulty: bool, n_motors: int,
                start: int = 0, hover_thrust_n: float | None = None) -> list[TrialSpec]:
    """Trials ``start .. start+n-1`` of a kind; each draws from its own stream.

    With ``fault_mode: thrust_bias`` the drawn ``fault_fraction`` is the bias's size as a
    fraction of the hover thrust per motor ``hover_thrust_n`` [N] (required then), and its
    sign is a gain (+) with probability ``fault_gain_share`` (default 0.5), else a loss:
    ``bias_n = +-fraction * hover_thrust_n``. The sign is drawn last, so the other draws are
    those of the same trial index in any other mode."""
    r = sc.ranges
    mode = r.get("fault_mode", "partial_loss")
    if faulty and mode == "thrust_bias" and not (hover_thrust_n and hover_thrust_n > 0):
        raise ValueError("fault_mode thrust_bias: make_trials needs hover_thrust_n > 0 [N]")
    out = []
    for idx in range(start, start + n):
        rng = np.random.default_rng(np.random.SeedSequence([master_seed, KIND_FAULTY if faulty else KIND_FREE, idx]))
        speed = _u(rng, r["mean_speed_m_s"])
        direc = np.deg2rad(_u(rng, r["mean_direction_deg"]))
        t_fault = _u(rng, r["fault_time_s"])
        motor = int(rng.integers(1, n_motors + 1))
        frac = _u(rng, r["fault_fraction"])
        g_mag = _u(rng, r["gust_magnitude_m_s"])
        g_dir = np.deg2rad(_u(rng, r["gust_direction_deg"]))
        g_dur = _u(rng, r["gust_duration_s"])
        at_fault = rng.random() < float(r.get("gust_peak_at_fault_fraction", 0.0))
        peak = t_fault if at_fault else _u(rng, r["gust_peak_s"])
        w20 = r.get("turbulence_w20", "mean_wind")
        w20 = speed if w20 == "mean_wind" else float(w20)
        seed = master_seed * SEED_STRIDE + (0 if faulty else FREE_OFFSET) + idx
        fault = ({"mode": mode, "motor": motor, "fraction": frac, "t_start_s": t_fault}
                 if faulty else {"mode": "none"})
        if faulty and mode == "thrust_bias":
            gain = rng.random() < float(r.get("fault_gain_share", 0.5))
            fault["bias_n"] = (1.0 if gain else -1.0) * frac * float(hover_thrust_n)
        # W20 0 = no turbulence, a gust of 0 m/s = none (a steady wind; the draws stay the same)
        out.append(TrialSpec(seed=seed, mean_speed_m_s=speed, mean_dir_rad=direc, turbulence=w20 > 0, w20_m_s=w20,
                             altitude_m=sc.altitude_m,
                             gusts=[GustSpec(max(0.0, peak - g_dur / 2), g_dur, g_mag, g_dir)] if g_mag > 0 else [],
                             fault=fault))
    return out


# --------------------------------------------------------------------------- running
AIRSPEED_BIN_EDGES_M_S = np.arange(0.0, 32.5, 2.5)     # for calibrating an airspeed-scheduled threshold
SUMMARY_FIELDS = ("det_t", "det_motor", "det_kind", "sev_frac", "sev_n", "settled", "res_roll", "res_pitch", "res_yaw",
                  "max_prefault_res", "base_det_t", "base_det_motor", "base_sev_frac", "base_res_roll",
                  "base_res_pitch", "base_res_yaw", "base_max_prefault_res")


def run_summary(params: Mapping[str, Any], trials: Sequence[TrialSpec], duration_s: float,
                threshold_n_m: float, progress=None) -> dict[str, np.ndarray]:
    """Run a batch of trials through plant + PI-FDI; return per-trial summary arrays."""
    sim = Simulation(params, trials)
    cfg = FdiConfig.from_params(params)
    B = sim.B
    fdi = FdiPipeline(sim.af_nominal, cfg, B, threshold_n_m)
    af = sim.af_nominal
    t_fault = sim.faults.t_start_s
    settle = cfg.severity_delay_s + cfg.severity_window_s
    n_steps = int(round(duration_s / sim.dt_imu_s)) + 1
    out = {k: np.full(B, np.nan) for k in SUMMARY_FIELDS}
    out["det_motor"][:] = 0
    out["det_kind"][:] = 0
    out["base_det_motor"][:] = 0
    out["settled"][:] = 0
    out["max_prefault_res"][:] = 0
    out["base_max_prefault_res"][:] = 0
    out["max_prefault_res_calib"] = np.zeros(B)   # max_prefault_res over the samples a calibration counts
    out["max_prefault_cusum"] = np.zeros(B)     # largest CUSUM statistic g before the fault [s] (0 without CUSUM)
    out["max_alt_dev_after_fault_m"] = np.zeros(B)   # largest |altitude - reference| after the fault [m]
    out["reconfigured_t"] = np.full(B, np.nan)  # when the allocation dropped the reported motor [s]
    captured = np.zeros(B, dtype=bool)
    nb = AIRSPEED_BIN_EDGES_M_S.size
    bin_max = np.zeros((B, nb))          # max detector statistic per estimated-airspeed bin, pre-fault
    bin_max_blocked = np.zeros((B, nb))  # the same over the samples the saturation inhibit blocks
    rows = np.arange(B)
    base_sum = np.zeros((B, 3))
    base_n = np.zeros(B)
    base_f_sum = np.zeros((B, af.n_motors))    # modelled thrusts over the same window [N]
    # the first and last fault start of the batch (inf / -inf when none): before the first,
    # no trial is past its fault; from the last on, every trial is
    t_fault_min = float(np.min(t_fault))
    t_fault_max = float(np.max(t_fault))
    no_capture = np.zeros(B, dtype=bool)
    for k in range(n_steps):
        s = sim.step(truth=False)
        o = fdi.step(s.fdi)
        iso = o["iso"]
        new_rc = sim.apply_fault_report(iso.fault_kind, iso.motor_idx)      # closes the loop if configured
        t = s.t_s
        # (the "any" tests below skip updates that would leave every value unchanged)
        if new_rc.any():
            out["reconfigured_t"] = np.where(new_rc, t, out["reconfigured_t"])
        if t >= t_fault_min:
            dev = np.abs(sim.plant.state.x[:, 2] - sim.p_ref_n_m[:, 2])
            out["max_alt_dev_after_fault_m"] = np.where(t >= t_fault, np.maximum(out["max_alt_dev_after_fault_m"], dev),
                                                        out["max_alt_dev_after_fault_m"])
        pre = t < t_fault
        any_pre = t < t_fault_max
        if iso.armed and any_pre:
            out["max_prefault_res"] = np.where(pre, np.maximum(out["max_prefault_res"], iso.residual_norm_n_m),
                                               out["max_prefault_res"])
            # calibration: not the samples the saturation inhibit blocks (IsolatorStage.counts_for_calibration)
            cnt = pre & fdi.isolator.counts_for_calibration(t)
            out["max_prefault_res_calib"] = np.where(cnt, np.maximum(out["max_prefault_res_calib"],
                                                                     iso.residual_norm_n_m),
                                                     out["max_prefault_res_calib"])
            b = np.searchsorted(AIRSPEED_BIN_EDGES_M_S, fdi.wind.airspeed_m_s, side="right") - 1
            b = np.minimum(np.maximum(b, 0), nb - 1)
            cur = bin_max[rows, b]
            bin_max[rows, b] = np.where(cnt, np.maximum(cur, iso.statistic_n_m), cur)
            blk = pre & ~cnt
            if blk.any():
                cur = bin_max_blocked[rows, b]
                bin_max_blocked[rows, b] = np.where(blk, np.maximum(cur, iso.statistic_n_m), cur)
            g = getattr(fdi.isolator.detector, "g", None)
            if g is not None:
                out["max_prefault_cusum"] = np.where(pre, np.maximum(out["max_prefault_cusum"], g),
                                                     out["max_prefault_cusum"])
        base_r = o["baseline_residual_n_m"]
        if fdi.baseline.reference is not None and any_pre:
            bn = fdi.baseline.residual_norm_n_m           # np.linalg.norm(base_r, axis=1)
            out["base_max_prefault_res"] = np.where(pre, np.maximum(out["base_max_prefault_res"], bn),
                                                    out["base_max_prefault_res"])
        # PI-FDI: capture the reported diagnosis `settle` seconds after the detection
        det_t = iso.detection_time_s
        cap = iso.detected & ~captured & (t >= det_t + settle - 1e-9) if iso.detected.any() else no_capture
        if cap.any() or k == n_steps - 1:
            if k == n_steps - 1:
                cap = iso.detected & ~captured
            r = np.where(iso.detected[:, None], fdi.isolator.r_sev, iso.d_fault_n_m)
            out["sev_frac"] = np.where(cap, iso.severity_fraction, out["sev_frac"])
            out["sev_n"] = np.where(cap, iso.severity_n, out["sev_n"])
            out["det_motor"] = np.where(cap, iso.motor_idx + 1, out["det_motor"])
            out["det_kind"] = np.where(cap, iso.fault_kind, out["det_kind"])
            out["settled"] = np.where(cap, (t >= det_t + settle - 1e-9).astype(float), out["settled"])
            for j, name in enumerate(("res_roll", "res_pitch", "res_yaw")):
                out[name] = np.where(cap, r[:, j], out[name])
            captured |= cap
        # baseline: same detector on the raw DOB change; diagnosis from its mean residual
        bdet = fdi.baseline.detector
        if bdet.detected.any():
            bt = bdet.detection_time_s
            in_win = bdet.detected & (t >= bt + cfg.severity_delay_s - 1e-9) & (t < bt + settle - 1e-9)
            if in_win.any():    # (adding 0.0 elsewhere leaves base_sum's values as they are)
                base_sum += np.where(in_win[:, None], base_r, 0.0)
                base_f_sum += np.where(in_win[:, None], fdi.isolator.lag.value, 0.0)
                base_n += in_win
        if progress is not None and k % 250 == 0:
            progress(k, n_steps)
    out["det_t"] = fdi.isolator.detector.detection_time_s.copy()
    out["base_det_t"] = fdi.baseline.detector.detection_time_s.copy()
    has = base_n > 0
    r_base = np.where(has[:, None], base_sum / np.maximum(base_n, 1)[:, None], 0.0)
    bm = isolate(isolation_scores(r_base, af.mixer))
    # eq. 7's fraction: the mean residual over the mean modelled thrust of the same window
    f_base = np.where(has[:, None], base_f_sum / np.maximum(base_n, 1)[:, None], af.hover_thrust_n)
    sev_n, frac = severity(r_base, af.mixer, bm, f_base)
    out["base_det_motor"] = np.where(has, bm + 1, 0).astype(float)
    out["base_sev_frac"] = np.where(has, frac, np.nan)
    out["base_sev_n"] = np.where(has, sev_n, np.nan)
    for j, name in enumerate(("base_res_roll", "base_res_pitch", "base_res_yaw")):
        out[name] = np.where(has, r_base[:, j], np.nan)
    # the truth of each trial
    out["fault_t"] = t_fault.copy()
    out["fault_motor"] = sim.faults.motor.astype(float)
    out["fault_fraction"] = sim.faults.fraction.copy()
    out["fault_mode"] = sim.faults.mode.astype(float)
    out["fault_bias_n"] = sim.faults.bias_n.copy()
    # the fault's size as a loss fraction (> 0 loss, < 0 gain): the loss fraction, or for a
    # thrust bias -bias / hover thrust per motor
    out["fault_size_frac"] = np.where(sim.faults.mode == FAULT_MODES["thrust_bias"],
                                      -sim.faults.bias_n / af.hover_thrust_n, sim.faults.fraction)
    out["hover_thrust_n"] = np.full(B, af.hover_thrust_n)
    out["mean_speed_m_s"] = np.array([tr.mean_speed_m_s for tr in trials])
    out["gust_m_s"] = np.array([tr.gusts[0].magnitude_m_s if tr.gusts else 0.0 for tr in trials])
    out["gust_peak_s"] = np.array([tr.gusts[0].t_start_s + tr.gusts[0].duration_s / 2 if tr.gusts else np.nan
                                   for tr in trials])
    out["seed"] = np.array([tr.seed for tr in trials], dtype=float)
    out["stat_bin_max"] = bin_max
    out["stat_bin_max_blocked"] = bin_max_blocked
    return out


# ------------------------------------------------------------ BLAS threads
# OpenBLAS wakes its worker threads even for the small LAPACK/BLAS calls of a batch (the
# Dryden set-up's expm, ...). With one worker process per core those threads have no core
# of their own: every such call then waits for a scheduler slice (measured: 2.4 s instead
# of 0.05 s to build one 150-trial Simulation while the other core is busy). The hot-loop
# products are far below OpenBLAS's threading threshold, so one thread per process
# computes exactly the same numbers.
_BLAS_THREAD_FUNCS = (("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
                      ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
                      ("openblas_set_num_threads64_", "openblas_get_num_threads64_"),
                      ("openblas_set_num_threads", "openblas_get_num_threads"))


def _openblas_thread_controls() -> list:
    """(set, get) ctypes functions of every OpenBLAS loaded in this process (numpy's and
    scipy's each have their own); empty where this cannot be found out (non-Linux, MKL)."""
    import ctypes
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ".so" in ln})
    except OSError:
        return []
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for set_name, get_name in _BLAS_THREAD_FUNCS:
            if hasattr(lib, set_name) and hasattr(lib, get_name):
                out.append((getattr(lib, set_name), getattr(lib, get_name)))
                break
    return out


def _limit_blas_threads(n: int) -> list:
    """Set every loaded OpenBLAS to ``n`` threads; returns [(set_fn, previous count)]."""
    saved = []
    for set_fn, get_fn in _openblas_thread_controls():
        saved.append((set_fn, int(get_fn())))
        set_fn(int(n))
    return saved


class _SingleThreadedBlas:
    """Context manager: one OpenBLAS thread in this process, restored on exit."""

    def __enter__(self):
        self._saved = _limit_blas_threads(1)
        return self

    def __exit__(self, *exc):
        for set_fn, n in self._saved:
            set_fn(n)
        return False


def _worker_init():
    _limit_blas_threads(1)                 # a pool worker, for its whole life


def _worker(args):
    """One chunk in a pool worker. An exception comes back as the chunk's result, not
    raised: raised, it surfaced in the parent while the pool's task thread was still handing
    out chunks, and ``Pool.terminate()`` then hung at times on that thread (seen once in the
    suite: the task thread waiting on the input queue's lock, the workers already gone)."""
    params, trials, duration, thr = args
    try:
        return run_summary(params, trials, duration, thr)
    except Exception as exc:          # noqa: BLE001 -- re-raised in the parent
        import pickle
        try:
            pickle.dumps(exc)
        except Exception:             # noqa: BLE001 -- an exception pickle cannot carry
            exc = RuntimeError(f"{type(exc).__name__}: {exc}")
        return exc


def run_trials(params: Mapping[str, Any], trials: Sequence[TrialSpec], duration_s: float, threshold_n_m: float,
               *, workers: int | None = None, chunk_size: int = 150, progress=None) -> dict[str, np.ndarray]:
    """Run trials in fixed-size chunks on ``workers`` processes; concatenate in trial order."""
    p = dict(params)
    p["wind_ekf.backend"] = "vectorized"   # the batched twin of filterpy's EKF (tested equal to 1e-9)
    chunks = [list(trials[i:i + chunk_size]) for i in range(0, len(trials), chunk_size)]
    workers = max(1, min(workers or os.cpu_count() or 1, len(chunks)))
    jobs = [(p, c, duration_s, threshold_n_m) for c in chunks]
    results = []
    if workers == 1:
        with _SingleThreadedBlas():
            for i, j in enumerate(jobs):
                results.append(run_summary(*j))
                if progress:
                    progress(i + 1, len(jobs))
    else:
        ctx = mp.get_context("fork")
        with ctx.Pool(workers, initializer=_worker_init) as pool:
            # every chunk is collected before the pool is left (_worker); the first error is then raised
            for i, r in enumerate(pool.imap(_worker, jobs)):
                results.append(r)
                if progress and not isinstance(r, BaseException):
                    progress(i + 1, len(jobs))
        for r in results:
            if isinstance(r, BaseException):
                raise r
    return {k: np.concatenate([r[k] for r in results]) for k in results[0]}


# --------------------------------------------------------------------------- metrics
METHODS = (("pifdi", ""), ("standard_dob", "base_"))


def _band_labels(edges, fmt):
    return [fmt(a, b) for a, b in zip(edges[:-1], edges[1:])]


def _stats(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"n": 0, "median": None, "p95": None, "max": None}
    return {"n": int(x.size), "median": float(np.median(x)), "p95": float(np.percentile(x, 95)),
            "max": float(x.max())}


def mc_metrics(faulty: Mapping[str, np.ndarray], free: Mapping[str, np.ndarray], sc: McScenario,
               n_motors: int, threshold_n_m: float) -> dict[str, Any]:
    """Detection, false alarms, isolation, latency and severity, for PI-FDI and the baseline.

    Thrust-bias trials are banded by the bias's size as a fraction of the hover thrust; a
    PI-FDI isolation is correct only with the right motor *and* sign (gain reported for a
    positive bias, loss for a negative one), and the severity error is that of the signed
    size in newtons, in percentage points of the hover thrust. The standard DOB is
    loss-only (eq. 6): a gain reads as the mirror motor's loss, and counts as wrong."""
    sev_edges, wind_edges = sc.severity_bands, sc.wind_bands_m_s
    speed, fault_t = faulty["mean_speed_m_s"], faulty["fault_t"]
    size = faulty.get("fault_size_frac", faulty["fault_fraction"])      # > 0 loss, < 0 gain
    frac = np.abs(size)
    bias = faulty.get("fault_mode", np.zeros_like(frac)) == FAULT_MODES["thrust_bias"]
    hover = faulty.get("hover_thrust_n", np.ones_like(frac))
    true_motor = faulty["fault_motor"].astype(int)
    sev_bin = np.clip(np.digitize(frac, sev_edges[1:-1]), 0, len(sev_edges) - 2)
    wind_bin = np.clip(np.digitize(speed, wind_edges[1:-1]), 0, len(wind_edges) - 2)
    sev_labels = _band_labels(sev_edges, lambda a, b: f"{100 * a:.0f}-{100 * b:.0f} %")
    wind_labels = _band_labels(wind_edges, lambda a, b: f"{a:.0f}-{b:.0f} m/s")
    res: dict[str, Any] = {"threshold_n_m": float(threshold_n_m), "n_faulty": int(frac.size),
                           "n_fault_free": int(free["det_t"].size), "severity_bands": sev_labels,
                           "wind_bands": wind_labels}
    for name, pre in METHODS:
        det_t = faulty[pre + "det_t"]
        motor = faulty[pre + "det_motor"].astype(int)
        pre_alarm = np.isfinite(det_t) & (det_t < fault_t)
        detected = np.isfinite(det_t) & (det_t >= fault_t)
        m: dict[str, Any] = {}
        correct = detected & (motor == true_motor)
        if bias.any():
            if pre == "":      # the sign reported: gain (kind 2) for a positive bias, else a loss
                kind = faulty["det_kind"].astype(int)
                correct &= ~bias | ((kind == 2) == (size < 0))
            m["n_thrust_bias"] = int(bias.sum())
        m["detection_rate"] = float(detected.mean())
        m["detection_rate_by_severity"] = [float(detected[sev_bin == b].mean()) if (sev_bin == b).any() else None
                                           for b in range(len(sev_labels))]
        m["detection_rate_by_wind"] = [float(detected[wind_bin == b].mean()) if (wind_bin == b).any() else None
                                       for b in range(len(wind_labels))]
        m["false_alarms_fault_free"] = int(np.isfinite(free[pre + "det_t"]).sum())
        m["false_alarms_prefault"] = int(pre_alarm.sum())
        m["isolation_accuracy_detected"] = float(correct.sum() / detected.sum()) if detected.any() else None
        m["isolation_accuracy_overall"] = float(correct.mean())
        conf = np.zeros((n_motors, n_motors + 1), dtype=int)      # last column: not detected
        for tm, dm, d in zip(true_motor, motor, detected):
            conf[tm - 1, (dm - 1) if d and dm > 0 else n_motors] += 1
        m["confusion"] = conf.tolist()
        lat = np.where(detected, det_t - fault_t, np.nan)
        m["latency_s"] = _stats(lat)
        m["latency_s_by_severity"] = [_stats(lat[sev_bin == b]) for b in range(len(sev_labels))]
        near20 = (frac >= 0.15) & (frac < 0.25)
        m["latency_s_20pct"] = _stats(lat[near20])
        sev_n_key = "sev_n" if pre == "" else "base_sev_n"
        est = np.where(bias, faulty.get(sev_n_key, np.full_like(frac, np.nan)) / hover, faulty[pre + "sev_frac"])
        err = np.where(correct, 100.0 * (est - size), np.nan)
        e = err[np.isfinite(err)]
        m["severity_error_pp"] = ({"mean_abs": float(np.mean(np.abs(e))), "p95_abs": float(np.percentile(np.abs(e), 95)),
                                   "mean_signed": float(np.mean(e)), "n": int(e.size)} if e.size else None)
        key = "max_prefault_res" if pre == "" else "base_max_prefault_res"
        m["max_residual_fault_free_n_m"] = float(np.nanmax(free[key])) if free[key].size else None
        res[name] = m
    return res


def closed_loop_metrics(faulty: Mapping[str, np.ndarray], tolerance_m: float = 1.0) -> dict[str, Any] | None:
    """Closing the loop (``controller.reconfigure_on_failure``): complete failures declared
    (kind 3) on the right motor, the trials whose allocation dropped a motor, when, and how
    far the altitude strayed from its reference after the fault; None when no trial was
    reconfigured."""
    rc_t = np.asarray(faulty.get("reconfigured_t", []), dtype=float)
    if rc_t.size == 0 or not np.isfinite(rc_t).any():
        return None
    dev = np.asarray(faulty["max_alt_dev_after_fault_m"], dtype=float)
    det = np.isfinite(faulty["det_t"]) & (faulty["det_t"] >= faulty["fault_t"])
    ok = det & (faulty["det_motor"] == faulty["fault_motor"]) & (faulty["det_kind"] == 3)
    return {"n": int(dev.size), "detected": int(det.sum()), "isolated_as_complete": int(ok.sum()),
            "reconfigured": int(np.isfinite(rc_t).sum()),
            "reconfiguration_latency_s": _stats(rc_t - faulty["fault_t"]),
            "tolerance_m": float(tolerance_m), "held_within_tolerance": int((dev <= tolerance_m).sum()),
            "altitude_dev_median_m": float(np.median(dev)), "altitude_dev_max_m": float(dev.max())}


def _fmt_pct(x):
    return "-" if x is None else f"{100 * x:.1f} %"


def metrics_table(m: Mapping[str, Any]) -> str:
    a, b = m["pifdi"], m["standard_dob"]

    def row(name, x, y):
        return f"| {name:<42} | {x:<20} | {y:<20} |"

    def lat(s):
        return "-" if not s or s["n"] == 0 else f"{s['median']:.3f} / {s['p95']:.3f} / {s['max']:.3f}"

    thr = (f"PI-FDI threshold scheduled on airspeed ({m['schedule']}), standard DOB fixed "
           f"{m['threshold_n_m']:.3f} N m" if m.get("schedule") else
           f"threshold {m['threshold_n_m']:.3f} N m (same detector for both)")
    lines = [f"Monte Carlo: {m['n_faulty']} faulty + {m['n_fault_free']} fault-free trials, {thr}", "",
             row("metric", "PI-FDI", "standard DOB"), row("-" * 42, "-" * 20, "-" * 20),
             row("detection rate (all faults)", _fmt_pct(a["detection_rate"]), _fmt_pct(b["detection_rate"]))]
    for i, lab in enumerate(m["severity_bands"]):
        lines.append(row(f"  severity {lab}", _fmt_pct(a["detection_rate_by_severity"][i]),
                         _fmt_pct(b["detection_rate_by_severity"][i])))
    for i, lab in enumerate(m["wind_bands"]):
        lines.append(row(f"  mean wind {lab}", _fmt_pct(a["detection_rate_by_wind"][i]),
                         _fmt_pct(b["detection_rate_by_wind"][i])))
    lines += [
        row("false alarms, fault-free trials", f"{a['false_alarms_fault_free']} / {m['n_fault_free']}",
            f"{b['false_alarms_fault_free']} / {m['n_fault_free']}"),
        row("false alarms, pre-fault windows", f"{a['false_alarms_prefault']} / {m['n_faulty']}",
            f"{b['false_alarms_prefault']} / {m['n_faulty']}"),
        row("isolation accuracy, detected faults", _fmt_pct(a["isolation_accuracy_detected"]),
            _fmt_pct(b["isolation_accuracy_detected"])),
        row("isolation accuracy, all faults", _fmt_pct(a["isolation_accuracy_overall"]),
            _fmt_pct(b["isolation_accuracy_overall"])),
        row("latency median / p95 / max [s]", lat(a["latency_s"]), lat(b["latency_s"])),
    ]
    for i, lab in enumerate(m["severity_bands"]):
        lines.append(row(f"  latency, severity {lab}", lat(a["latency_s_by_severity"][i]),
                         lat(b["latency_s_by_severity"][i])))

    def sev(s):
        return "-" if not s else f"{s['mean_abs']:.2f} / {s['p95_abs']:.2f}"
    lines.append(row("severity error mean / p95 [pp]", sev(a["severity_error_pp"]), sev(b["severity_error_pp"])))
    n3 = lambda x: "-" if x is None else f"{x:.3f}"          # None: no fault-free trials
    lines.append(row("max residual, fault-free trials [N m]", n3(a["max_residual_fault_free_n_m"]),
                     n3(b["max_residual_fault_free_n_m"])))
    c = m.get("closed_loop")
    if c:                 # the loop was closed on PI-FDI's reports
        n = c["n"]
        lines += [row("reported complete, right motor", f"{c['isolated_as_complete']} / {n}", "-"),
                  row("allocation reconfigured", f"{c['reconfigured']} / {n}", "-"),
                  row("  after the fault median / p95 / max [s]", lat(c["reconfiguration_latency_s"]), "-"),
                  row(f"altitude within {c['tolerance_m']:g} m after the fault", f"{c['held_within_tolerance']} / {n}",
                      "-"),
                  row("altitude deviation median / max [m]",
                      f"{c['altitude_dev_median_m']:.2f} / {c['altitude_dev_max_m']:.2f}", "-")]
    return "\n".join(lines)


def table2(m: Mapping[str, Any], case1: Mapping[str, Any] | None = None) -> str:
    """The paper's Table 2, regenerated from these runs (Case 1 figures when given)."""
    a, b = m["pifdi"], m["standard_dob"]

    def row(name, x, y, px, py):
        return f"| {name:<36} | {x:<22} | {y:<22} | {px:<18} | {py:<14} |"
    lat_b = "N/A (false alarm)" if case1 and case1.get("baseline_false_alarm") else "-"
    lines = ["Table 2 (regenerated)", "",
             row("metric", "standard DOB (ours)", "PI-FDI (ours)", "standard DOB (paper)", "PI-FDI (paper)"),
             row("-" * 36, "-" * 22, "-" * 22, "-" * 18, "-" * 14)]
    if case1:
        lines.append(row("max residual, wind only (Case 1 P2)", f"{case1['p2_raw_dob_max_n_m']:.2f} N m",
                         f"{case1['p2_max_residual_n_m']:.2f} N m", "0.8 N m", "0.2 N m"))
        lines.append(row("detection latency (Case 1, 20 %)", lat_b, f"{case1['latency_s']:.3f} s", "N/A (false alarm)", "0.18 s"))
    nm = lambda x: "-" if x is None else f"{x:.2f} N m"        # None: no fault-free trials
    lines.append(row("max residual, fault-free MC trials", nm(b["max_residual_fault_free_n_m"]),
                     nm(a["max_residual_fault_free_n_m"]), "-", "-"))
    s20a, s20b = a["latency_s_20pct"], b["latency_s_20pct"]
    lines.append(row("MC latency, 15-25 % faults (median)", "-" if not s20b["n"] else f"{s20b['median']:.3f} s",
                     "-" if not s20a["n"] else f"{s20a['median']:.3f} s", "-", "-"))
    lines.append(row(f"isolation accuracy ({m['n_faulty']} trials)",
                     f"{_fmt_pct(b['isolation_accuracy_detected'])} of detected",
                     f"{_fmt_pct(a['isolation_accuracy_detected'])} of detected", "Low (ambiguity)", ">99 %"))
    lines.append(row("false alarms (fault-free trials)", f"{b['false_alarms_fault_free']} / {m['n_fault_free']}",
                     f"{a['false_alarms_fault_free']} / {m['n_fault_free']}", "-", "near zero"))
    return "\n".join(lines)


def write_csv(path, faulty, free) -> None:
    keys = [k for k in faulty.keys() if np.asarray(faulty[k]).ndim == 1]
    with open(path, "w") as fh:
        fh.write("kind,index," + ",".join(keys) + "\n")
        for kind, d in (("faulty", faulty), ("fault_free", free)):
            n = d[keys[0]].size
            for i in range(n):
                vals = []
                for k in keys:
                    v = d[k][i]
                    vals.append("" if not np.isfinite(v) else repr(float(v)))
                fh.write(f"{kind},{i}," + ",".join(vals) + "\n")


# --------------------------------------------------------------------------- command
def build_parser():
    import argparse
    ap = argparse.ArgumentParser(prog="pifdi-montecarlo", description=(
        "Case 2: the Monte Carlo of the paper. Runs N faulty and N fault-free randomised trials "
        "(config/scenarios/case2.yaml) on the batch axis over the machine's cores, prints the "
        "metrics for PI-FDI and the standard-DOB baseline side by side and Table 2, writes a "
        "per-trial CSV, a JSON summary and PNG figures."))
    ap.add_argument("--scenario", default="case2", help="Monte Carlo scenario (default: case2)")
    ap.add_argument("--trials", type=int, default=None, help="number of faulty trials (default: the scenario's)")
    ap.add_argument("--fault-free", type=int, default=None, help="number of fault-free trials (default: the scenario's)")
    ap.add_argument("--seed", type=int, default=None, help="master seed (default: the scenario's evaluation seed)")
    ap.add_argument("--threshold", type=float, default=None,
                    help="detector threshold [N m] (default: the scenario's calibrated threshold_n_m)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    ap.add_argument("--chunk-size", type=int, default=150, help="trials per batch (fixed, so results do not depend on --workers)")
    ap.add_argument("--out", default="out/case2", help="directory for CSV, JSON and figures (default: out/case2)")
    ap.add_argument("--json", metavar="PATH", help="JSON summary path (default: OUT/case2.json)")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    from ...cli_common import add_params_args
    add_params_args(ap)
    return ap


def run_case2(params, sc: McScenario, *, n_faulty, n_free, seed, threshold, workers, chunk_size, progress=None):
    from pifdi_estimators.airframe import build_airframe
    af = build_airframe(params)
    n_motors = af.n_motors
    faulty_trials = make_trials(sc, seed, n_faulty, True, n_motors, hover_thrust_n=af.hover_thrust_n)
    free_trials = make_trials(sc, seed, n_free, False, n_motors)
    allt = faulty_trials + free_trials
    res = run_trials(params, allt, sc.duration_s, threshold, workers=workers, chunk_size=chunk_size, progress=progress)
    faulty = {k: v[:n_faulty] for k, v in res.items()}
    free = {k: v[n_faulty:] for k, v in res.items()}
    return faulty, free


def main(argv=None) -> int:
    import logging
    import sys
    import time

    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.params import ParameterError

    from ...cli_common import Progress, parse_overrides, setup_logging
    from ..case1_metrics import write_json
    from ...plant.simulation import merged_params

    args = build_parser().parse_args(argv)
    setup_logging(args.quiet)
    log = logging.getLogger("pifdi.montecarlo")
    try:
        params = merged_params(args.params, parse_overrides(args.set))
        sc = McScenario.load(args.scenario)
        thr = args.threshold if args.threshold is not None else sc.threshold_n_m
        if thr is None or not np.isfinite(thr) or thr <= 0:
            raise ValueError(f"no valid threshold: run `pifdi-calibrate --scenario {sc.name} --write` or pass --threshold")
        n_faulty = sc.n_trials if args.trials is None else args.trials
        n_free = sc.fault_free_trials if args.fault_free is None else args.fault_free
        if n_faulty < 1 or n_free < 0:
            raise ValueError("--trials must be >= 1 and --fault-free >= 0")
        seed = sc.seed if args.seed is None else args.seed
        if seed == sc.calibration_seed:
            raise ValueError("the evaluation seed must differ from the calibration seed")
        prog = Progress(f"{sc.name}: {n_faulty + n_free} trials", not args.quiet)
        t0 = time.perf_counter()
        faulty, free = run_case2(params, sc, n_faulty=n_faulty, n_free=n_free, seed=seed, threshold=thr,
                                 workers=args.workers, chunk_size=args.chunk_size, progress=prog)
        prog.done()
        wall = time.perf_counter() - t0
    except (ParameterError, ValueError, FileNotFoundError) as exc:
        log.error("%s", exc)
        return 2
    af = build_airframe(params)
    m = mc_metrics(faulty, free, sc, af.n_motors, thr)
    closed = closed_loop_metrics(faulty)
    if closed:
        m["closed_loop"] = closed
    from pifdi_estimators.pipeline import FdiConfig
    fc = FdiConfig.from_params(params)
    if fc.threshold_mode == "airspeed_schedule":
        m["schedule"] = {"airspeed_m_s": list(fc.schedule_airspeed_m_s), "threshold_n_m": list(fc.schedule_threshold_n_m),
                         "axis_weights": list(fc.axis_weights)}
    m.update(wall_time_s=wall, seed=seed, workers=args.workers, chunk_size=args.chunk_size,
             trials_per_s=(n_faulty + n_free) / wall)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(metrics_table(m))
    case1_json = Path("out/case1/case1.json")
    c1 = None
    if case1_json.is_file():
        import json
        c1 = json.loads(case1_json.read_text())
    print()
    print(table2(m, c1))
    print(f"\n{n_faulty + n_free} trials in {wall:.1f} s wall ({m['trials_per_s']:.1f} trials/s)")
    write_csv(out / "trials.csv", faulty, free)
    if not args.no_figures:
        from ..figures import mc_figures
        m["figures"] = mc_figures(faulty, m, af.mixer, out)
    jpath = args.json or str(out / "case2.json")
    write_json(jpath, m)
    print(f"per-trial results: {out / 'trials.csv'}; summary: {jpath}")
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
