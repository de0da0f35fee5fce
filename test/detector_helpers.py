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


def fly_faulty_trial(presets, seed: int, index: int, t_end_s):
    """One faulty ``case2_realistic`` trial (``index`` of ``seed``'s draws) simulated with the first
    preset's truth and sensors, its samples fed to one FdiPipeline per preset (names of
    config/presets/*.yaml) up to ``t_end_s`` (a number [s], or a function of the fault's start
    time): (the trial, {name: pipeline})."""
    from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
    from pifdi_sim.plant.simulation import Simulation, merged_params

    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.pipeline import FdiPipeline
    sc = McScenario.load("case2_realistic")
    params = {name: merged_params([str(PRESETS / f"{name}.yaml")], {}) for name in presets}
    af = build_airframe(params[presets[0]])
    trial = make_trials(sc, seed, index + 1, True, af.n_motors, hover_thrust_n=af.hover_thrust_n)[index]
    sim = Simulation(params[presets[0]], [trial])
    runs = {name: FdiPipeline(sim.af_nominal, FdiConfig.from_params(p), 1, sc.threshold_n_m)
            for name, p in params.items()}
    t_end = t_end_s(trial.fault["t_start_s"]) if callable(t_end_s) else float(t_end_s)
    for _ in range(int(round(t_end / sim.dt_imu_s)) + 1):
        s = sim.step(truth=False)
        for fdi in runs.values():
            fdi.step(s.fdi)
    return trial, runs
