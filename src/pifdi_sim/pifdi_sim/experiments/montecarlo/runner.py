"""Monte Carlo runner (Case 2): N trials stepping together on the batch axis, over cores.

Every trial draws its wind, gust and fault from its own random stream
(``SeedSequence([master_seed, kind, index])``) and its sensor/turbulence noise from
streams keyed by its own seed, and trials are grouped into chunks whose size depends on
the number of trials alone, whatever the number of worker processes
(:func:`balanced_chunk_size`). So the same master seed gives the same numbers
per trial on one core or on many, and a trial run alone through the single-vehicle path
gives the same result as inside a batch (to floating-point rounding of batched products).

Per trial only a summary is kept (no time series): detection time, isolated motor,
severity, the settled mean residual (Fig. 6), the largest pre-fault residual, and the same
for the standard-DOB baseline.
"""
from __future__ import annotations

import multiprocessing as mp
import math
import os
from typing import Any, Mapping, Sequence

import numpy as np
from pifdi_estimators.fault_kind import FaultKind

from pifdi_estimators.isolation import isolate, isolation_scores, severity
from pifdi_estimators.pipeline import FdiConfig, FdiPipeline

from ...plant.faults import MODES as FAULT_MODES
from ...plant.simulation import Simulation
from ..scenario import TrialSpec
from .draw import McScenario, make_trials


AIRSPEED_BIN_EDGES_M_S = np.arange(0.0, 32.5, 2.5)     # for calibrating an airspeed-scheduled threshold
#: The largest chunk of trials one worker steps together on the batch axis. Per vehicle a step
#: costs less the more vehicles share its numpy calls, up to about 300-450 on the 2-core machine
#: (one process, realistic_steady, 2 s: 86, 136, 147 and 146 vehicle-seconds per second with 150,
#: 300, 450 and 650); :func:`run_batches` cuts the trials into equal chunks of at most this.
CHUNK_SIZE = 400
SUMMARY_FIELDS = ("det_t", "det_motor", "det_kind", "sev_frac", "sev_n", "settled", "res_roll", "res_pitch", "res_yaw",
                  "max_prefault_res", "base_det_t", "base_det_motor", "base_sev_frac", "base_res_roll",
                  "base_res_pitch", "base_res_yaw", "base_max_prefault_res")


class _Tally:
    """The loop accumulators of :func:`run_summary` besides its summary dict ``out``."""

    __slots__ = ("captured", "bin_max", "bin_max_blocked", "rows", "base_sum", "base_n", "base_f_sum",
                 "no_capture")

    def __init__(self, B: int, n_motors: int):
        """Zeroed accumulators for a batch of ``B`` vehicles with ``n_motors`` motors."""
        self.captured = np.zeros(B, dtype=bool)
        nb = AIRSPEED_BIN_EDGES_M_S.size
        self.bin_max = np.zeros((B, nb))          # max detector statistic per estimated-airspeed bin, pre-fault
        self.bin_max_blocked = np.zeros((B, nb))  # the same over the samples the saturation inhibit blocks
        self.rows = np.arange(B)
        self.base_sum = np.zeros((B, 3))
        self.base_n = np.zeros(B)
        self.base_f_sum = np.zeros((B, n_motors))    # modelled thrusts over the same window [N]
        self.no_capture = np.zeros(B, dtype=bool)


def _new_summary(B: int) -> dict[str, np.ndarray]:
    """The per-trial summary arrays of a batch of ``B``, at their values before any sample."""
    out = {k: np.full(B, np.nan) for k in SUMMARY_FIELDS}
    out["det_motor"][:] = 0
    out["det_kind"][:] = FaultKind.NONE
    out["base_det_motor"][:] = 0
    out["settled"][:] = 0
    out["max_prefault_res"][:] = 0
    out["base_max_prefault_res"][:] = 0
    out["max_prefault_res_calib"] = np.zeros(B)   # max_prefault_res over the samples a calibration counts
    out["max_prefault_cusum"] = np.zeros(B)     # largest CUSUM statistic g before the fault [s] (0 without CUSUM)
    out["max_alt_dev_after_fault_m"] = np.zeros(B)   # largest |altitude - reference| after the fault [m]
    out["reconfigured_t"] = np.full(B, np.nan)  # when the allocation dropped the reported motor [s]
    return out


def _track_altitude_after_fault(out, sim, t, t_fault) -> None:
    """Update the largest altitude deviation of the trials past their fault."""
    dev = np.abs(sim.plant.state.x[:, 2] - sim.p_ref_n_m[:, 2])
    out["max_alt_dev_after_fault_m"] = np.where(t >= t_fault, np.maximum(out["max_alt_dev_after_fault_m"], dev),
                                                out["max_alt_dev_after_fault_m"])


def _track_prefault_pifdi(out, tally: _Tally, fdi, iso, t, pre) -> None:
    """Update PI-FDI's pre-fault maxima: residual, calibration residual, airspeed bins, CUSUM."""
    out["max_prefault_res"] = np.where(pre, np.maximum(out["max_prefault_res"], iso.residual_norm_n_m),
                                       out["max_prefault_res"])
    # calibration: not the samples the saturation inhibit blocks (IsolatorStage.counts_for_calibration)
    cnt = pre & fdi.isolator.counts_for_calibration(t)
    out["max_prefault_res_calib"] = np.where(cnt, np.maximum(out["max_prefault_res_calib"],
                                                             iso.residual_norm_n_m),
                                             out["max_prefault_res_calib"])
    nb = AIRSPEED_BIN_EDGES_M_S.size
    rows = tally.rows
    b = np.searchsorted(AIRSPEED_BIN_EDGES_M_S, fdi.wind.airspeed_m_s, side="right") - 1
    b = np.minimum(np.maximum(b, 0), nb - 1)
    cur = tally.bin_max[rows, b]
    tally.bin_max[rows, b] = np.where(cnt, np.maximum(cur, iso.statistic_n_m), cur)
    blk = pre & ~cnt
    if blk.any():
        cur = tally.bin_max_blocked[rows, b]
        tally.bin_max_blocked[rows, b] = np.where(blk, np.maximum(cur, iso.statistic_n_m), cur)
    g = getattr(fdi.isolator.detector, "g", None)
    if g is not None:
        out["max_prefault_cusum"] = np.where(pre, np.maximum(out["max_prefault_cusum"], g),
                                             out["max_prefault_cusum"])


def _track_prefault_baseline(out, fdi, pre) -> None:
    """Update the standard-DOB baseline's largest pre-fault residual."""
    bn = fdi.baseline.residual_norm_n_m           # np.linalg.norm(base_r, axis=1)
    out["base_max_prefault_res"] = np.where(pre, np.maximum(out["base_max_prefault_res"], bn),
                                            out["base_max_prefault_res"])


def _capture_diagnosis(out, tally: _Tally, fdi, iso, t, det_t, settle, cap) -> None:
    """Record the reported diagnosis of the trials in ``cap`` (B,) bool."""
    r = np.where(iso.detected[:, None], fdi.isolator.r_sev, iso.d_fault_n_m)
    out["sev_frac"] = np.where(cap, iso.severity_fraction, out["sev_frac"])
    out["sev_n"] = np.where(cap, iso.severity_n, out["sev_n"])
    out["det_motor"] = np.where(cap, iso.motor_idx + 1, out["det_motor"])
    out["det_kind"] = np.where(cap, iso.fault_kind, out["det_kind"])
    out["settled"] = np.where(cap, (t >= det_t + settle - 1e-9).astype(float), out["settled"])
    for j, name in enumerate(("res_roll", "res_pitch", "res_yaw")):
        out[name] = np.where(cap, r[:, j], out[name])
    tally.captured |= cap


def _accumulate_baseline(tally: _Tally, fdi, bdet, base_r, t, delay_s, settle) -> None:
    """Add this sample to the baseline's mean residual and thrust over its diagnosis window."""
    bt = bdet.detection_time_s
    in_win = bdet.detected & (t >= bt + delay_s - 1e-9) & (t < bt + settle - 1e-9)
    if in_win.any():    # (adding 0.0 elsewhere leaves base_sum's values as they are)
        tally.base_sum += np.where(in_win[:, None], base_r, 0.0)
        tally.base_f_sum += np.where(in_win[:, None], fdi.isolator.lag.value, 0.0)
        tally.base_n += in_win


def _finish_baseline(out, tally: _Tally, af) -> None:
    """The standard-DOB baseline's diagnosis from its mean residual over the window."""
    base_sum, base_n, base_f_sum = tally.base_sum, tally.base_n, tally.base_f_sum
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


def _add_truth(out, sim, trials, af) -> None:
    """Add the truth of each trial (fault, wind, gust, seed) to the summary."""
    B = sim.B
    out["fault_t"] = sim.faults.t_start_s.copy()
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


def run_summary(params: Mapping[str, Any], trials: Sequence[TrialSpec], duration_s: float,
                threshold_n_m: float, progress=None) -> dict[str, np.ndarray]:
    """Run a batch of trials through plant + PI-FDI; return per-trial summary arrays."""
    sim = Simulation(params, trials)
    cfg = FdiConfig.from_params(params)
    B = sim.B
    fdi = FdiPipeline(sim.af_nominal, cfg, B, threshold_n_m)
    af = sim.af_nominal
    t_fault = sim.faults.t_start_s
    settle = cfg.isolation.severity_delay_s + cfg.isolation.severity_window_s
    n_steps = int(round(duration_s / sim.dt_imu_s)) + 1
    out = _new_summary(B)
    tally = _Tally(B, af.n_motors)
    # the first and last fault start of the batch (inf / -inf when none): before the first,
    # no trial is past its fault; from the last on, every trial is
    t_fault_min = float(np.min(t_fault))
    t_fault_max = float(np.max(t_fault))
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
            _track_altitude_after_fault(out, sim, t, t_fault)
        pre = t < t_fault
        any_pre = t < t_fault_max
        if iso.armed and any_pre:
            _track_prefault_pifdi(out, tally, fdi, iso, t, pre)
        base_r = o["baseline_residual_n_m"]
        if fdi.baseline.reference is not None and any_pre:
            _track_prefault_baseline(out, fdi, pre)
        # PI-FDI: capture the reported diagnosis `settle` seconds after the detection
        det_t = iso.detection_time_s
        cap = iso.detected & ~tally.captured & (t >= det_t + settle - 1e-9) if iso.detected.any() else tally.no_capture
        if cap.any() or k == n_steps - 1:
            if k == n_steps - 1:
                cap = iso.detected & ~tally.captured
            _capture_diagnosis(out, tally, fdi, iso, t, det_t, settle, cap)
        # baseline: same detector on the raw DOB change; diagnosis from its mean residual
        bdet = fdi.baseline.detector
        if bdet.detected.any():
            _accumulate_baseline(tally, fdi, bdet, base_r, t, cfg.isolation.severity_delay_s, settle)
        if progress is not None and k % 250 == 0:
            progress(k, n_steps)
    out["det_t"] = fdi.isolator.detector.detection_time_s.copy()
    out["base_det_t"] = fdi.baseline.detector.detection_time_s.copy()
    _finish_baseline(out, tally, af)
    _add_truth(out, sim, trials, af)
    out["stat_bin_max"] = tally.bin_max
    out["stat_bin_max_blocked"] = tally.bin_max_blocked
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
               *, workers: int | None = None, chunk_size: int = CHUNK_SIZE, progress=None) -> dict[str, np.ndarray]:
    """Run trials in equal chunks of at most ``chunk_size`` on ``workers`` processes
    (:func:`run_batches`); concatenate in trial order. A trial's results do not depend on the
    number of workers (test_montecarlo)."""
    return run_batches([(params, trials, duration_s, threshold_n_m)], workers=workers, chunk_size=chunk_size,
                       progress=progress)[0]


def run_batches(batches: Sequence[tuple[Mapping[str, Any], Sequence[TrialSpec], float, float]], *,
                workers: int | None = None, chunk_size: int = CHUNK_SIZE, progress=None,
                meanwhile=None) -> list[dict[str, np.ndarray]]:
    """Several batches ``(params, trials, duration_s, threshold_n_m)`` with their chunks on one
    pool of ``workers`` processes: small batches run side by side instead of one after the
    other, and batches with the same parameters, duration and threshold share their chunks
    (a chunk of a few trials costs about as much as one of a single trial: the time steps,
    not the trials, take the time). The trials are cut into equal chunks of at most
    ``chunk_size``, an even number of them (:func:`balanced_chunk_size`: 600 trials in 2 of
    300, 1300 in 4 of 325), which depends on the trials alone: a trial's results do not
    depend on the number of workers. (The chunk size itself changes some batched products in
    their last bits; in the closed loop of a vehicle at its limits these grow: 1300 trials of
    case2_realistic in chunks of 150 and of 325 gave the same detections, motors and
    severities, and differed by up to 1e-5 in the baseline's fault-free figures of 4 trials.)
    Each batch's results in trial order, as :func:`run_trials` gives them for it alone.
    ``meanwhile``: a function called in this process while the workers run (before the chunks
    with one worker)."""
    workers = max(1, workers or os.cpu_count() or 1)
    size = balanced_chunk_size(sum(len(b[1]) for b in batches), chunk_size)
    groups: list[list[int]] = []          # the batches that share their chunks
    for i, b in enumerate(batches):
        for g in groups:
            if _same_run(batches[g[0]], b):
                g.append(i)
                break
        else:
            groups.append([i])
    jobs, owner = [], []                  # owner: the group of each job
    for gi, g in enumerate(groups):
        params, _, duration_s, threshold_n_m = batches[g[0]]
        p = dict(params)
        p["wind_ekf.backend"] = "vectorized"   # the batched twin of filterpy's EKF (tested equal to 1e-9)
        trials = [t for i in g for t in batches[i][1]]
        for j in range(0, len(trials), size):
            jobs.append((p, trials[j:j + size], duration_s, threshold_n_m))
            owner.append(gi)
    results = _run_jobs(jobs, min(workers, len(jobs)), progress, meanwhile)
    out: list = [None] * len(batches)
    for gi, g in enumerate(groups):
        mine = [r for r, o in zip(results, owner) if o == gi]
        res = {k: np.concatenate([r[k] for r in mine]) for k in mine[0]}
        start = 0
        for i in g:
            n = len(batches[i][1])
            out[i] = {k: v[start:start + n] for k, v in res.items()}
            start += n
    return out


def balanced_chunk_size(n_trials: int, chunk_size: int = CHUNK_SIZE) -> int:
    """The chunk size of :func:`run_batches` for ``n_trials``: the fewest chunks of at most
    ``chunk_size``, made an even number (at least two: both cores of a 2-core machine busy to
    the end) and cut equally. It depends on the trials alone, not on the number of workers,
    so a run gives the same numbers on any machine."""
    if n_trials <= 1:
        return 1
    k = math.ceil(n_trials / max(1, chunk_size))
    k = min(n_trials, k + k % 2)
    return math.ceil(n_trials / k)


def _same_run(a, b) -> bool:
    """Whether two batches have the same parameters, duration and threshold."""
    try:
        return bool(a[2] == b[2] and a[3] == b[3] and a[0] == b[0])
    except (TypeError, ValueError):       # parameter values that do not compare (arrays)
        return False


def _run_jobs(jobs: list, workers: int, progress=None, meanwhile=None) -> list:
    """run_summary of each job (params, trials, duration_s, threshold_n_m), in order; on
    ``workers`` pool processes when more than one, while ``meanwhile()`` runs here."""
    results = []
    if workers == 1:
        if meanwhile is not None:
            meanwhile()
        with _SingleThreadedBlas():
            for i, j in enumerate(jobs):
                results.append(run_summary(*j))
                if progress:
                    progress(i + 1, len(jobs))
    else:
        # forkserver, not fork: a process that has started threads (DDS, BLAS, a caller's own)
        # can deadlock a forked child on a lock held by a thread that did not survive the fork
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload([__name__])
        with ctx.Pool(workers, initializer=_worker_init) as pool:
            # every chunk is collected before the pool is left (_worker); the first error is then raised
            chunks = pool.imap(_worker, jobs)          # handed out to the workers from here on
            if meanwhile is not None:
                with _SingleThreadedBlas():            # (the cores are the workers')
                    meanwhile()
            for i, r in enumerate(chunks):
                results.append(r)
                if progress and not isinstance(r, BaseException):
                    progress(i + 1, len(jobs))
        for r in results:
            if isinstance(r, BaseException):
                raise r
    return results


def case2_trials(params, sc: McScenario, *, n_faulty, n_free, seed) -> list[TrialSpec]:
    """The ``n_faulty`` faulty then ``n_free`` fault-free trials of ``sc`` drawn from ``seed``."""
    from pifdi_estimators.airframe import build_airframe
    af = build_airframe(params)
    n_motors = af.n_motors
    faulty_trials = make_trials(sc, seed, n_faulty, True, n_motors, hover_thrust_n=af.hover_thrust_n)
    free_trials = make_trials(sc, seed, n_free, False, n_motors)
    return faulty_trials + free_trials


def split_case2(res: dict[str, np.ndarray], n_faulty: int) -> tuple[dict, dict]:
    """The results of :func:`case2_trials`' trials as (faulty, fault-free)."""
    faulty = {k: v[:n_faulty] for k, v in res.items()}
    free = {k: v[n_faulty:] for k, v in res.items()}
    return faulty, free


def run_case2(params, sc: McScenario, *, n_faulty, n_free, seed, threshold, workers=None, chunk_size=CHUNK_SIZE,
              progress=None):
    allt = case2_trials(params, sc, n_faulty=n_faulty, n_free=n_free, seed=seed)
    res = run_trials(params, allt, sc.duration_s, threshold, workers=workers, chunk_size=chunk_size, progress=progress)
    return split_case2(res, n_faulty)
