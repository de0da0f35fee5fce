"""pifdi_sim as installed (colcon test runs these against the install space): its config
(sim.yaml, scenarios/) is found in its own share directory, and a short run works."""
from pathlib import Path

import numpy as np
import pytest

from pifdi_estimators.params import config_dir
from pifdi_sim.config_paths import default_param_files, scenarios_dir, sim_config_dir
from pifdi_sim.experiments.scenario import load_scenario, resolve_scenario_path
from pifdi_sim.parameters import config_file, validate_file
from pifdi_sim.plant.simulation import merged_params, run_in_process

SCENARIOS = ("case1", "case2", "case2_bias", "case2_complete", "case2_complete_steady", "complete_failure")


def share_config() -> Path:
    """share/pifdi_sim/config of the install prefix (skips when not installed)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        pytest.skip("ament_index_python is not importable")
    try:
        return Path(get_package_share_directory("pifdi_sim")) / "config"
    except PackageNotFoundError:
        pytest.skip("pifdi_sim is not in the ament index (not installed)")


def test_the_package_installs_its_own_config():
    d = share_config()
    assert (d / "sim.yaml").is_file()
    for name in SCENARIOS:
        assert (d / "scenarios" / f"{name}.yaml").is_file(), name
    assert not (d / "fdi.yaml").exists()                      # pifdi_estimators'


def test_sim_config_dir_is_the_packages_own(monkeypatch):
    """The source folder's config/ when the module runs from it (source tree, editable or
    symlink install), else the install's share/pifdi_sim/config."""
    import pifdi_sim
    monkeypatch.delenv("PIFDI_SIM_CONFIG_DIR", raising=False)
    monkeypatch.delenv("PIFDI_CONFIG_DIR", raising=False)
    folder = Path(pifdi_sim.__file__).resolve().parents[1]
    if (folder / "package.xml").is_file():
        assert sim_config_dir() == folder / "config"
    else:
        assert sim_config_dir().resolve() == share_config().resolve()


def test_pifdi_sim_config_dir_overrides_the_lookup(tmp_path, monkeypatch):
    monkeypatch.setenv("PIFDI_SIM_CONFIG_DIR", str(tmp_path))
    assert sim_config_dir() == tmp_path
    assert scenarios_dir() == tmp_path / "scenarios"


def test_the_params_files_come_from_both_packages_in_override_order():
    files = default_param_files()
    assert [f.name for f in files] == ["airframe.yaml", "sim.yaml", "fdi.yaml"]
    assert files[0].parent == files[2].parent == config_dir()
    assert files[1].parent == sim_config_dir()
    assert config_file("sim") == files[1] and config_file("fdi") == files[2]
    for f in files:
        validate_file(str(f))


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_is_found_by_name(name):
    path = resolve_scenario_path(name)
    assert path == scenarios_dir() / f"{name}.yaml"


def test_an_unknown_scenario_names_the_known_ones():
    with pytest.raises(FileNotFoundError, match="case1"):
        resolve_scenario_path("no_such_scenario")


def test_half_a_second_of_case1_runs_in_process():
    scenario = load_scenario("case1")
    scenario.duration_s = 0.5
    data = run_in_process(merged_params([str(f) for f in default_param_files()]), scenario)
    t = np.asarray(data["t_s"])
    assert t[-1] == pytest.approx(0.5, abs=0.01)
    assert np.all(np.isfinite(np.asarray(data["p_n_m"])))
