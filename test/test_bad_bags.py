"""Bad bags into ``pifdi-replay`` (issue 17, "Replay of bad bags"): a single .mcap file is a
bag; a zero-byte file, random bytes, an MCAP cut before its first complete chunk, a directory
without a bag give one error line and exit 2; an MCAP cut mid-way is read up to its last
complete chunk with a warning; a missing input topic or one of another type is named before
any node starts, in process and in graph mode. The bags are real MCAP files written by the
project's own writer (hover inputs of test/bad_input_helpers.py, 1 s at 500 Hz) and cut or
overwritten here. Before these changes every file case ended in a traceback
(NotADirectoryError on .../metadata.yaml) or in "No such file or directory: metadata.yaml", and
a bag with /imu of the wrong type reached the estimators."""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bad_input_helpers as bi  # noqa: E402

N = 500         # samples (1 s at 500 Hz)
TYPES = {"imu": "sensor_msgs/msg/Imu", "odom": "nav_msgs/msg/Odometry", "cmd": "geometry_msgs/msg/WrenchStamped",
         "motors": "pifdi_msgs/msg/MotorCommands"}
TOPICS = {"imu": "/imu", "odom": "/odom", "cmd": "/cmd_wrench", "motors": "/motor_commands"}


def _write(path, change=None):
    """The hover inputs into a bag at ``path``; ``change(key, msg, msgtype) -> (topic, msg, msgtype) | None``."""
    from rclpy.serialization import serialize_message
    from pifdi_sim.graph.bags import write_bag
    s, recs = bi.Stream(), []
    for k in range(N):
        t = k * bi.DT
        for key, m in s.msgs(t).items():
            got = (TOPICS[key], m, TYPES[key]) if change is None else change(key, m, TYPES[key])
            if got is not None:
                recs.append((got[0], got[2], int(round(t * 1e9)), serialize_message(got[1])))
    write_bag(path, recs, run_info={"scenario": "hover"}, chunk_s=0.2)       # 5 chunks
    return path


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("bags") / "hover")


def _main(args, caplog):
    """(exit code, the replay's and the bag reader's log records at WARNING and above)."""
    from pifdi_sim.graph.replay import main
    caplog.clear()
    rc = main([str(a) for a in args])
    return rc, [r for r in caplog.records if r.name in ("pifdi.replay", "pifdi.bags") and r.levelname != "INFO"]


def test_a_single_mcap_file_is_a_bag_and_gives_what_its_directory_gives(bag, tmp_path, caplog):
    one = tmp_path / "alone.mcap"
    one.write_bytes(next(bag.glob("*.mcap")).read_bytes())
    for src, js in ((bag, tmp_path / "dir.json"), (one, tmp_path / "file.json")):
        rc, logs = _main([src, "--in-process", "-q", "--json", js], caplog)
        assert rc == 0 and not logs, [r.getMessage() for r in logs]
    d, f = (json.loads((tmp_path / n).read_text()) for n in ("dir.json", "file.json"))
    print(f"directory: {d['samples']} samples, file: {f['samples']} samples")
    assert f["samples"] == d["samples"] > 0.9 * N
    assert (f["declaration_time_s"], f["declared_motor"]) == (d["declaration_time_s"], d["declared_motor"])


def _bad_file(bag, tmp_path, case):
    mcap = next(bag.glob("*.mcap")).read_bytes()
    if case == "zero-byte":
        (tmp_path / "b.mcap").write_bytes(b"")
    elif case == "random bytes":
        (tmp_path / "b.mcap").write_bytes(os.urandom(len(mcap) // 10))
    elif case == "cut before the first chunk":
        (tmp_path / "b.mcap").write_bytes(mcap[:4000])
    elif case == "directory without a bag":
        (tmp_path / "b").mkdir()
        (tmp_path / "b" / "notes.txt").write_text("no bag here")
        return tmp_path / "b"
    elif case == "random bytes in a rosbag2 directory":
        d = tmp_path / "b"
        d.mkdir()
        (d / "metadata.yaml").write_text((bag / "metadata.yaml").read_text())
        (d / "b.mcap").write_bytes(os.urandom(4000))
        return d
    return tmp_path / "b.mcap"


@pytest.mark.parametrize("case, says", [
    ("zero-byte", "empty file (0 bytes), not a bag"),
    ("random bytes", "not an MCAP file (no MCAP magic)"),
    ("cut before the first chunk", "truncated MCAP without one complete chunk (4000 bytes): nothing to recover"),
    ("directory without a bag", "not a bag: no metadata.yaml and no .mcap file"),
    ("random bytes in a rosbag2 directory", "not an MCAP file (no MCAP magic)"),
])
@pytest.mark.parametrize("mode", ["--in-process", "graph"])
def test_a_bad_file_is_one_error_line_and_exit_2(bag, tmp_path, caplog, monkeypatch, case, says, mode):
    from pifdi_sim.graph import replay
    monkeypatch.setattr(replay.GraphReplay, "run", _no_nodes)
    rc, logs = _main([_bad_file(bag, tmp_path, case), "-q"] + ([mode] if mode != "graph" else []), caplog)
    print(f"{case}: exit {rc}: {[r.getMessage() for r in logs]}")
    assert rc == 2
    assert len(logs) == 1 and logs[0].levelname == "ERROR" and says in logs[0].getMessage()
    assert "\n" not in logs[0].getMessage()


def _no_nodes(self, n_expected):
    raise AssertionError("the replay graph was started")


def test_an_mcap_cut_mid_way_is_read_up_to_its_last_complete_chunk_with_a_warning(bag, tmp_path, caplog):
    from pifdi_sim.graph.bags import read_bag, scan_mcap
    data = next(bag.glob("*.mcap")).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) * 2 // 3])
    js = tmp_path / "cut.json"
    rc, logs = _main([cut, "--in-process", "-q", "--json", js], caplog)
    warn = [r.getMessage() for r in logs if r.name == "pifdi.bags"]
    scan = scan_mcap(cut)
    imu = sum(1 for r in read_bag(cut, ["/imu"]))
    print(f"cut at {len(data) * 2 // 3} of {len(data)} bytes: {warn}; replayed {json.loads(js.read_text())['samples']}")
    assert rc == 0 and len(warn) == 1
    assert f"recovered {len(scan.messages)} messages from {scan.chunks} complete chunks" in warn[0]
    assert 0 < imu < N and not scan.complete
    assert 0 < json.loads(js.read_text())["samples"] <= imu


def _drop_odom(key, m, mt):
    return None if key == "odom" else (TOPICS[key], m, mt)


def _imu_as_wrench(key, m, mt):
    from geometry_msgs.msg import WrenchStamped
    if key != "imu":
        return TOPICS[key], m, mt
    w = WrenchStamped()
    w.header = m.header
    return "/imu", w, "geometry_msgs/msg/WrenchStamped"


def _motors_as_imu(key, m, mt):
    from sensor_msgs.msg import Imu
    if key != "motors":
        return TOPICS[key], m, mt
    i = Imu()
    i.header = m.header
    return "/motor_commands", i, "sensor_msgs/msg/Imu"


@pytest.mark.parametrize("change, extra, says", [
    (_drop_odom, [], "topic /odom missing: the bag has no /odom, which the estimators read with command_source=wrench"),
    (_imu_as_wrench, [], "/imu is geometry_msgs/msg/WrenchStamped, expected sensor_msgs/msg/Imu"),
    (_motors_as_imu, ["--set", "command_source=motors"],
     "/motor_commands is sensor_msgs/msg/Imu, expected pifdi_msgs/msg/MotorCommands"),
])
@pytest.mark.parametrize("mode", ["--in-process", "graph"])
def test_a_missing_input_or_one_of_another_type_is_named_before_any_node_starts(tmp_path, caplog, monkeypatch,
                                                                               change, extra, says, mode):
    from pifdi_sim.graph import replay
    monkeypatch.setattr(replay.GraphReplay, "run", _no_nodes)
    b = _write(tmp_path / "bag", change)
    rc, logs = _main([b, "-q", *extra] + ([mode] if mode != "graph" else []), caplog)
    print(f"{change.__name__}: exit {rc}: {[r.getMessage() for r in logs]}")
    assert rc == 2
    assert len(logs) == 1 and says in logs[0].getMessage() and "\n" not in logs[0].getMessage()


def test_the_lockstep_window_is_one_with_fault_status_feedback_and_a_bad_count_is_refused(caplog):
    """``pifdi-replay --lockstep-window``: auto plays 8 IMU samples ahead of the statuses with
    the defaults (no node takes fault_status back: the same messages in the same order;
    test_bag_replay's live-against-replay test runs so), and 1 when the wind EKF does
    (wind_ekf.measurement body_3d, the robust preset); a count is taken, with a warning there;
    0, 51 or a word is refused."""
    from pifdi_estimators.params import config_dir
    from pifdi_sim.graph.replay import AUTO_LOCKSTEP_WINDOW, lockstep_window
    from pifdi_sim.plant.simulation import merged_params
    plain = merged_params([], {})
    robust = merged_params([str(config_dir() / "presets" / "robust.yaml")], {})
    assert robust["wind_ekf.measurement"] == "body_3d" != plain["wind_ekf.measurement"]
    assert lockstep_window(plain) == AUTO_LOCKSTEP_WINDOW == 8
    assert lockstep_window(robust) == 1
    assert lockstep_window(plain, "3") == 3 and lockstep_window(robust, "1") == 1
    assert not [r for r in caplog.records if "lockstep-window" in r.getMessage()]
    assert lockstep_window(robust, "4") == 4
    assert any("sees it up to 3 samples later" in r.getMessage() for r in caplog.records)
    for bad in ("0", "51", "fast"):
        with pytest.raises(ValueError, match="--lockstep-window must be auto or a count of 1-50"):
            lockstep_window(plain, bad)
    # pifdi-orchestrator's simulator: also 1 when it reconfigures on the status it takes back
    reconf = merged_params([], {"controller.reconfigure_on_failure": True})
    assert lockstep_window(plain, "auto", "simulator") == 8
    assert lockstep_window(reconf, "auto", "simulator") == 1 == lockstep_window(robust, "auto", "simulator")
    assert lockstep_window(reconf) == 8             # the bag player has no simulator to reconfigure
    caplog.clear()
    assert lockstep_window(reconf, "2", "simulator") == 2
    assert any("reconfigures on fault_status" in r.getMessage() and "up to 1 sample later" in r.getMessage()
               for r in caplog.records)
