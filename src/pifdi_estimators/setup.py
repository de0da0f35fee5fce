"""ament_python package pifdi_estimators: the PI-FDI core and its ROS 2 nodes.

Its config (config/*.yaml, config/presets/*.yaml) is installed into
share/pifdi_estimators/config, where pifdi_estimators.params.config_dir() finds it.
"""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = "pifdi_estimators"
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
        ("share/" + package_name + "/config", package_files("config/*.yaml")),
        ("share/" + package_name + "/config/presets", package_files("config/presets/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "filterpy", "PyYAML"],
    tests_require=["pytest"],
    zip_safe=True,
    maintainer="pifdi developers",
    maintainer_email="pifdi@example.org",
    description="PI-FDI core (wind EKF, DOB, isolation, detection) and its ROS 2 nodes",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "pifdi-wind-ekf = pifdi_estimators.nodes:wind_ekf",
            "pifdi-dob = pifdi_estimators.nodes:dob",
            "pifdi-fault-isolator = pifdi_estimators.nodes:fault_isolator",
            "pifdi-fdi = pifdi_estimators.nodes:fdi",
        ],
    },
)
