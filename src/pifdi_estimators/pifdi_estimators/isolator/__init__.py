"""The isolator stage as components, one module each (the math in each module's docstring).

    residual          eq. 4 d_fault = d_total - d_wind, the online C_moment RLS, the low-pass
    threshold         fixed or airspeed-scheduled threshold
    saturation        the saturation guard and its complete-failure exemption
    severity          eq. 7 on the settled mean residual, the isolation refined on it
    sign_test         loss or gain, from the (yaw-corrected) thrust deficit
    complete_failure  the fraction test, the lead-compensated test, the hold after the drop
    stage             IsolatorStage: the components composed, one sample at a time
    clock             the sample clock (shared with the wind and DOB stages)

The detector itself (debounce or CUSUM) is :mod:`pifdi_estimators.detection`.
"""
from .stage import IsolatorOutput, IsolatorStage

__all__ = ["IsolatorOutput", "IsolatorStage"]
