"""Airframe model: motor geometry, mixer (eq. 5) and allocation matrix, one builder for all.

Frames: body FRD (x forward, y right, z down), world NED. Motor i sits at
``r_i = L [cos az_i, sin az_i, 0]`` and produces thrust ``f_i`` [N] along ``-z_b``.
Its moment on the body is ``r_i x (-f_i e_z) + sigma_i kappa f_i e_z``, i.e. the
column of the mixer of eq. (5)::

    m_i = [ -L sin(az_i),  L cos(az_i),  sigma_i * k_drag / k_thrust ]^T   [m]

so that ``tau = M f`` (N m) with ``M`` of shape (3, N). ``sigma_i = +1`` for a CCW rotor
(its reaction torque yaws the body clockwise seen from above, +yaw in FRD), -1 for CW.
The allocation matrix ``A`` (4, N) stacks total thrust on top: ``[T; tau] = A f``.

:func:`build_airframe` is the single place where the simulator (truth) and the
estimators (nominal) obtain these matrices.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from .params import ParameterError, config_dir
from .schema import ESTIMATOR_SCHEMA, make_section

SPIN_SIGMA = {"CCW": 1.0, "CW": -1.0}


@dataclass(frozen=True)
class Geometry:
    """Motor layout. ``azimuth_rad`` (N,) from the nose, positive right; ``sigma`` (N,) +-1."""

    name: str
    azimuth_rad: np.ndarray
    sigma: np.ndarray
    description: str = ""

    @property
    def n_motors(self) -> int:
        return int(self.azimuth_rad.size)


def load_geometries(path: str | Path | None = None) -> dict[str, Geometry]:
    """Read every preset of ``config/geometries.yaml``."""
    path = Path(path) if path else config_dir() / "geometries.yaml"
    data = yaml.safe_load(path.read_text())
    out = {}
    for name, entry in data.items():
        az = np.deg2rad(np.asarray(entry["azimuth_deg"], dtype=float))
        spins = entry["spin"]
        if len(spins) != az.size:
            raise ParameterError(f"geometry.{name}", "azimuth_deg and spin differ in length")
        try:
            sigma = np.array([SPIN_SIGMA[str(s).upper()] for s in spins])
        except KeyError as exc:
            raise ParameterError(f"geometry.{name}.spin", f"unknown spin {exc}; use CW or CCW") from None
        out[name] = Geometry(name, az, sigma, entry.get("description", ""))
    return out


def get_geometry(name: str, path: str | Path | None = None) -> Geometry:
    """One preset by name; unknown names raise :class:`ParameterError` listing the known ones."""
    presets = load_geometries(path)
    if name not in presets:
        raise ParameterError("airframe.geometry", f"unknown geometry preset {name!r}; known: {sorted(presets)}")
    return presets[name]


def build_mixer(geometry: Geometry, arm_length_m: float, yaw_lever_m: float) -> np.ndarray:
    """Mixer ``M`` (3, N) of eq. (5): body moments [N m] per newton of motor thrust."""
    az = geometry.azimuth_rad
    return np.vstack([-arm_length_m * np.sin(az),
                      arm_length_m * np.cos(az),
                      geometry.sigma * yaw_lever_m])


def build_allocation(mixer: np.ndarray) -> np.ndarray:
    """Allocation matrix ``A`` (4, N): ``[T; tau_x; tau_y; tau_z] = A f`` (T positive up, N)."""
    return np.vstack([np.ones(mixer.shape[1]), mixer])


@dataclass(frozen=True)
class Airframe:
    """Everything the dynamics and the estimators need to know about the vehicle.

    Attributes (SI units): ``mass_kg``; ``inertia_kg_m2`` (3, 3) body FRD;
    ``arm_length_m``; ``yaw_lever_m`` = k_drag/k_thrust; ``c_drag_n_s_m`` (eq. 1);
    ``c_moment_n_s`` (3,) (eq. 2); ``wind_moment_law``; ``rotor_tau_s``;
    ``f_min_n``/``f_max_n`` per-motor thrust limits; ``mixer`` M (3, N);
    ``allocation`` A (4, N) and its pseudo-inverse ``allocation_pinv`` (N, 4).
    """

    geometry: Geometry
    mass_kg: float
    inertia_kg_m2: np.ndarray
    arm_length_m: float
    k_thrust_n_s2: float
    k_drag_n_m_s2: float
    c_drag_n_s_m: float
    c_moment_n_s: np.ndarray
    wind_moment_law: str
    rotor_tau_s: float
    thrust_to_weight: float
    f_min_n: float
    gravity_m_s2: float
    mixer: np.ndarray = field(repr=False)
    allocation: np.ndarray = field(repr=False)
    allocation_pinv: np.ndarray = field(repr=False)

    @property
    def n_motors(self) -> int:
        return self.geometry.n_motors

    @property
    def yaw_lever_m(self) -> float:
        return self.k_drag_n_m_s2 / self.k_thrust_n_s2

    @property
    def f_max_n(self) -> float:
        return self.thrust_to_weight * self.mass_kg * self.gravity_m_s2 / self.n_motors

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2 / self.n_motors

    def with_changes(self, **kw) -> "Airframe":
        """A copy with some physical values changed; the matrices are rebuilt."""
        base = {k: getattr(self, k) for k in (
            "geometry", "mass_kg", "inertia_kg_m2", "arm_length_m", "k_thrust_n_s2", "k_drag_n_m_s2",
            "c_drag_n_s_m", "c_moment_n_s", "wind_moment_law", "rotor_tau_s", "thrust_to_weight",
            "f_min_n", "gravity_m_s2")}
        base.update(kw)
        return _assemble(**base)


def _assemble(**kw) -> Airframe:
    geom = kw["geometry"]
    mixer = build_mixer(geom, kw["arm_length_m"], kw["k_drag_n_m_s2"] / kw["k_thrust_n_s2"])
    alloc = build_allocation(mixer)
    return Airframe(mixer=mixer, allocation=alloc, allocation_pinv=np.linalg.pinv(alloc), **kw)


def build_airframe(params: Mapping[str, Any]) -> Airframe:
    """Build the airframe, mixer and allocation from the ``airframe.*`` parameters (the
    schema gives the defaults and ranges; docs/parameters.md). The simulator builds its
    truth plant with the same function from the truth-scaled values
    (``pifdi_sim.plant.truth.truth_airframe``). Invalid values raise
    :class:`ParameterError` naming the parameter."""
    a = make_section(ESTIMATOR_SCHEMA, params, "airframe")
    geometry = get_geometry(a.geometry, a.geometry_file or None)
    af = _assemble(
        geometry=geometry,
        mass_kg=a.mass_kg,
        inertia_kg_m2=np.diag(np.asarray(a.inertia_kg_m2, dtype=float)),
        arm_length_m=a.arm_length_m,
        k_thrust_n_s2=a.k_thrust_n_s2,
        k_drag_n_m_s2=a.k_drag_n_m_s2,
        c_drag_n_s_m=a.c_drag_n_s_m,
        c_moment_n_s=np.asarray(a.c_moment_n_s, dtype=float),
        wind_moment_law=a.wind_moment_law,
        rotor_tau_s=a.rotor_time_constant_s,
        thrust_to_weight=a.thrust_to_weight,
        f_min_n=a.min_thrust_n,
        gravity_m_s2=a.gravity_m_s2,
    )
    if af.f_min_n >= af.f_max_n:
        raise ParameterError("airframe.min_thrust_n", "must be below the per-motor maximum thrust")
    return af
