"""The Fast DDS discovery profile of the graphs pifdi starts (pifdi_sim.graph.dds)."""
import os
import re
import subprocess
import sys

from pifdi_sim.graph import dds


def test_the_profile_is_set_for_fast_dds_and_left_alone_otherwise(monkeypatch):
    for var in dds.PROFILE_VARS:          # (set, then deleted: monkeypatch restores what was there)
        monkeypatch.setenv(var, "")
        monkeypatch.delenv(var)
    env = {"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    assert "faster discovery" in dds.discovery_profile(env)
    for var in dds.PROFILE_VARS:                          # Fast DDS 2.x and 3.x names, here and for children
        assert env[var] == os.environ[var] == str(dds.profile_path())
    again = dict(env)                                     # pifdi's own, set by a parent: kept
    assert "faster discovery" in dds.discovery_profile(again, this_process=False) and again == env
    mine = {"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my_dds.xml"}
    assert "the user's" in dds.discovery_profile(mine) and mine == {"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my_dds.xml"}
    cyclone = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}
    assert "none" in dds.discovery_profile(cyclone) and "FASTRTPS_DEFAULT_PROFILES_FILE" not in cyclone


def test_fast_dds_loads_the_profile_without_an_error(tmp_path):
    """A participant created with the profile: Fast DDS reports a profile it cannot parse on
    its output ("XMLPARSER Error", on stdout) and falls back to its defaults; a broken copy
    shows the check can fail."""
    code = ("import rclpy; rclpy.init(); n = rclpy.create_node('dds_profile_check'); "
            "n.destroy_node(); rclpy.shutdown(); print('ok')")

    def run(path):
        env = dict(os.environ, ROS_DOMAIN_ID="211", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   FASTRTPS_DEFAULT_PROFILES_FILE=str(path), FASTDDS_DEFAULT_PROFILES_FILE=str(path))
        p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
        return re.sub(r"\x1b\[[0-9;]*m", "", p.stdout + p.stderr), p.returncode

    out, rc = run(dds.profile_path())
    assert rc == 0 and out.strip() == "ok", out
    broken = tmp_path / "broken.xml"
    broken.write_text(dds.profile_path().read_text().replace("<leaseAnnouncement>", "<leaseAnnouncment>"))
    out, rc = run(broken)
    assert rc == 0 and "XMLPARSER Error" in out and out.strip().endswith("ok"), out
