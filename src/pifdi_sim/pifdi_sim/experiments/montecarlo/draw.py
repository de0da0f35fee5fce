"""Trial drawing of the Monte Carlo: the scenario file and one random stream per trial.

Every trial draws its wind, gust and fault from its own random stream
(``SeedSequence([master_seed, kind, index])``) and its sensor/turbulence noise from
streams keyed by its own seed, so a trial's numbers do not depend on which others are
drawn with it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import yaml

from ..scenario import GustSpec, TrialSpec, resolve_scenario_path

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
