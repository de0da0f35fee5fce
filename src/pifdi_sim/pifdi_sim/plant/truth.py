"""The truth plant's airframe: the nominal model with the ``truth.*`` deviations applied.

The estimators know only the nominal ``airframe.*`` model; the simulated vehicle differs
from it on purpose (the paper: 10 % inertia mismatch). Both are built by the one function
that builds the mixer, :func:`pifdi_estimators.airframe.build_airframe`.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from pifdi_estimators.airframe import Airframe, build_airframe
from pifdi_estimators.schema import ESTIMATOR_SCHEMA, make_section

from ..schema import SIM_SCHEMA


def truth_airframe(params: Mapping[str, Any]) -> Airframe:
    """The airframe of the truth plant: J_true = ``truth.inertia_scale`` J_n, C_moment,true =
    ``truth.c_moment_scale`` C_moment, m_true = ``truth.mass_scale`` m (thrust-to-weight
    divided by it, so that each motor's maximum thrust is the nominal one), C_drag,true =
    ``truth.c_drag_scale`` C_drag, ``truth.wind_moment_law`` and
    ``truth.rotor_time_constant_s`` instead of the nominal law and rotor lag.

    The per-motor and per-trial imperfections (thrust coefficients, rotor lags, centre of
    gravity, latency, quantisation, and per-trial values of these scales) are not part of
    one airframe: :mod:`pifdi_sim.plant.variation` and :mod:`pifdi_sim.plant.actuators`."""
    t = make_section(SIM_SCHEMA, params, "truth")
    a = make_section(ESTIMATOR_SCHEMA, params, "airframe")
    p = dict(params)
    p["airframe.inertia_kg_m2"] = list(np.asarray(a.inertia_kg_m2, dtype=float) * t.inertia_scale)
    p["airframe.c_moment_n_s"] = list(np.asarray(a.c_moment_n_s, dtype=float) * t.c_moment_scale)
    p["airframe.wind_moment_law"] = t.wind_moment_law
    p["airframe.rotor_time_constant_s"] = t.rotor_time_constant_s
    p["airframe.mass_kg"] = float(a.mass_kg) * t.mass_scale
    p["airframe.thrust_to_weight"] = float(a.thrust_to_weight) / t.mass_scale
    p["airframe.c_drag_n_s_m"] = float(a.c_drag_n_s_m) * t.c_drag_scale
    return build_airframe(p)
