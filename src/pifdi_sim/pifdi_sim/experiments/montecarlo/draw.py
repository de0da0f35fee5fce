"""Trial drawing of the Monte Carlo: the scenario file and one random stream per trial.

Every trial draws its wind, gust and fault from its own random stream
(``SeedSequence([master_seed, kind, index])``) and its sensor/turbulence noise from
streams keyed by its own seed, so a trial's numbers do not depend on which others are
drawn with it.

A scenario's ``imperfections`` (docs/realistic.md), groups of per-trial values of the
truth plant's and the sensors' parameters, are drawn from further streams, one per
parameter (``SeedSequence([master_seed, kind, index, crc32(name)])``): the wind, gust and
fault draws of a trial stay those of the same trial without them, and a parameter's draw
is the same whichever other groups are drawn with it. Each value is the parameter's
schema default plus ``imperfection_scale`` times the drawn deviation from it (so 2x
doubles every range about the nominal value).
"""
from __future__ import annotations

import dataclasses
import zlib
from dataclasses import dataclass, field

import numpy as np
import yaml

from ...plant.variation import PER_MOTOR, PER_TRIAL
from ...schema import SIM_SCHEMA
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
    imperfections: dict = field(default_factory=dict)   # group -> {parameter: draw spec}
    imperfection_scale: float = 1.0                     # k: value = default + k (draw - default)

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
                 d.get("threshold_n_m"), str(path), _check_imperfections(d.get("imperfections") or {}, path.name))
        if sc.seed == sc.calibration_seed:
            raise ValueError(f"{path.name}: calibration_seed must differ from seed")
        return sc

    def with_imperfections(self, groups=None, scale: float = 1.0) -> "McScenario":
        """This scenario with only the imperfection ``groups`` (None: all, []: none), ranges x ``scale``."""
        keep = list(self.imperfections) if groups is None else list(groups)
        unknown = [g for g in keep if g not in self.imperfections]
        if unknown:
            raise ValueError(f"{self.name}: unknown imperfection group(s) {unknown}; known: {list(self.imperfections)}")
        if not (np.isfinite(scale) and scale >= 0):
            raise ValueError(f"imperfection scale must be finite and >= 0, got {scale}")
        return dataclasses.replace(self, imperfections={g: self.imperfections[g] for g in keep},
                                   imperfection_scale=float(scale))


def _n_elements(name: str, n_motors: int | None) -> int | None:
    """How many numbers a value of ``name`` has (None: per motor, known only with the airframe)."""
    p = SIM_SCHEMA[name]
    if name in PER_MOTOR:
        return n_motors
    return 1 if p.type == "double" else p.length


def _spec_bounds(name: str, spec, n: int | None, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) per element of a draw spec: a fixed value (a number or list) or {uniform: [lo, hi]}
    (each element) or {uniform: [[lo, hi], ...]} (one pair per element); lo == hi when fixed."""
    if isinstance(spec, dict):
        if set(spec) != {"uniform"}:
            raise ValueError(f"{where}: expected a value or {{uniform: [lo, hi]}}, got keys {sorted(spec)}")
        b = np.asarray(spec["uniform"], dtype=float)
        if b.shape == (2,):
            b = np.tile(b, (n or 1, 1))
        if b.ndim != 2 or b.shape[1] != 2 or (n is not None and b.shape[0] != n):
            raise ValueError(f"{where}: uniform needs [lo, hi] or {n} pairs [[lo, hi], ...]")
        if np.any(b[:, 1] < b[:, 0]):
            raise ValueError(f"{where}: uniform needs lo <= hi, got {spec['uniform']}")
        lo, hi = b[:, 0], b[:, 1]
    else:
        lo = hi = np.atleast_1d(np.asarray(spec, dtype=float))
        if n is not None and lo.size == 1:
            lo = hi = np.repeat(lo, n)
    if n is not None and lo.size != n:
        raise ValueError(f"{where}: expected {n} values, got {lo.size}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError(f"{where}: values must be finite")
    for x in (lo, hi):          # the ends must be values the parameter accepts
        SIM_SCHEMA[name].check(float(x[0]) if SIM_SCHEMA[name].type == "double" else [float(v) for v in x])
    return lo, hi


def _check_imperfections(imp: dict, where: str) -> dict:
    """Validate a scenario's ``imperfections`` (group -> {parameter: spec}); returns it."""
    if not isinstance(imp, dict):
        raise ValueError(f"{where}: imperfections must map group names to parameters")
    seen = {}
    for group, params in imp.items():
        if not isinstance(params, dict) or not params:
            raise ValueError(f"{where}: imperfections.{group} must map parameters to draw specs")
        for name, spec in params.items():
            if name not in PER_TRIAL:
                raise ValueError(f"{where}: imperfections.{group}.{name}: not a per-trial parameter; known: "
                                 f"{', '.join(PER_TRIAL)}")
            if name in seen:
                raise ValueError(f"{where}: {name} in both imperfections.{seen[name]} and .{group}")
            seen[name] = group
            if name not in PER_MOTOR:
                _spec_bounds(name, spec, _n_elements(name, None), f"{where}: imperfections.{group}.{name}")
    return imp


def draw_imperfections(sc: McScenario, master_seed: int, kind: int, idx: int, n_motors: int) -> dict:
    """One trial's values of the scenario's imperfections (module docstring), parameter -> value."""
    out = {}
    for group, params in sc.imperfections.items():
        for name, spec in params.items():
            n = _n_elements(name, n_motors)
            lo, hi = _spec_bounds(name, spec, n, f"{sc.name}: imperfections.{group}.{name}")
            rng = np.random.default_rng(np.random.SeedSequence([master_seed, kind, idx, zlib.crc32(name.encode())]))
            u = lo + (hi - lo) * rng.random(lo.size)
            default = np.resize(np.asarray(SIM_SCHEMA[name].default, dtype=float), lo.size)
            v = default + sc.imperfection_scale * (u - default)
            out[name] = float(v[0]) if SIM_SCHEMA[name].type == "double" else [float(x) for x in v]
    return out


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
        kind = KIND_FAULTY if faulty else KIND_FREE
        overrides = draw_imperfections(sc, master_seed, kind, idx, n_motors) if sc.imperfections else {}
        if faulty and mode == "thrust_bias":
            gain = rng.random() < float(r.get("fault_gain_share", 0.5))
            fault["bias_n"] = (1.0 if gain else -1.0) * frac * float(hover_thrust_n)
        # W20 0 = no turbulence, a gust of 0 m/s = none (a steady wind; the draws stay the same)
        out.append(TrialSpec(seed=seed, mean_speed_m_s=speed, mean_dir_rad=direc, turbulence=w20 > 0, w20_m_s=w20,
                             altitude_m=sc.altitude_m,
                             gusts=[GustSpec(max(0.0, peak - g_dur / 2), g_dur, g_mag, g_dir)] if g_mag > 0 else [],
                             fault=fault, overrides=overrides))
    return out
