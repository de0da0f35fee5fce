"""Scenario files (config/scenarios/*.yaml): wind, gusts, fault and phases of a run.

A scenario describes one trial; :func:`load_scenario` returns it and
:meth:`Scenario.trials` expands it over a list of seeds (the Monte Carlo engine builds
its own per-trial :class:`TrialSpec` lists). Angles in the file are degrees; directions
are the azimuth the wind blows *toward*, from north, positive east.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..config_paths import scenarios_dir


@dataclass
class GustSpec:
    t_start_s: float
    duration_s: float
    magnitude_m_s: float
    azimuth_rad: float
    elevation_rad: float = 0.0


@dataclass
class TrialSpec:
    seed: int
    mean_speed_m_s: float
    mean_dir_rad: float
    turbulence: bool
    w20_m_s: float
    altitude_m: float
    gusts: list[GustSpec] = field(default_factory=list)
    fault: dict = field(default_factory=lambda: {"mode": "none"})
    dryden_variant: str = "mil_f_8785c"
    # this trial's own values of truth.* / sensors.* parameters (pifdi_sim.plant.variation.PER_TRIAL)
    overrides: dict = field(default_factory=dict)


@dataclass
class Scenario:
    name: str
    duration_s: float
    seed: int
    trial: TrialSpec
    phases: dict[str, tuple[float, float]]
    description: str = ""
    path: str = ""

    def trials(self, seeds=None) -> list[TrialSpec]:
        seeds = [self.seed] if seeds is None else list(seeds)
        out = []
        for s in seeds:
            t = copy.deepcopy(self.trial)
            t.seed = int(s)
            out.append(t)
        return out

    def without_fault(self) -> "Scenario":
        sc = copy.deepcopy(self)
        sc.trial.fault = {"mode": "none"}
        sc.name = self.name + "_fault_free"
        return sc


W20_PRESETS = {"light": 15 * 0.514444, "moderate": 30 * 0.514444, "severe": 45 * 0.514444}


def _num(d: dict, key: str, default=None, *, where: str, min_value=None) -> float:
    v = d.get(key, default)
    if v is None:
        raise ValueError(f"{where}.{key}: missing")
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{where}.{key}: expected a number, got {v!r}") from None
    if not np.isfinite(v):
        raise ValueError(f"{where}.{key}: must be finite")
    if min_value is not None and v < min_value:
        raise ValueError(f"{where}.{key}: must be >= {min_value}, got {v}")
    return v


def resolve_scenario_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.is_file():
        return p
    d = scenarios_dir()
    cand = d / (name_or_path if name_or_path.endswith(".yaml") else name_or_path + ".yaml")
    if cand.is_file():
        return cand
    known = sorted(x.stem for x in d.glob("*.yaml"))
    raise FileNotFoundError(f"scenario {name_or_path!r} not found (known, in {d}: {known})")


def parse_scenario(data: dict[str, Any], where: str = "scenario") -> Scenario:
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping")
    wind = data.get("wind", {}) or {}
    turb = wind.get("turbulence", {}) or {}
    w20 = turb.get("w20_m_s", "light")
    if isinstance(w20, str):
        if w20 not in W20_PRESETS:
            raise ValueError(f"{where}.wind.turbulence.w20_m_s: unknown preset {w20!r}; known {list(W20_PRESETS)}")
        w20 = W20_PRESETS[w20]
    gusts = []
    for i, g in enumerate(wind.get("gusts", []) or []):
        w = f"{where}.wind.gusts[{i}]"
        gusts.append(GustSpec(_num(g, "t_start_s", where=w, min_value=0.0),
                              _num(g, "duration_s", where=w, min_value=1e-6),
                              _num(g, "magnitude_m_s", where=w, min_value=0.0),
                              np.deg2rad(_num(g, "direction_deg", 0.0, where=w)),
                              np.deg2rad(_num(g, "elevation_deg", 0.0, where=w))))
    trial = TrialSpec(
        seed=int(data.get("seed", 0)),
        mean_speed_m_s=_num(wind, "mean_speed_m_s", 0.0, where=f"{where}.wind", min_value=0.0),
        mean_dir_rad=np.deg2rad(_num(wind, "mean_direction_deg", 0.0, where=f"{where}.wind")),
        turbulence=bool(turb.get("enabled", True)),
        w20_m_s=float(w20),
        altitude_m=_num(data, "altitude_m", 10.0, where=where, min_value=0.5),
        gusts=gusts,
        fault=dict(data.get("fault") or {"mode": "none"}),
        dryden_variant=str(turb.get("variant", "mil_f_8785c")),
    )
    duration = _num(data, "duration_s", where=where, min_value=0.01)
    phases = {str(k): (float(v[0]), float(v[1])) for k, v in (data.get("phases") or {}).items()}
    return Scenario(str(data.get("name", "scenario")), duration, trial.seed, trial, phases,
                    str(data.get("description", "")))


def load_scenario(name_or_path: str) -> Scenario:
    path = resolve_scenario_path(name_or_path)
    sc = parse_scenario(yaml.safe_load(path.read_text()), where=path.name)
    sc.path = str(path)
    return sc
