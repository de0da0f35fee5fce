"""Wind models for the pifdi simulator (NED frame, SI units, leading batch axis B).

* :class:`DrydenTurbulence` - MIL-F-8785C / MIL-HDBK-1797 low-altitude Dryden
  turbulence, exactly discretised (output sigma independent of dt).
* :func:`one_minus_cosine_gust`, :class:`DiscreteGust` - eq. (8) discrete gust.
* :class:`WindField` - mean wind + turbulence + gusts.
"""

from .dryden import (DrydenTurbulence, dryden_low_altitude_params, w20_from_intensity,
                     INTENSITY_W20_KT, KT_TO_M_S, FT_TO_M, VARIANTS)
from .gust import DiscreteGust, gust_direction_ned, one_minus_cosine_gust
from .field import WindComponents, WindField, mean_wind_ned

__all__ = [
    "DrydenTurbulence", "dryden_low_altitude_params", "w20_from_intensity",
    "INTENSITY_W20_KT", "KT_TO_M_S", "FT_TO_M", "VARIANTS",
    "DiscreteGust", "gust_direction_ned", "one_minus_cosine_gust",
    "WindComponents", "WindField", "mean_wind_ned",
]
