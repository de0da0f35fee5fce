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
    ``truth.c_moment_scale`` C_moment, ``truth.wind_moment_law`` and
    ``truth.rotor_time_constant_s`` instead of the nominal law and rotor lag."""
    t = make_section(SIM_SCHEMA, params, "truth")
    a = make_section(ESTIMATOR_SCHEMA, params, "airframe")
    p = dict(params)
    p["airframe.inertia_kg_m2"] = list(np.asarray(a.inertia_kg_m2, dtype=float) * t.inertia_scale)
    p["airframe.c_moment_n_s"] = list(np.asarray(a.c_moment_n_s, dtype=float) * t.c_moment_scale)
    p["airframe.wind_moment_law"] = t.wind_moment_law
    p["airframe.rotor_time_constant_s"] = t.rotor_time_constant_s
    return build_airframe(p)
