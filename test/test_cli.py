"""Every installed command answers ``--help`` with its usage and exits 0; the node commands
list the parameters they really declare (with the values the command line gives) and
their topics, without starting."""
import re
import subprocess

import pytest

from graph_helpers import BIN, REPO

COMMANDS = sorted({m for f in ("src/pifdi_estimators/setup.py", "src/pifdi_sim/setup.py")
                   for m in re.findall(r'"(pifdi-[\w-]+)\s*=', (REPO / f).read_text())})


def _help(cmd: str, *extra: str) -> subprocess.CompletedProcess:
    # a node that ignored --help would spin until the timeout
    return subprocess.run([str(BIN / cmd), "--help", *extra], cwd=REPO, capture_output=True, text=True, timeout=60)


def test_the_commands_are_the_packages_entry_points():
    assert len(COMMANDS) == 16 and "pifdi-import" in COMMANDS and "pifdi-identify" in COMMANDS
    assert "pifdi-dob" in COMMANDS and "pifdi-report" in COMMANDS


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_command_has_help(cmd):
    r = _help(cmd)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"usage: {cmd}"), r.stdout[:200]
    assert len(r.stdout.splitlines()) > 5                        # more than a usage line


def test_node_help_lists_its_parameters_with_the_given_values_and_its_topics():
    r = _help("pifdi-dob", "--ros-args", "-p", "dob.tau_s:=0.05")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "dob.tau_s = 0.05\n" in out                            # the command line's value, not the default
    assert "Q-filter time constant" in out and "[s]" in out      # description with its unit
    assert "airframe.c_moment_n_s = [0.1, 0.1, 0.05]" in out     # model parameters from config/
    assert re.search(r"subscribes /imu\s+\[sensor_msgs/Imu\]", out)
    assert re.search(r"publishes\s+/disturbance\s+\[geometry_msgs/WrenchStamped\]", out)
    assert "/parameter_events" not in out


def test_node_help_still_lists_the_parameters_of_a_node_that_refuses_them():
    r = _help("pifdi-bag-player")
    assert r.returncode == 0, r.stderr
    assert "bag = ''" in r.stdout and "lockstep_timeout_s = 2.0" in r.stdout
    assert "does not start: parameter 'bag': a bag path is required" in r.stdout
