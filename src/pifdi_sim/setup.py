"""ament_python package pifdi_sim: simulator, Case 1 runner, calibration, orchestrator.

Its config (config/sim.yaml, config/scenarios/*.yaml) is installed into
share/pifdi_sim/config, where pifdi_sim.config_paths.sim_config_dir() finds it.
"""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = "pifdi_sim"
here = os.path.dirname(os.path.abspath(__file__))


def package_files(pattern):
    """Files under this package folder matching pattern, relative to setup.py's folder."""
    return sorted(os.path.relpath(p, here) for p in glob(os.path.join(here, pattern)))


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", package_files("config/*.yaml") + package_files("config/*.xml")),
        ("share/" + package_name + "/config/scenarios", package_files("config/scenarios/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "PyYAML", "matplotlib", "rosbags", "pymavlink", "pyulog",
                      "pifdi_estimators"],
    tests_require=["pytest"],
    zip_safe=True,
    maintainer="pifdi developers",
    maintainer_email="pifdi@example.org",
    description="6-DOF multirotor simulator, Case 1 runner and node-graph orchestrator for pifdi",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "pifdi-case1 = pifdi_sim.experiments.case1:main",
            "pifdi-calibrate = pifdi_sim.experiments.threshold_calibration:main",
            "pifdi-montecarlo = pifdi_sim.experiments.montecarlo.cli:main",
            "pifdi-report = pifdi_sim.experiments.report:main",
            "pifdi-simulator = pifdi_sim.nodes:simulator",
            "pifdi-orchestrator = pifdi_sim.graph.orchestrator:cli",
            "pifdi-replay = pifdi_sim.graph.replay:cli",
            "pifdi-bag-player = pifdi_sim.nodes:bag_player",
            "pifdi-params = pifdi_sim.parameters:main",
            "pifdi-import = pifdi_sim.logs.importer:cli",
            "pifdi-identify = pifdi_sim.logs.identify_cli:cli",
            "pifdi-robustness = pifdi_sim.experiments.robustness:main",
        ],
    },
)
