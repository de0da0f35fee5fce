"""pifdi-import then pifdi-replay --in-process on the public failure logs (../shared/logs;
skipped, saying why, when absent).

These tests check the import (frames, motor order, normalisation, the rebuilt command, the
rate-matched settings) with the coefficients the issue fitted by hand (c_drag 1.40 N s/m,
C_moment 0 on ArduPilot SITL), so that a failure here points at the import, not at the
identification; pifdi-identify's own chain is tested in test_log_vehicle.py and
test_log_table.py.
"""
from pathlib import Path

import numpy as np
import pytest

from pifdi_sim.logs import importer

LOGS = Path(__file__).resolve().parents[1].parent / "shared" / "logs"
HAND_FIT_SITL = {"airframe.c_drag_n_s_m": 1.4, "airframe.c_moment_n_s": [0.0, 0.0, 0.0]}


def declarations(log: Path, tmp_path: Path, sets: dict, rebuild: bool = True):
    """Import ``log`` and replay it in-process: (times [s], 1-based motors) of each new declaration."""
    from pifdi_estimators.pipeline import FdiConfig
    from pifdi_sim.graph.recording import build_record
    from pifdi_sim.graph.replay import analyse_bag, replay_params
    from pifdi_estimators.ros.parameters import edge_defaults
    if not log.is_file():
        pytest.skip(f"public log {log} not found (the logs live outside the repository in ../shared/logs)")
    bag, pfile = tmp_path / "bag", tmp_path / "bag_vehicle.yaml"
    importer.write_outputs(importer.import_log(log, rebuild=rebuild), bag, pfile)
    p = replay_params(bag, [pfile], sets)
    known = edge_defaults(("imu", "odom", "cmd_wrench", "motor_commands"))
    rec, _ = build_record(analyse_bag(bag, p, None, {k: v for k, v in p.items() if k in known}),
                          FdiConfig.from_params(p))
    t, det = np.asarray(rec["t_s"]), np.asarray(rec["detected"]).astype(int)
    starts = np.flatnonzero(np.diff(np.r_[0, det]) > 0)
    return t[starts], np.asarray(rec["motor_idx"])[starts] + 1


@pytest.mark.parametrize("name, motor, t_inj", [("hexa-x_m1.bin", 1, 79.847), ("quad-x_m1.bin", 1, 70.768)])
def test_sitl_failure_declared_on_the_right_motor_within_a_quarter_second(tmp_path, name, motor, t_inj):
    t, m = declarations(LOGS / "ardupilot_sitl" / name, tmp_path, HAND_FIT_SITL)
    assert t.size and t[0] > t_inj, f"alarm before the injection at {t_inj} s: {t[:3]}"
    assert m[0] == motor
    assert t[0] - t_inj < 0.25                          # 25 Hz IMU: measured +0.193 s (hexa), +0.220 s (quad)


def test_px4_motor_1_loss_declared_on_motor_1_with_the_default_model(tmp_path):
    """RflyMAD TestCase_1: a hover, so no wind moment to fit; the gyro shows the loss from 34.205 s."""
    t, m = declarations(LOGS / "px4_rflymad" / "TestCase_1_1000000000.ulg", tmp_path, {})
    assert t.size and t[0] > 34.2 and m[0] == 1         # measured 34.240 s, motor 1, nothing before
    assert t[0] - 34.205 < 0.1


def test_without_the_rebuild_the_same_failure_is_declared_seconds_later(tmp_path):
    t, _ = declarations(LOGS / "ardupilot_sitl" / "hexa-x_m1.bin", tmp_path, HAND_FIT_SITL, rebuild=False)
    assert t.size and t[0] - 79.847 > 2.0               # measured +4.6 s: the log shows what the motor got


def _imported(log: Path, tmp_path: Path):
    """pifdi-import ``log`` into tmp_path: (bag, vehicle params file)."""
    if not log.is_file():
        pytest.skip(f"public log {log} not found (the logs live outside the repository in ../shared/logs)")
    bag, pfile = tmp_path / "bag", tmp_path / "bag_vehicle.yaml"
    importer.write_outputs(importer.import_log(log), bag, pfile)
    return bag, pfile


def test_sitl_hexa_through_the_graph_gives_the_in_process_report(tmp_path):
    """pifdi-replay BAG --params VEHICLE through the node graph (no --in-process) on an imported
    ArduPilot log: the same declaration (time, motor, kind), severities and log events as the
    in-process replay. Failed before: the replay waited for /cmd_wrench ("replay graph not
    connected"), then the nodes exited on dob.tau_s (they built FdiConfig without the
    sections they do not own: the importer's dob.tau_s 0.08 s never reached the wind EKF
    and isolator nodes, which refused the default 0.02 s at 25 Hz); then the residual
    differed (the player did not play /battery, the thrust scale stayed 1) and the severity
    (the isolator's latest pairing took a motor command newer than the IMU sample)."""
    import json
    import subprocess
    import sys
    import uuid
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import graph_helpers as gh
    from pifdi_sim.graph import replay
    bag, pfile = _imported(LOGS / "ardupilot_sitl" / "hexa-x_m1.bin", tmp_path)
    args = [str(bag), "--params", str(pfile), "--fault-time", "79.847", "--fault-motor", "1", "-q"]
    domain = gh.new_domain_id()
    tmpdir = tmp_path / "tmp"                    # the replay's own temporary files go here
    tmpdir.mkdir()
    cmd = [str(gh.BIN / "pifdi-replay"), *args, "--json", str(tmp_path / "graph.json"), "--domain-id", str(domain)]
    with open(tmp_path / "graph.out", "w+") as fo, open(tmp_path / "graph.err", "w+") as fe:
        q = subprocess.Popen(cmd, cwd=gh.REPO, env=dict(gh.graph_env(domain, uuid.uuid4().hex), TMPDIR=str(tmpdir)),
                             stdout=fo, stderr=fe, text=True)
        try:     # the in-process replay while the graph replays (its lockstep processes take turns)
            assert replay.main(args + ["--in-process", "--json", str(tmp_path / "ref.json")]) == 0
            q.wait(timeout=240)
        finally:
            if q.poll() is None:
                q.kill()
        fo.seek(0)
        fe.seek(0)
        p = subprocess.CompletedProcess(cmd, q.returncode, fo.read(), fe.read())
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert list(tmpdir.iterdir()) == []          # its params files removed (a directory was left per run)
    ref, got = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("ref", "graph"))
    print(p.stdout[:1500])
    assert not got["lost"] and got["samples"] == ref["samples"]
    r, g = ref["log_report"], got["log_report"]
    assert g["declaration"] is not None
    assert g["declaration"]["t_s"] == pytest.approx(r["declaration"]["t_s"], abs=1e-9)
    assert (g["declaration"]["motor"], g["declaration"]["kind"]) == (r["declaration"]["motor"],
                                                                     r["declaration"]["kind"])
    for a, b in zip(g["declaration"]["severity"], r["declaration"]["severity"]):
        assert (a["motor"], a["kind"]) == (b["motor"], b["kind"])
        assert a["fraction"] == pytest.approx(b["fraction"], abs=1e-9) and a["n"] == pytest.approx(b["n"], abs=1e-9)
    assert g["max_residual_n_m"] == pytest.approx(r["max_residual_n_m"], abs=1e-9)
    assert g["fault"]["false_alarms"] == r["fault"]["false_alarms"] and g["fault"]["note"] == r["fault"]["note"]
    assert g["events"] == r["events"] and len(g["events"]) == 26
