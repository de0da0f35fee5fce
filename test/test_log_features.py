"""Estimator features for real flight logs: the rate check (FdiConfig._check)."""
from pathlib import Path

import pytest

from pifdi_estimators.params import ParameterError, config_dir, default_param_files, load_params
from pifdi_estimators.pipeline import FdiConfig

def _params(**overrides):
    return dict(load_params(default_param_files()), **overrides)


# ---------------------------------------------------------------- rate check
def test_a_dob_faster_than_one_sample_is_refused():
    with pytest.raises(ParameterError) as e:
        FdiConfig.from_params({"fdi.rate_hz": 25.0, "dob.tau_s": 0.02})
    assert str(e.value) == ("parameter 'dob.tau_s': 0.02 s is shorter than one sample at fdi.rate_hz 25 Hz "
                            "(0.040 s): the observer cannot follow it; set dob.tau_s >= 0.04")
    FdiConfig.from_params({"fdi.rate_hz": 25.0, "dob.tau_s": 0.04})                  # one sample: accepted
    with pytest.raises(ParameterError, match=r"set dob\.tau_s >= 0\.103$"):          # rounded up, not down
        FdiConfig.from_params({"fdi.rate_hz": 9.8, "dob.tau_s": 0.1})


def test_a_wind_bandwidth_above_nyquist_is_refused():
    for name in ("wind_ekf.bandwidth_rad_s", "wind_ekf.vertical_bandwidth_rad_s"):
        with pytest.raises(ParameterError, match=rf"'{name}': 80 rad/s is above the Nyquist rate at fdi.rate_hz "
                                                 r"25 Hz \(pi \* rate = 78\.5 rad/s\).*<= 78\.5$"):
            FdiConfig.from_params({"fdi.rate_hz": 25.0, "dob.tau_s": 0.08, name: 80.0})


def test_the_import_like_setting_and_the_shipped_presets_are_accepted():
    cfg = FdiConfig.from_params(_params(**{"fdi.rate_hz": 25.0, "dob.tau_s": 0.08}))
    assert cfg.fdi.rate_hz == 25.0 and cfg.wind_ekf.bandwidth_rad_s == 50.0
    presets = sorted((Path(config_dir()) / "presets").glob("*.yaml"))
    assert len(presets) >= 3
    for preset in presets:
        FdiConfig.from_params(load_params([*default_param_files(), str(preset)]))
