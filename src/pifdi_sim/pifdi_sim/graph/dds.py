"""The DDS discovery profile of the graphs pifdi starts itself.

:func:`discovery_profile` points ``FASTRTPS_DEFAULT_PROFILES_FILE`` (and ``FASTDDS_...``) at
``config/fastdds_discovery.xml`` (faster participant announcements on the loopback, so a
graph of five processes is connected about 2 s sooner) in the children's environment and in
this process, before rclpy starts. It leaves the environment alone when the user set a
Fast DDS profile file already, or when the RMW is not Fast DDS.
"""
from __future__ import annotations

import os
from pathlib import Path

# Fast DDS 2.x (Jazzy) reads the second; 3.x the first
PROFILE_VARS = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")
FASTDDS_RMWS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")   # "": the default RMW of Jazzy


def profile_path() -> Path:
    from ..config_paths import sim_config_dir
    return sim_config_dir() / "fastdds_discovery.xml"


def discovery_profile(env: dict, this_process: bool = True) -> str:
    """Set pifdi's Fast DDS discovery profile in ``env`` (and, with ``this_process``, in
    ``os.environ``) where it applies; what was done, for the log."""
    rmw = env.get("RMW_IMPLEMENTATION", "")
    if rmw not in FASTDDS_RMWS:
        return f"DDS profile: none ({rmw})"
    path = profile_path()
    for var in PROFILE_VARS:
        if env.get(var) and env[var] != str(path):
            return f"DDS profile: the user's ({var}={env[var]})"
    if not path.is_file():
        return f"DDS profile: none ({path} is missing)"
    for var in PROFILE_VARS:
        env[var] = str(path)
        if this_process:
            os.environ[var] = str(path)
    return f"DDS profile: {path.name} (faster discovery)"
