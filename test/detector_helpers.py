"""Shared set-up of the detector component tests: the default parameters, merged with preset
files and overrides, and the configuration they give."""
from pifdi_estimators.params import config_dir, default_param_files, load_params
from pifdi_estimators.pipeline import FdiConfig

DT = 0.002                          # the default fdi.rate_hz, 500 Hz [s]
PRESETS = config_dir() / "presets"


def make_params(files=(), **overrides) -> dict:
    """The flat parameters: the defaults, then ``files`` (params files), then ``overrides``."""
    return dict(load_params([*default_param_files(), *files]), **overrides)


def make_cfg(files=(), **overrides) -> FdiConfig:
    """The validated FdiConfig of :func:`make_params` (a bad value raises ParameterError)."""
    return FdiConfig.from_params(make_params(files, **overrides))
