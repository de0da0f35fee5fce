"""pifdi-fdi's core, :class:`pifdi_estimators.nodes.fdi_node.FdiChain` (the three estimators
chained in one process, no DDS), gives every output field of the three estimators wired as
in the graph (graph/replay.py ``analyse_bag``) to 1e-9, on test_fast_replay's bag of bad
input (NaN, implausible and foreign-frame samples, out-of-order and stray stamps, a 0.6 s
gap that re-arms the estimators, the latched fault) in the exact and the latest pairing,
with normalised motor commands scaled by /battery, and with the robust preset (the
isolator pairs air_data, the wind EKF takes fault_status back)."""
from __future__ import annotations

import logging
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bad_input_helpers as bi  # noqa: E402
import test_fast_replay as fr  # noqa: E402  (its bag, its field-by-field comparison)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    from pifdi_sim.graph.bags import write_bag
    path = tmp_path_factory.mktemp("fdi_chain") / "bad_bag"
    write_bag(path, fr._records())
    return path


def chain_outputs(bag, params, opts) -> dict:
    """{topic: {stamp_ns: message}} of an FdiChain fed the bag's inputs read from their bytes,
    its WrenchStamped / Vector3Stamped outputs as the light objects the bytes read back."""
    from pifdi_estimators.nodes.fdi_node import FdiChain
    from pifdi_estimators.ros import cdr
    from pifdi_estimators.ros.parameters import edge_defaults
    from pifdi_sim.graph.bags import read_bag
    from pifdi_sim.graph.recording import index_by_stamp
    o = {**edge_defaults(("imu", "odom", "cmd_wrench", "motor_commands")), **opts}
    chain = FdiChain(params, o, logging.getLogger("test.fdi_chain"))
    out: dict[str, list] = {}
    chain.emit = lambda name, m: out.setdefault(name, []).append(m)
    chain.emit_wrench = lambda name, ns, frame, torque, force=(0.0, 0.0, 0.0): chain.emit(
        name, cdr.light_wrench_stamped(ns, frame, force, torque))
    chain.emit_vector3 = lambda name, ns, frame, v: chain.emit(name, cdr.light_vector3_stamped(ns, frame, v))
    handlers = {"/" + t: chain.handler(t) for t in chain.input_types}
    for topic, msgtype, _, data in read_bag(bag, handlers):
        handlers[topic](cdr.read_light(cdr.BAG_READERS[msgtype], data))
    return {t: index_by_stamp(t, msgs) for t, msgs in out.items()}


def _compare(bag, opts, params=None) -> dict:
    from pifdi_estimators.schema import ESTIMATOR_SCHEMA
    from pifdi_sim.graph.replay import analyse_bag
    params = ESTIMATOR_SCHEMA.defaults() if params is None else params
    ref = analyse_bag(bag, params, opts=opts, fast=False)      # rclpy messages (fr._same reads their fields)
    got = chain_outputs(bag, params, opts)
    outputs = ("fault_status", "fault_residual", "disturbance", "wind_moment", "wind_velocity")
    for topic in outputs:
        assert got[topic].keys() == ref[topic].keys() and ref[topic], topic
        for k, m in ref[topic].items():
            fr._same(got[topic][k], m, f"{topic}[{k}]")
    return got


def test_the_chain_gives_the_three_estimators_outputs_with_bad_input(bag):
    """Exact pairing: the bad samples, the gap, the declared and latched fault."""
    fr._declared_and_latched(_compare(bag, {}))


def test_the_chain_gives_the_three_estimators_outputs_latest_pairing_and_battery(bag):
    """The latest pairing (held odometry and commands) with normalised motor commands through
    the thrust curve scaled by /battery (a NaN voltage among them), which all three stages read."""
    got = _compare(bag, {"sync_mode": "latest", "sync_max_age_s": 0.01, "command_source": "motors",
                         "motor_command_units": "normalized", "thrust_curve.max_thrust_n": bi.F_MAX,
                         "thrust_curve.reference_voltage_v": 16.0})
    assert len(got["fault_status"]) > 1000


def test_the_chain_gives_the_three_estimators_outputs_with_the_robust_preset(bag):
    """air_data from the wind EKF into the isolator, fault_status back into the wind EKF."""
    from pifdi_estimators.params import load_params
    from pifdi_estimators.schema import ESTIMATOR_SCHEMA
    robust = load_params([REPO / "config" / "presets" / "robust.yaml"])
    params = {**ESTIMATOR_SCHEMA.defaults(), **{k: v for k, v in robust.items() if k in ESTIMATOR_SCHEMA}}
    assert params["wind_ekf.measurement"] == "body_3d" and params["wind_ekf.publish_air_data"]
    got = _compare(bag, {}, params)
    assert any(s.detected for s in got["fault_status"].values())


def test_live_tuning_reaches_the_isolator_and_every_stages_stale_timeout():
    from pifdi_estimators.nodes.fdi_node import FdiChain
    from pifdi_estimators.ros.parameters import edge_defaults
    from pifdi_estimators.schema import ESTIMATOR_SCHEMA
    chain = FdiChain(ESTIMATOR_SCHEMA.defaults(), edge_defaults(("imu", "odom", "cmd_wrench", "motor_commands")),
                     logging.getLogger("test.fdi_chain"))
    assert set(chain.live_parameters) == {"stale_timeout_s", "detector.threshold_n_m", "detector.debounce_samples",
                                          "detector.axis_weights"}
    chain.tune({"detector.threshold_n_m": 0.5, "detector.debounce_samples": 3, "stale_timeout_s": 0.7})
    assert chain.iso.stage.threshold_n_m == 0.5 and chain.iso.cfg.detector.debounce_samples == 3
    assert [est.front.stale_s for est in chain.stages] == [0.7, 0.7, 0.7]
    with pytest.raises(ValueError):
        chain.tune({"stale_timeout_s": -1.0})
    assert [est.front.stale_s for est in chain.stages] == [0.7, 0.7, 0.7]
