"""Where pifdi_sim's own config lives (sim.yaml, scenarios/), and the run's params files.

Each package installs its config into its own ``share/<package>/config``:
pifdi_estimators holds airframe.yaml, fdi.yaml, geometries.yaml and presets/
(:func:`pifdi_estimators.params.config_dir`), pifdi_sim holds sim.yaml and scenarios/
(:func:`sim_config_dir`).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from pifdi_estimators.params import config_dir


def sim_config_dir() -> Path:
    """Directory of pifdi_sim's own config files (sim.yaml, scenarios/).

    Order: ``$PIFDI_SIM_CONFIG_DIR``; ``$PIFDI_CONFIG_DIR`` when it holds a sim.yaml (one
    directory with every config file, like the repository's top-level ``config/``); the
    package's source folder ``<package>/config`` (a source tree, an editable or a colcon
    ``--symlink-install``); ``share/pifdi_sim/config`` of the install prefix (found through
    the ament index, else under ``sys.prefix``).
    """
    env = os.environ.get("PIFDI_SIM_CONFIG_DIR")
    if env:
        return Path(env)
    env = os.environ.get("PIFDI_CONFIG_DIR")
    if env and (Path(env) / "sim.yaml").is_file():
        return Path(env)
    folder = Path(__file__).resolve().parents[1]
    cand = folder / "config"
    if (folder / "package.xml").is_file() and (cand / "sim.yaml").is_file():
        return cand
    tried = [str(cand)]
    try:
        from ament_index_python.packages import get_package_share_directory

        cand = Path(get_package_share_directory("pifdi_sim")) / "config"
        if (cand / "sim.yaml").is_file():
            return cand
        tried.append(str(cand))
    except Exception:  # no ament index, or pifdi_sim is not in it
        tried.append("share/pifdi_sim/config of every AMENT_PREFIX_PATH entry")
    cand = Path(sys.prefix) / "share" / "pifdi_sim" / "config"
    if (cand / "sim.yaml").is_file():
        return cand
    tried.append(str(cand))
    raise FileNotFoundError(
        f"cannot find the config directory of pifdi_sim (no sim.yaml in: {', '.join(tried)}); "
        "install the package (colcon build, pip install) or set PIFDI_SIM_CONFIG_DIR")


def scenarios_dir() -> Path:
    """The scenario files' directory: ``<sim config>/scenarios``."""
    return sim_config_dir() / "scenarios"


def default_param_files() -> list[Path]:
    """The params files of a simulated run, in override order: airframe.yaml, sim.yaml,
    fdi.yaml (the first and last from pifdi_estimators, sim.yaml from pifdi_sim)."""
    est = config_dir()
    return [est / "airframe.yaml", sim_config_dir() / "sim.yaml", est / "fdi.yaml"]


def find_params_file(name: str | os.PathLike) -> Path:
    """A params file given on a command line: the path as given if it exists, else a
    preset of the installed config by path or by name (``config/presets/robust.yaml`` or
    ``robust`` -> ``<pifdi_estimators config>/presets/robust.yaml``), so the commands run
    from any directory of an installed workspace. Raises FileNotFoundError."""
    p = Path(name)
    if p.is_file():
        return p
    stem = p.name if p.suffix == ".yaml" else f"{p.name}.yaml"
    for cand in (config_dir() / "presets" / stem, config_dir() / stem, sim_config_dir() / stem):
        if cand.is_file():
            return cand
    raise FileNotFoundError(f"params file not found: {name} (nor a preset of that name in "
                            f"{config_dir() / 'presets'})")
