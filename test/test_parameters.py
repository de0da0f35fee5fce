"""The parameter schema: one declaration per parameter, generated files, unknown names refused."""
import subprocess
import sys
from pathlib import Path

import pytest

from pifdi_estimators.config import FdiConfig
from pifdi_estimators.params import ParameterError
from pifdi_estimators.schema import ESTIMATOR_SCHEMA, Param
from pifdi_sim.parameters import fmt_value, repo_root, run_params, stale_files, validate_file
from pifdi_sim.schema import NODE_SCHEMAS, PROJECT_SCHEMA

REPO = Path(__file__).resolve().parents[1]


def test_generated_config_files_and_docs_are_current():
    """config/{airframe,fdi,sim}.yaml and docs/parameters.md come from the schema
    (`pifdi-params --write`); a schema change without regenerating them fails here."""
    assert repo_root() == REPO
    assert stale_files(REPO) == []


def test_every_params_file_of_the_repository_passes_the_schema():
    files = sorted((REPO / "config").glob("*.yaml")) + sorted((REPO / "config" / "presets").glob("*.yaml"))
    files = [f for f in files if f.name != "geometries.yaml"]
    assert len(files) >= 6
    for f in files:
        validate_file(str(f))


def test_a_generated_value_reads_back_as_the_default():
    import yaml
    for p in PROJECT_SCHEMA:
        v = yaml.safe_load(fmt_value(p.default))
        assert v == (list(p.default) if isinstance(p.default, tuple) else p.default), p.name


def test_a_misspelled_name_in_a_params_file_is_refused_with_a_suggestion(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("/**:\n  ros__parameters:\n    detector:\n      treshold_n_m: 0.01\n")
    with pytest.raises(ParameterError, match=r"detector.treshold_n_m.*did you mean 'detector.threshold_n_m'"):
        run_params([str(f)])
    g = tmp_path / "node_section.yaml"
    g.write_text("fault_isolator:\n  ros__parameters:\n    isolation:\n      sign_tset: true\n")
    with pytest.raises(ParameterError, match=r"isolation.sign_tset.*did you mean 'isolation.sign_test'"):
        run_params([str(g)])


def test_a_misspelled_set_is_refused_with_a_suggestion():
    with pytest.raises(ParameterError, match=r"unknown parameter in --set.*'detector.threshold_n_m'"):
        run_params([], {"detector.treshold_n_m": 0.01})


def test_a_value_out_of_range_or_of_the_wrong_type_is_refused():
    with pytest.raises(ParameterError, match="dob.tau_s.*> 0"):
        run_params([], {"dob.tau_s": 0.0})
    with pytest.raises(ParameterError, match="detector.debounce_samples.*integer"):
        run_params([], {"detector.debounce_samples": 2.5})
    with pytest.raises(ParameterError, match="isolation.method.*did you mean 'paper'"):
        run_params([], {"isolation.method": "papr"})


def test_the_command_line_refuses_a_misspelled_set_with_exit_2():
    r = subprocess.run([sys.executable, "-m", "pifdi_sim.experiments.case1", "--no-figures", "--quiet",
                        "--set", "detector.treshold_n_m=0.01"], capture_output=True, text=True, cwd=REPO,
                       timeout=120)
    assert r.returncode == 2, r.stderr
    assert "detector.treshold_n_m" in r.stderr and "detector.threshold_n_m" in r.stderr


@pytest.mark.parametrize("window", ["0", "51", "fast"])
def test_the_orchestrator_refuses_a_bad_lockstep_window_before_any_node_starts(window):
    """``pifdi-orchestrator --lockstep-window``: one error line naming the range, exit 2, and
    nothing started (no "scenario ..., pacing" line)."""
    r = subprocess.run([sys.executable, "-m", "pifdi_sim.graph.orchestrator", "--lockstep-window", window,
                        "--no-figures", "-q"], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "--lockstep-window must be auto or a count of 1-50" in lines[0], r.stderr


def test_fdi_config_defaults_come_from_the_schema_and_nest_by_section():
    cfg = FdiConfig.from_params({})
    assert cfg.detector.threshold_n_m == ESTIMATOR_SCHEMA["detector.threshold_n_m"].default
    assert cfg.isolation.method == "paper" and cfg.dob.tau_s == 0.02
    assert cfg.replace(**{"dob.tau_s": 0.03}).dob.tau_s == 0.03
    with pytest.raises(ParameterError):
        cfg.replace(**{"dob.tua_s": 0.03})


def test_a_default_must_pass_its_own_range():
    with pytest.raises(ParameterError):
        Param("x.y", "double", -1.0, "s", "d", min=0.0)


def test_node_specific_parameters_are_declared_per_node():
    assert "realtime_factor" in NODE_SCHEMAS["simulator"] and "bag" in NODE_SCHEMAS["bag_player"]
    assert "realtime_factor" not in PROJECT_SCHEMA


def _ros_env():
    import os
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID="163")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    return env


@pytest.mark.parametrize("exe,arg,expect", [
    ("pifdi-fault-isolator", "detector.treshold_n_m:=0.01", "did you mean 'detector.threshold_n_m'"),
    ("pifdi-wind-ekf", "wind_ekf.bandwith_rad_s:=20.0", "did you mean 'wind_ekf.bandwidth_rad_s'"),
    ("pifdi-simulator", "realtime_factr:=2.0", "did you mean 'realtime_factor'"),
    ("pifdi-fault-isolator", "detector.threshold_n_m:=-1.0", "must be > 0, got -1.0"),
    ("pifdi-fault-isolator", "detector.threshold_n_m:=1", "expected a double, got the integer 1"),
])
def test_a_node_refuses_a_misspelled_or_invalid_p_by_name(exe, arg, expect):
    """A real node process, started as `ros2 run` would: exit 2 and a FATAL naming the parameter."""
    r = subprocess.run([str(Path(sys.executable).parent / exe), "--ros-args", "-p", arg], capture_output=True,
                       text=True, env=_ros_env(), timeout=60)
    assert r.returncode == 2, (r.stdout, r.stderr)
    name = arg.split(":=")[0]
    assert f"parameter '{name}'" in r.stderr and expect in r.stderr, r.stderr


def test_nodes_declare_typed_parameters_with_ranges_read_only_unless_live(monkeypatch):
    """What `ros2 param describe /fault_isolator detector.threshold_n_m` shows (live: writable)."""
    import rclpy
    from rcl_interfaces.msg import ParameterType
    from pifdi_estimators.nodes.fault_isolator_node import FaultIsolatorNode
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")      # this test's node only
    rclpy.init(args=["fault_isolator", "--ros-args", "-p", "detector.debounce_samples:=3"])
    try:
        node = FaultIsolatorNode()
        d = node.describe_parameter("detector.threshold_n_m")
        assert d.type == ParameterType.PARAMETER_DOUBLE and not d.read_only
        assert d.floating_point_range[0].from_value == 0.0 and "[N m]" in d.description
        assert "(live: ros2 param set)" in d.description
        i = node.describe_parameter("detector.debounce_samples")
        assert i.type == ParameterType.PARAMETER_INTEGER and i.integer_range[0].from_value == 1
        assert node.get_parameter("detector.debounce_samples").value == 3
        m = node.describe_parameter("isolation.method")
        assert m.additional_constraints == "paper | weighted_projection" and m.read_only
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_docs_name_every_section_each_node_declares():
    """docs/parameters.md's "declared by" comes from NODE_SECTIONS: it must be what the nodes declare."""
    from pifdi_estimators.ros.parameters import MODEL_SECTIONS
    from pifdi_estimators.schema import NODE_SECTIONS
    for node, sections in NODE_SECTIONS.items():
        assert set(sections) == set(MODEL_SECTIONS), node
