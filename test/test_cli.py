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


@pytest.mark.parametrize("env, option, says", [
    ({"ROS_DOMAIN_ID": "abc"}, [], "ROS_DOMAIN_ID must be an integer 0..232, got 'abc'"),
    ({"ROS_DOMAIN_ID": "300"}, [], "ROS_DOMAIN_ID must be 0..232"),
    ({}, ["--domain-id", "-1"], "--domain-id must be 0..232"),
])
def test_a_bad_domain_id_is_refused_before_any_node_starts(env, option, says):
    """The orchestrator's domain: --domain-id, else the shell's ROS_DOMAIN_ID, else one of its
    own; a value DDS cannot use ends with one line naming where it came from, exit 2."""
    import os
    e = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"} | env
    p = subprocess.run([str(BIN / "pifdi-orchestrator"), *option, "--no-figures"], cwd=REPO, env=e,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert says in p.stderr and "starting the simulator" not in p.stderr, p.stderr


def test_the_domain_id_comes_from_the_option_then_the_environment_then_the_pid():
    from pifdi_sim.graph.orchestrator import default_domain_id, run_domain_id
    assert run_domain_id(7, {"ROS_DOMAIN_ID": "42"}) == 7
    assert run_domain_id(None, {"ROS_DOMAIN_ID": " 42 "}) == 42
    assert run_domain_id(None, {"ROS_DOMAIN_ID": ""}) == default_domain_id() == run_domain_id(None, {})
    assert 1 <= default_domain_id() <= 100


@pytest.mark.parametrize("cmd", ["pifdi-simulator", "pifdi-dob"])
def test_a_node_stopped_while_it_is_still_importing_says_so_in_one_line(cmd):
    """SIGINT 0.1 s after the start lands in the node's imports (0.3-0.8 s of numpy, scipy,
    rclpy): one line, no traceback, exit 0 as for a stop once it runs."""
    import signal
    import time
    p = subprocess.Popen([str(BIN / cmd)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 0, out
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out
    assert out.strip() == f"{cmd}: interrupted while starting", out


def test_an_estimator_rate_apart_from_the_simulated_imus_is_refused_naming_both():
    """fdi.rate_hz is the estimators' nominal rate, which a simulated run's IMU sets: setting
    one alone is refused (in process and by the orchestrator before any node starts)."""
    from pifdi_estimators.params import ParameterError
    from pifdi_sim.plant.simulation import check_estimator_rate
    check_estimator_rate({"sensors.imu_rate_hz": 1000.0, "fdi.rate_hz": 1000.0})
    with pytest.raises(ParameterError, match=r"'fdi.rate_hz': 1000 Hz, but the simulated IMU runs at "
                                             r"sensors.imu_rate_hz 500 Hz: set both"):
        check_estimator_rate({"sensors.imu_rate_hz": 500.0, "fdi.rate_hz": 1000.0})
    p = subprocess.run([str(BIN / "pifdi-orchestrator"), "--set", "fdi.rate_hz=1000.0", "--no-figures"], cwd=REPO,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "sensors.imu_rate_hz 500 Hz: set both" in p.stderr, p.stderr
    assert "starting the simulator" not in p.stderr
