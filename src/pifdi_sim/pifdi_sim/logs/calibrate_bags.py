"""``pifdi-calibrate --bag BAG...``: a vehicle's threshold from fault-free flights of it.

Each bag (written by pifdi-import) goes through the estimators in this process with its own
params, then ``--params`` / ``--set`` (the vehicle's identified file: its trim included); the
statistic is the trimmed residual norm ``||d_fault||`` of the samples in flight (every motor
above 5 %, from ``airborne.settle_s`` after take-off to 1 s before landing, and after the
detector's arm time), and the threshold is ``margin x`` its largest value over all bags (the paper's rule).
``--write-preset FILE`` writes it as a params file (``detector.threshold_n_m``); put it
after the vehicle's file: ``pifdi-replay BAG --params VEHICLE --params FILE``.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

log = logging.getLogger("pifdi.calibrate")


def flight_statistic(bag, params: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [s], ||d_fault|| [N m]) of one bag's samples in flight, after the arm time."""
    from pifdi_estimators.config import FdiConfig
    from .flight_data import load_flight, stamps_in
    from .identify import run_estimators
    t, r = run_estimators(bag, params)
    d = load_flight(bag)
    cfg = FdiConfig.from_params(params)
    in_flight = stamps_in(t, d.t_s[d.flight_mask(settle_s=cfg.airborne.settle_s)])
    armed = t >= t[0] + cfg.detector.arm_time_s
    keep = in_flight & armed
    return t[keep], np.linalg.norm(r[keep], axis=1)


def calibrate_bags(bags: Sequence[str], files: Sequence[str], sets: Mapping[str, Any], margin: float) -> dict:
    """{'threshold_n_m', 'per_bag': [{bag, samples, max_n_m, t_max_s, p99_n_m}]}."""
    from ..graph.replay import replay_params
    from .identify import threshold_from
    per, stats = [], []
    for bag in bags:
        if not Path(bag).is_dir():
            raise FileNotFoundError(f"bag not found: {bag}")
        t, s = flight_statistic(bag, replay_params(bag, files, sets))
        if not len(s):
            raise ValueError(f"{bag}: no sample in flight")
        k = int(np.argmax(s))
        per.append(dict(bag=str(bag), samples=int(len(s)), max_n_m=float(s[k]), t_max_s=float(t[k]),
                        p99_n_m=float(np.percentile(s, 99))))
        stats.append(s)
    return dict(threshold_n_m=threshold_from(np.concatenate(stats), margin), margin=margin, per_bag=per)


def report(res: dict) -> str:
    lines = [f"pifdi-calibrate --bag: {len(res['per_bag'])} fault-free flight(s)"]
    for b in res["per_bag"]:
        lines.append(f"  {Path(b['bag']).name:<28} {b['samples']:6d} samples in flight, max ||d_fault|| "
                     f"{b['max_n_m']:.4f} N m at {b['t_max_s']:.3f} s, 99th percentile {b['p99_n_m']:.4f}")
    lines.append(f"  threshold = {res['margin']:g} x {max(b['max_n_m'] for b in res['per_bag']):.4f} = "
                 f"{res['threshold_n_m']:.4f} N m")
    return "\n".join(lines)
