"""``pifdi-identify BAG --write PARAMS``: the vehicle's parameters, trim and threshold from a
fault-free stretch of one of its flights (a bag written by ``pifdi-import``).

Fits, with 95 % intervals printed (the models: :mod:`pifdi_sim.logs.identify`), the thrust
scale (``airframe.thrust_to_weight``, from the accelerometer's z against the commands), the
translational drag (``airframe.c_drag_n_s_m``, with a constant wind), the roll and pitch
inertia for the given mass, the yaw lever for the given J_z, the wind-moment coefficients
on the axes whose airspeed varies (the others keep their value, and it says so); then runs
the estimators on the bag with them and takes the **trim** (``trim.moment_n_m``, the mean
residual of the segment) and, unless ``--no-threshold``, the threshold
(``detector.threshold_n_m`` = ``--margin`` x the largest trimmed residual of the segment:
the paper's rule; ``pifdi-calibrate --bag`` sets it from whole flights instead).

The segment: the samples in flight (every motor above 5 %, from 2 s after take-off to 1 s
before landing), within ``--segment T0:T1`` (log time [s]; either end may be empty). Without
``--segment`` it ends 1 s before the first fault injection the bag records (ArduPilot SITL
passthrough, a PX4 fault-injection topic), if any. Mass and J_z are not identifiable here:
they come from the bag's params (pifdi-import's, with its ``--vehicle`` file) and
``--params``.

    pifdi-identify out/hexa1 --write out/hexa1_identified.yaml
    pifdi-replay out/hexa1 --in-process --params out/hexa1_identified.yaml
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger("pifdi.identify")

#: the segment ends this long before the first recorded fault injection [s]
BEFORE_INJECTION_S = 1.0


class IdentifyError(Exception):
    """A one-line error for the command line."""


def parse_segment(text: str | None) -> tuple[float, float]:
    """'T0:T1' (either may be empty) -> (t0, t1) [s]."""
    if not text:
        return -np.inf, np.inf
    if ":" not in text:
        raise IdentifyError(f"--segment must be T0:T1 (log time in s, either may be empty), got {text!r}")
    a, b = text.split(":", 1)
    try:
        t0, t1 = (float(a) if a.strip() else -np.inf), (float(b) if b.strip() else np.inf)
    except ValueError:
        raise IdentifyError(f"--segment must be T0:T1 with numbers, got {text!r}") from None
    if t1 <= t0:
        raise IdentifyError(f"--segment end {t1:g} s is not after its start {t0:g} s")
    return t0, t1


def first_injection_s(bag) -> float | None:
    """Log time [s] of the first fault injection the bag records, or None."""
    from ..graph.bags import bag_run_info
    from .events import injection_times_s
    return min(injection_times_s(bag, bag_run_info(bag)), default=None)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pifdi-identify", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", help="a bag written by pifdi-import")
    ap.add_argument("--write", metavar="PARAMS", help="write the vehicle's params file (the bag's params, "
                    "--params, and what was identified)")
    ap.add_argument("--params", action="append", default=[], metavar="FILE",
                    help="params file over the bag's own (e.g. the real mass and inertia; repeatable)")
    ap.add_argument("--segment", metavar="T0:T1", help="fault-free log time span [s] to use (default: the whole "
                    "flight up to 1 s before the first recorded fault injection)")
    ap.add_argument("--margin", type=float, default=1.25, help="threshold = margin x the largest trimmed residual "
                    "of the segment (default 1.25, the paper's rule)")
    ap.add_argument("--no-threshold", action="store_true", help="keep the threshold (set it with pifdi-calibrate "
                    "--bag)")
    ap.add_argument("--no-trim", action="store_true", help="do not learn the trim")
    ap.add_argument("--observer", choices=("auto", "keep"), default="auto", help="auto (default): the shortest "
                    "observer time constant (dob.tau_s: the rate-matched one, then 0.25-4 s) whose threshold is below "
                    "the residual of --detectable-loss; keep: the params' dob.tau_s")
    ap.add_argument("--detectable-loss", type=float, default=0.25, metavar="FRACTION",
                    help="--observer auto: the loss, as a fraction of one motor's hover thrust, that must stay "
                    "detectable (default 0.25)")
    ap.add_argument("--json", metavar="PATH", help="also write the estimates as JSON")
    return ap


def base_params(bag, files) -> dict[str, Any]:
    """The project's defaults, the bag's params, the --params files (validated, flat)."""
    from ..graph.replay import replay_params
    from ..parameters import validate_file
    for f in files:
        validate_file(f)
    return replay_params(bag, files, {})


def segment_mask(d, bag, segment_text) -> tuple[np.ndarray, str]:
    """(mask over the flight data, a line saying how the segment was chosen)."""
    t0, t1 = parse_segment(segment_text)
    how = f"--segment {segment_text}"
    if segment_text is None:
        inj = first_injection_s(bag)
        if inj is not None:
            t1 = inj - BEFORE_INJECTION_S
            how = f"up to {t1:.3f} s: {BEFORE_INJECTION_S:g} s before the first fault injection the bag records " \
                  f"({inj:.3f} s)"
        else:
            how = "the whole flight (the bag records no fault injection)"
    return d.flight_mask() & (d.t_s >= t0) & (d.t_s <= t1), how


def run(a) -> int:
    from .flight_data import load_flight
    from .identify import identify
    if not Path(a.bag).is_dir():
        raise IdentifyError(f"bag not found: {a.bag}")
    params = base_params(a.bag, a.params)
    d = load_flight(a.bag)
    mask, how = segment_mask(d, a.bag, a.segment)
    ident = identify(d, params, mask)
    print(f"pifdi-identify: {Path(a.bag).name}, {ident.n_samples} samples in flight at {d.rate_hz:.1f} Hz, "
          f"{ident.segment_s[0]:.3f}-{ident.segment_s[1]:.3f} s ({how})")
    for e in ident.estimates:
        print("  " + e.text())
    for n in ident.notes:
        print("  " + n)
    _wind_moment(a, {**params, **ident.params}, ident, d, mask)
    if not (a.no_trim and a.no_threshold):
        _trim_and_threshold(a, {**params, **ident.params}, ident, d, mask)
    if a.write:
        write_identified(Path(a.write), a.bag, params, ident)
        print(f"  params -> {a.write}\n  replay: pifdi-replay {a.bag} --in-process --params {a.write}")
    if a.json:
        _write_json(Path(a.json), ident)
    return 0


def _wind_moment(a, fitted, ident, d, segment) -> None:
    """Eq. 2's coefficients and law from the estimators' residual (identify.fit_wind_moment), on
    the segment's samples the airborne gate lets through."""
    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.config import FdiConfig
    from .flight_data import stamps_in
    from .identify import fit_wind_moment, run_estimators, settled_times, wind_moment_estimates
    t, r, w = run_estimators(a.bag, {**fitted, "airframe.c_moment_n_s": [0.0, 0.0, 0.0],
                                     "trim.moment_n_m": [0.0, 0.0, 0.0]}, with_wind=True)
    settle = FdiConfig.from_params(fitted).airborne.settle_s
    inside = stamps_in(t, settled_times(d, segment, settle))
    fit = fit_wind_moment(d, t, r, w, inside)
    n0 = len(ident.estimates)
    c = wind_moment_estimates(ident, fit, build_airframe(fitted).c_moment_n_s)
    for e in ident.estimates[n0:]:
        print("  " + e.text())
    used = any(e.used for e in ident.estimates[n0:])
    print("  wind-moment law: " + ", ".join(f"{law} leaves {v:.4f} N m" for law, v in fit["rms"].items())
          + f" (roll and pitch rms of the residual): {fit['law'] + ' is kept' if used else 'no coefficient written'}")
    ident.params["airframe.c_moment_n_s"] = [round(float(x), 5) for x in c]
    if used:
        ident.params["airframe.wind_moment_law"] = fit["law"]


def _trim_and_threshold(a, fitted, ident, d, segment) -> None:
    """The observer (``--observer auto``: the shortest that sees ``--detectable-loss``), the trim
    and the threshold, printed and put into ``ident.params``."""
    from .identify import choose_observer, observer_trial, reference_residual_n_m
    from .rates import DEBOUNCE_MAX_S, observer_settings
    target = reference_residual_n_m(fitted, a.detectable_loss)
    if a.observer == "auto":
        best, trials = choose_observer(a.bag, fitted, d, segment, a.margin, target, not a.no_trim)
        for tr in trials:
            print(f"  observer dob.tau_s {tr.tau_s:<6g} s: largest trimmed residual {tr.max_n_m:.4f} N m, "
                  f"threshold {tr.threshold_n_m:.4f} N m {'<=' if tr.threshold_n_m <= target else '>'} {target:.4f}")
        ok = best.threshold_n_m <= target
        why = ("the shortest observer whose threshold is" if ok else "NONE of the observers tried has a threshold")
        tail = "" if ok else ": the longest is kept; smaller losses than that are not seen"
        print(f"  dob.tau_s {best.tau_s:g} s  written ({why} below the residual of a {a.detectable_loss:.0%} loss of "
              f"one motor's hover thrust, {target:.4f} N m{tail})")
        ident.params.update(observer_settings(best.tau_s, fitted["fdi.rate_hz"]))
        n_db, rate, long = ident.params["detector.debounce_samples"], fitted["fdi.rate_hz"], best.tau_s > DEBOUNCE_MAX_S
        why = (f"one observer time constant, an observer longer than {DEBOUNCE_MAX_S:g} s" if long
               else f"the rate rule, at most {DEBOUNCE_MAX_S:g} s")
        print(f"  detector.debounce_samples {n_db:<7d} written ({n_db / rate:.3g} s at {rate:g} Hz: {why})")
        if long:
            print(f"  detector.sequential cusum     written (drift {ident.params['detector.cusum_drift']:g}, "
                  f"limit {ident.params['detector.cusum_limit_s']:g} s: a large fault is declared before the debounce)")
    else:
        best = observer_trial(a.bag, fitted, d, segment, float(fitted.get("dob.tau_s", 0.02)), a.margin,
                             not a.no_trim)
    if not a.no_trim:
        ident.params["trim.moment_n_m"] = [round(float(x), 5) for x in best.trim_n_m]
        print(f"  trim.moment_n_m                    [{', '.join(f'{x:.4f}' for x in best.trim_n_m)}] +- "
              f"[{', '.join(f'{x:.2g}' for x in best.trim_ci_n_m)}] N m  written (mean residual of the segment)")
    if not a.no_threshold:
        ident.params["detector.threshold_n_m"] = round(best.threshold_n_m, 5)
        print(f"  detector.threshold_n_m             {best.threshold_n_m:.4f} N m  written ({a.margin:g} x the largest "
              f"trimmed residual of the segment, {best.max_n_m:.4f} N m; median {best.median_n_m:.4f})")


def write_identified(path: Path, bag, params, ident) -> None:
    """The vehicle params file: the bag's vehicle params, then the identified ones (validated)."""
    import yaml
    from ..graph.bags import bag_run_info
    from ..parameters import validate_file
    own = dict(bag_run_info(bag).get("params") or {})
    own.update(ident.params)
    from pifdi_estimators.params import nest
    root = nest(own)
    head = [f"# Vehicle params of {Path(bag).name}, identified by pifdi-identify on "
            f"{ident.segment_s[0]:.3f}-{ident.segment_s[1]:.3f} s ({ident.n_samples} samples).",
            *[f"#   {e.text()}" for e in ident.estimates]]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(head) + "\n" + yaml.safe_dump({"/**": {"ros__parameters": root}}, sort_keys=False))
    validate_file(str(path))


def _write_json(path: Path, ident) -> None:
    import json
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"segment_s": ident.segment_s, "samples": ident.n_samples,
                                "estimates": [vars(e) for e in ident.estimates], "params": ident.params,
                                "notes": ident.notes}, indent=1, default=float))


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="[%(levelname)s] [identify]: %(message)s")
    from pifdi_estimators.params import ParameterError
    try:
        return run(a)
    except (IdentifyError, ParameterError, ValueError, FileNotFoundError) as exc:
        print(f"pifdi-identify: error: {exc}", file=sys.stderr)
        return 2


def cli() -> None:
    code = main()
    from ..graph.recording import exit_now
    exit_now(code)
