"""pifdi_estimators as installed (colcon test runs these against the install space):
its config is found in its own share directory and parses, and the core runs from it."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from pifdi_estimators.airframe import build_airframe, load_geometries
from pifdi_estimators.params import config_dir, default_param_files, load_params, read_params_file
from pifdi_estimators.pipeline import FdiConfig, FdiPipeline, FdiSample
from pifdi_estimators.schema import ESTIMATOR_SCHEMA

CONFIG_FILES = ("airframe.yaml", "fdi.yaml", "geometries.yaml")
PRESETS = ("robust.yaml", "flapping.yaml", "robust_flapping.yaml")


def share_config() -> Path:
    """share/pifdi_estimators/config of the install prefix (skips when not installed)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        pytest.skip("ament_index_python is not importable")
    try:
        return Path(get_package_share_directory("pifdi_estimators")) / "config"
    except PackageNotFoundError:
        pytest.skip("pifdi_estimators is not in the ament index (not installed)")


def test_the_package_installs_its_own_config():
    d = share_config()
    for name in CONFIG_FILES:
        assert (d / name).is_file(), d / name
    for name in PRESETS:
        assert (d / "presets" / name).is_file(), d / "presets" / name
    assert not (d / "sim.yaml").exists() and not (d / "scenarios").exists()  # pifdi_sim's


def test_config_dir_is_the_packages_own(monkeypatch):
    """The source folder's config/ when the module runs from it (source tree, editable or
    symlink install), else the install's share/pifdi_estimators/config."""
    import pifdi_estimators
    monkeypatch.delenv("PIFDI_CONFIG_DIR", raising=False)
    folder = Path(pifdi_estimators.__file__).resolve().parents[1]
    if (folder / "package.xml").is_file():
        assert config_dir() == folder / "config"
    else:
        assert config_dir().resolve() == share_config().resolve()


def test_config_dir_is_found_and_holds_the_params_files():
    d = config_dir()
    assert d.is_dir()
    assert default_param_files() == [d / "airframe.yaml", d / "fdi.yaml"]
    p = load_params(default_param_files())
    assert p["airframe.mass_kg"] > 0
    assert "detector.threshold_n_m" in p


@pytest.mark.parametrize("name", ["airframe.yaml", "fdi.yaml", *(f"presets/{n}" for n in PRESETS)])
def test_every_installed_params_file_parses_and_validates(name):
    for section, flat in read_params_file(config_dir() / name).items():
        ESTIMATOR_SCHEMA.validate(flat, where=f"{name} [{section}]")


def test_the_geometries_are_found():
    geometries = load_geometries()
    assert {"hexa_x", "quad_x", "octo_x"} <= set(geometries)
    assert yaml.safe_load((config_dir() / "geometries.yaml").read_text())


def test_pifdi_config_dir_overrides_the_lookup(tmp_path, monkeypatch):
    monkeypatch.setenv("PIFDI_CONFIG_DIR", str(tmp_path))
    assert config_dir() == tmp_path


def test_fdi_config_from_no_params_uses_the_schema_defaults():
    cfg = FdiConfig.from_params({})
    assert cfg.detector.threshold_n_m == ESTIMATOR_SCHEMA["detector.threshold_n_m"].default


def test_one_pipeline_step_runs_on_the_installed_config():
    p = load_params(default_param_files())
    af = build_airframe(p)
    fdi = FdiPipeline(af, FdiConfig.from_params(p), batch_size=2)
    hover = af.mass_kg * af.gravity_m_s2 / af.n_motors
    out = fdi.step(FdiSample(0.0, omega_b_rad_s=np.zeros((2, 3)), f_b_m_s2=np.tile([0.0, 0.0, -9.81], (2, 1)),
                             q_nb=np.tile([1.0, 0.0, 0.0, 0.0], (2, 1)), v_n_m_s=np.zeros((2, 3)),
                             f_cmd_n=np.full((2, af.n_motors), hover)))
    assert out["d_total_n_m"].shape == (2, 3)
    assert np.all(np.isfinite(out["d_total_n_m"]))
